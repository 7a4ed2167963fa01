"""The ament_python package: colcon builds it and the installed executables start."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name("colcon")


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "gp3_ros"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "nav_msgs", "std_msgs", "geometry_msgs"} <= deps
    assert (ROOT / "resource" / "gp3_ros").is_file()


def test_every_package_xml_key_resolves_with_rosdep_on_jazzy():
    """Keys checked against ros/rosdistro (test/data/rosdep_keys_jazzy.txt says which commit);
    SUMO and mcap have no key and are a documented pip step (docs/ros.md)."""
    known = {line.split("#")[0].strip() for line in
             (ROOT / "test" / "data" / "rosdep_keys_jazzy.txt").read_text().splitlines()}
    known.discard("")
    root = ET.parse(ROOT / "package.xml").getroot()
    keys = {e.text for tag in ("depend", "build_depend", "buildtool_depend", "exec_depend",
                               "test_depend") for e in root.findall(tag)}
    assert keys and keys <= known, sorted(keys - known)
    assert not keys & {"sumo", "python3-mcap-pip", "python3-pytorch-pip", "ament_python"}
    assert {"launch", "launch_ros", "diagnostic_msgs", "visualization_msgs"} <= keys
    docs = (ROOT / "docs" / "ros.md").read_text()
    assert "pip install" in docs and "eclipse-sumo" in docs and "mcap" in docs


def test_launch_file_and_node_entry_points():
    text = (ROOT / "setup.py").read_text()
    from gp3_ros.nodes.contract import NODE_EXECUTABLES

    for exe in NODE_EXECUTABLES:
        assert f'"{exe} = gp3_ros.nodes.' in text, exe
    launch = ROOT / "launch" / "gp3_stack.launch.py"
    compile(launch.read_text(), str(launch), "exec")  # no launch package here to run it
    assert "prepare_run" in launch.read_text()


def test_setup_cfg_installs_scripts_to_lib_package():
    text = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/gp3_ros" in text
    assert "install_scripts=$base/lib/gp3_ros" in text


@pytest.mark.slow
def test_colcon_build_installs_working_executables(tmp_path):
    assert COLCON.exists(), f"{COLCON} missing: scripts/setup.sh installs requirements-dev.txt"
    src = tmp_path / "src" / "gp3_ros"
    ignore = shutil.ignore_patterns(".venv", ".git", ".cache", "build", "install", "log", "*.egg-info",
                                    "__pycache__", "runs")
    shutil.copytree(ROOT, src, ignore=ignore)
    env = dict(os.environ)
    result = subprocess.run(
        [str(COLCON), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(tmp_path / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    lib = tmp_path / "install" / "gp3_ros" / "lib" / "gp3_ros"
    share = tmp_path / "install" / "gp3_ros" / "share" / "gp3_ros"
    assert (share / "package.xml").is_file()
    assert (share / "config").is_dir() and any((share / "config").glob("*.yaml"))
    index = tmp_path / "install" / "gp3_ros" / "share" / "ament_index" / "resource_index" / "packages"
    assert (index / "gp3_ros").is_file()
    executables = sorted(p.name for p in lib.iterdir())
    assert "gp3" in executables
    from gp3_ros.nodes.contract import NODE_EXECUTABLES

    assert set(NODE_EXECUTABLES) <= set(executables)  # `ros2 run gp3_ros planner_node`
    assert (share / "launch" / "gp3_stack.launch.py").is_file()
    # the native passes' C source is package data (compiled on first use); research is not shipped
    site = next((tmp_path / "install" / "gp3_ros" / "lib").glob("python3*/site-packages"))
    c_src = Path("gp3_ros") / "prediction" / "graph" / "native" / "gp3cell.c"
    assert (site / c_src).read_bytes() == (ROOT / c_src).read_bytes()
    assert not (site / "studies").exists() and (site / "gp3_ros").is_dir()
    setup = tmp_path / "install" / "setup.bash"
    for exe in executables:
        # what `ros2 run gp3_ros <exe> --help` executes, after sourcing the workspace
        cmd = f"source '{setup}' && '{lib / exe}' --help"
        run = subprocess.run(["bash", "-c", cmd], cwd="/", capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, f"{exe}: {run.stdout}{run.stderr}"
        assert "usage" in (run.stdout + run.stderr).lower()
    # the installed package resolves its shipped config from the install share, not the checkout
    probe = f"source '{setup}' && cd / && python3 -c 'from gp3_ros.core.paths import config_dir; print(config_dir())'"
    out = subprocess.run(["bash", "-c", probe], capture_output=True, text=True, timeout=60,
                         env={**env, "PATH": f"{Path(sys.executable).parent}:{env.get('PATH', '')}"})
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).resolve() == (share / "config").resolve()
