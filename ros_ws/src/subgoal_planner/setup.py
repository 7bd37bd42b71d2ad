"""ament_python package: planning core (no rclpy), library, nodes and bag tools."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "subgoal_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["scenarios/*.yaml", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/scenarios", glob(f"{PACKAGE}/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Subgoal team",
    maintainer_email="dev@example.com",
    description="Intermediate goals for multi-object rearrangement",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "subgoal-experiment = subgoal_planner.cli.experiment:main",
            "subgoal-library = subgoal_planner.cli.library:main",
            "subgoal-bag = subgoal_planner.bag.cli:main",
            "explorer = subgoal_planner.nodes.explorer:main",
            "executive = subgoal_planner.nodes.executive:main",
            "subgoal-demo = subgoal_planner.demo.run:main",
        ],
    },
)
