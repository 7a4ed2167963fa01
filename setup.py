"""ament_python build of gp3_ros: ``colcon build`` installs the executables to ``lib/gp3_ros``."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = "gp3_ros"


def tree(src: str, dst_root: str) -> list[tuple[str, list[str]]]:
    """data_files entries that install every file under ``src`` below ``share/gp3_ros/<dst_root>``."""
    out = []
    for dirpath, _, files in os.walk(src):
        if files:
            rel = os.path.relpath(dirpath, src)
            dst = os.path.join("share", PACKAGE, dst_root, "" if rel == "." else rel)
            out.append((os.path.normpath(dst), [os.path.join(dirpath, f) for f in files]))
    return out


data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    (f"share/{PACKAGE}/msg_docs", glob("msg_docs/*.md")),
] + tree("config", "config") + tree("models", "models")

setup(
    name=PACKAGE,
    version="0.2.1",
    # studies/ is research, run from the repository: never installed
    packages=find_packages(exclude=["test", "test.*", "studies", "studies.*"]),
    # the native passes' C source, compiled on first use (gp3_ros/prediction/graph/native)
    package_data={"gp3_ros.prediction.graph.native": ["*.c"]},
    data_files=data_files,
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="gp3_ros maintainers",
    maintainer_email="maintainers@gp3-ros.dev",
    description="GP3Net planner on SUMO and ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "gp3 = gp3_ros.cli.main:main",
            "sim_bridge_node = gp3_ros.nodes.sim_bridge:main",
            "trajectory_prediction_node = gp3_ros.nodes.trajectory_prediction:main",
            "future_mask_node = gp3_ros.nodes.future_mask:main",
            "planner_node = gp3_ros.nodes.planner:main",
            "recorder_node = gp3_ros.nodes.recorder:main",
        ],
        # gymnasium 0.26-0.29 load this group; 1.x needs `import gp3_ros.env` (see gp3_ros/env)
        "gymnasium.envs": ["gp3_ros = gp3_ros.env:register_envs"],
    },
)
