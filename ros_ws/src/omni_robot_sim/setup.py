"""ament_python package omni_robot_sim: pybullet simulator of the lift robot and its field."""
from setuptools import find_packages, setup

PACKAGE = "omni_robot_sim"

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
    description="pybullet simulator of the lift robot and its field",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = omni_robot_sim.sim_node:main",
        ],
    },
)
