"""ament_python package omni_robot_driver: the lift robot's driver."""
from setuptools import find_packages, setup

PACKAGE = "omni_robot_driver"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs the package's tests with pytest
    zip_safe=False,
    maintainer="Subgoal team",
    maintainer_email="dev@example.com",
    description="the lift robot's driver",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "driver = omni_robot_driver.driver_node:main",
        ],
    },
)
