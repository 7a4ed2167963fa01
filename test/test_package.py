"""The ament_python package: colcon builds it and the installed executables start."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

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


def test_setup_cfg_installs_scripts_to_lib_package():
    text = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/gp3_ros" in text
    assert "install_scripts=$base/lib/gp3_ros" in text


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
