"""The gp3 command line: every subcommand documents itself; bad input is one line and exit 2."""

import subprocess
import sys

import pytest

from gp3_ros.cli.main import SUBCOMMANDS, build_parser
from gp3_ros.cli.bench import BENCHMARKS


def gp3(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_every_listed_subcommand_is_registered():
    parser = build_parser()
    choices = parser._subparsers._group_actions[0].choices
    for name in SUBCOMMANDS:
        assert name.replace("_", "-") in choices, name


@pytest.mark.parametrize("cmd", [c.replace("_", "-") for c in SUBCOMMANDS]
                         + [f"bench {b}" for b in BENCHMARKS])
def test_help(cmd):
    out = gp3(*cmd.split(), "--help")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: gp3 " + cmd)


def test_no_command_prints_help_and_exits_2():
    out = gp3()
    assert out.returncode == 2 and "usage: gp3" in out.stderr


@pytest.mark.parametrize("args,fragment", [
    (["drive", "--town", "atlantis"], "unknown town 'atlantis'"),
    (["drive", "--net", "/nonexistent/x.net.xml"], "/nonexistent/x.net.xml"),
    (["drive", "--density", "foggy"], "'foggy'"),
])
def test_bad_input_is_one_line_exit_2(args, fragment):
    out = gp3(*args)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in out.stderr
    assert out.stdout == ""
