"""ament_python package subgoal_planner: planning core, library and experiment CLIs, explorer and executive nodes."""
from setuptools import find_packages, setup

PACKAGE = "subgoal_planner"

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
    description="the planning core, library and experiment CLIs, explorer and executive nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "subgoal-experiment = subgoal_planner.cli.experiment:main",
            "subgoal-library = subgoal_planner.cli.library:main",
            "subgoal-scenario = subgoal_planner.cli.scenario:main",
            "explorer = subgoal_planner.nodes.explorer:main",
            "executive = subgoal_planner.nodes.executive:main",
        ],
    },
)
