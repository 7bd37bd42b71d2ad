"""ament_python package subgoal_common: ROS-free code the other packages share."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "subgoal_common"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "scenarios/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/scenarios", glob(f"{PACKAGE}/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs the package's tests with pytest
    zip_safe=False,
    maintainer="Subgoal team",
    maintainer_email="dev@example.com",
    description="ROS-free code the other packages share",
    license="Apache-2.0",
)
