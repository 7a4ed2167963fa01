"""The gp3 command line: every subcommand documents itself; bad input is one line and exit 2."""

import shutil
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


def _numeric_actions():
    """(command, flag, type) of every option of every subcommand that parses a number."""
    import argparse

    def walk(parser, prefix):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    yield from walk(sp, prefix + [name])
            elif a.option_strings and a.type is not None:
                yield " ".join(prefix), a.option_strings[-1], a.type

    return list(walk(build_parser(), []))


def test_every_numeric_flag_is_range_checked():
    """No bare ``type=int`` / ``type=float``: they accept -5 and hand it to numpy or SUMO."""
    bare = [f"{cmd} {flag}" for cmd, flag, tp in _numeric_actions() if tp in (int, float)]
    assert not bare, f"use the range-checked types of gp3_ros.cli.common for: {bare}"
    assert any(flag == "--seed" for _, flag, _ in _numeric_actions())


@pytest.mark.parametrize("cmd", ["drive", "render", "train-predictor --class vehicle --out x.pt",
                                 "bench env", "bench observation", "bench predictor",
                                 "evaluate --suite leaderboard"])
def test_negative_seed_is_one_line_exit_2(cmd):
    out = gp3(*cmd.split(), "--seed", "-5")
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert "--seed: -5 must be >= 0" in lines[0] and "Traceback" not in out.stderr


def test_collect_negative_seed_writes_nothing(tmp_path):
    out = gp3("collect", "--out", str(tmp_path / "data"), "--seeds", "1", "-5")
    assert out.returncode == 2 and "--seeds: -5 must be >= 0" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "data").exists()


def _on_a_terminal(*args, timeout=300):
    """Run gp3 with stderr on a pseudo-terminal: (exit code, what the terminal received)."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 160, 0, 0))  # a real size
    proc = subprocess.Popen([sys.executable, "-m", "gp3_ros.cli.main", *args],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    try:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: every writer closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        proc.wait(timeout=timeout)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, b"".join(chunks).decode(errors="replace")


def _progress_commands(tmp_path):
    """Every command that shows progress, each as (args, the bar's label), on a tiny job."""
    return [
        (["drive", "--agent", "random", "--density", "empty", "--routes", "2"],
         "drive town01 random"),
        (["evaluate", "--suite", "leaderboard", "--towns", "town01", "--agent", "random",
          "--density", "empty", "--routes", "2", "--seeds", "1", "--workers", "1", "--out",
          str(tmp_path / "ev")], "evaluate leaderboard"),
        (["collect", "--towns", "town01", "--test-towns", "town01", "--densities", "empty",
          "--seeds", "0", "--steps", "30", "--out", str(tmp_path / "col")], "collect"),
        (["render", "--density", "empty", "--steps", "20", "--out", str(tmp_path / "o.png")],
         "driving"),
        (["towns", "--build", "--town", "town01"], "building towns"),
    ]


@pytest.mark.slow
def test_progress_only_on_a_terminal_and_quiet_silences_it(tmp_path):
    for args, label in _progress_commands(tmp_path):
        for sub in ("ev", "col"):
            shutil.rmtree(tmp_path / sub, ignore_errors=True)
        rc, seen = _on_a_terminal(*args)
        assert rc == 0 and f"{label}:" in seen and "%|" in seen, (args, seen[-2000:])
        shutil.rmtree(tmp_path / "ev", ignore_errors=True)
        shutil.rmtree(tmp_path / "col", ignore_errors=True)
        rc, seen = _on_a_terminal(*args, "--quiet")
        assert rc == 0 and "%|" not in seen, (args, seen[-2000:])
        shutil.rmtree(tmp_path / "ev", ignore_errors=True)
        shutil.rmtree(tmp_path / "col", ignore_errors=True)
        p = gp3(*args, timeout=300)  # stderr a pipe: no bar
        assert p.returncode == 0 and "%|" not in p.stderr, (args, p.stderr[-2000:])
