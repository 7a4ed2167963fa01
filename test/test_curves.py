"""Learning-curve figure from progress.jsonl files."""

import json

import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.training.curves import plot_runs, read_progress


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
