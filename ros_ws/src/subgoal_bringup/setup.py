"""ament_python package subgoal_bringup: starts the whole node graph."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "subgoal_bringup"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json") + glob("config/*.rviz")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs the package's tests with pytest
    zip_safe=False,
    maintainer="Subgoal team",
    maintainer_email="dev@example.com",
    description="starts the whole node graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "subgoal-demo = subgoal_bringup.run:main",
            "subgoal-foxglove = subgoal_bringup.foxglove_bridge:main",
            "tf_broadcaster = subgoal_bringup.tf_broadcaster:main",
        ],
    },
)
