"""Learning-curve figure from progress.jsonl files."""

import json

import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.training.curves import plot_runs, read_progress


@pytest.mark.slow
def test_curves_png_from_two_runs(tmp_path):
    for name, slope in (("a", 1.0), ("b", 0.5)):
        d = tmp_path / name
        d.mkdir()
        rows = [{"phase": "dagger", "index": 0, "env_steps": 100, "bc_nll": 1.0}]
        rows += [{"phase": "ppo", "index": i, "env_steps": 200 + 100 * i,
                  "episode_return": slope * i, "route_progress": 0.1 * i, "approx_kl": 0.01}
                 for i in range(6)]
        (d / "progress.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + "{cut")
        assert len(read_progress(d)) == 7  # the line cut by a kill is skipped
    out = plot_runs({"with": tmp_path / "a", "without": tmp_path / "b"}, tmp_path / "c.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10000
    with pytest.raises(InputError, match="progress.jsonl"):
        read_progress(tmp_path)


def test_runs_with_different_warm_starts_align_at_equal_ppo_steps():
    from gp3_ros.training.curves import curve_points, warm_points

    old = [{"phase": "dagger", "index": 0, "env_steps": 1000, "bc_nll": -1.0},
           {"phase": "ppo", "index": 0, "env_steps": 3048, "approx_kl": 0.01}]
    new = [{"phase": "warm", "index": 0, "env_steps": 0, "bc_nll": -2.0},
           {"phase": "dagger", "index": 0, "env_steps": 5000, "bc_nll": -2.5},
           {"phase": "ppo", "index": 0, "env_steps": 7048, "ppo_env_steps": 2048,
            "approx_kl": 0.02}]
    assert curve_points(old, "approx_kl") == ([2048.0], [0.01])
    assert curve_points(new, "approx_kl") == ([2048.0], [0.02])
    assert warm_points(new, "bc_nll") == ([1, 2], [-2.0, -2.5])
    assert curve_points(new, "bc_nll") == ([], [])


@pytest.mark.slow
def test_runs_without_a_warm_start_get_no_empty_warm_row(tmp_path):
    """PPO-only runs (started from a shipped model): four rows, no empty fifth; a run with a
    warm start in its progress adds its row."""
    import struct

    def run(name, warm):
        d = tmp_path / name
        d.mkdir()
        rows = [{"phase": "dagger", "index": 0, "env_steps": 100, "bc_nll": 1.0}] if warm else []
        rows += [{"phase": "ppo", "index": i, "env_steps": 200 + 100 * i, "ppo_env_steps": 100 * i,
                  "ref_kl": 0.01 * i, "acc_undecided": 0.1} for i in range(4)]
        (d / "progress.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        return d

    def height(png):
        return struct.unpack(">II", png.read_bytes()[16:24])[1]

    only_ppo = plot_runs({"a": run("a", False)}, tmp_path / "a.png")
    with_warm = plot_runs({"a": tmp_path / "a", "b": run("b", True)}, tmp_path / "b.png")
    assert height(only_ppo) < height(with_warm)
    assert height(with_warm) / height(only_ppo) == pytest.approx(5 / 4, rel=0.02)


def test_a_kept_curve_file_reads_like_its_run_directory(tmp_path):
    """``reports/training/<run>.jsonl`` (a finished run's curves, kept without its state) is
    read as its run directory was; a missing file is one line."""
    rows = [{"phase": "ppo", "index": i, "env_steps": 100 * i} for i in range(3)]
    d = tmp_path / "run"
    d.mkdir()
    (d / "progress.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    kept = tmp_path / "run.jsonl"
    kept.write_text((d / "progress.jsonl").read_text())
    assert read_progress(kept) == read_progress(d) == rows
    with pytest.raises(InputError, match="no progress.jsonl"):
        read_progress(tmp_path / "gone.jsonl")
