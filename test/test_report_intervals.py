"""The evaluation report's intervals over routes and its agents: Wilson and normal 95 % intervals by
hand, only the shipped agents by default (the others named), the comparison suite's tables with
the paired differences against the reference."""

import json
import math

import pytest

from gp3_ros.core.files import write_json_atomic
from gp3_ros.evaluation.config import load_evaluation_config
from gp3_ros.evaluation.report import shipped_agents, write_report
from gp3_ros.evaluation.suites import Venue, build_jobs
from gp3_ros.evaluation.summary import mean_interval, summarize, wilson_interval
from gp3_ros.metrics.driving import RouteRecord, route_metrics


@pytest.fixture(scope="module")
def cfg():
    return load_evaluation_config()


def rec(completion):
    return RouteRecord(1000.0, 1000.0 * completion, completion, [])


def results(jobs, completion_of):
    out = {}
    for j in jobs:
        r = rec(completion_of(j))
        out[j.key] = {"record": r.to_dict(), "metrics": route_metrics(r)}
    return out


def test_wilson_and_normal_intervals_by_hand():
    z = 1.959963984540054
    # 8 of 10: centre (0.8 + z^2/20) / (1 + z^2/10), half-width z sqrt(0.016 + z^2/400) / (...)
    den = 1 + z * z / 10
    c, h = (0.8 + z * z / 20) / den, z * math.sqrt(0.016 + z * z / 400) / den
    assert wilson_interval(8, 10) == pytest.approx([c - h, c + h])
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(1 / (1 + z * z / 10))  # not 0-wide
    assert wilson_interval(0, 0) == [0.0, 1.0]
    m, s = 0.5, math.sqrt(0.5 ** 2 * 2 / (2 - 1))  # [0, 1]: mean 0.5, sample std 0.7071
    assert mean_interval([0.0, 1.0]) == pytest.approx([m - z * s / math.sqrt(2),
                                                       m + z * s / math.sqrt(2)])
    assert mean_interval([0.7]) == [0.7, 0.7] and mean_interval([]) == [0.0, 0.0]


def test_cells_carry_intervals_over_routes_not_seeds(cfg):
    jobs = build_jobs("leaderboard", cfg, [("autopilot", "autopilot", "")],
                      towns=[Venue("town01")], routes=1, seeds=5)
    s = summarize("leaderboard", jobs, results(jobs, lambda j: 1.0 if j.seed_index < 4 else 0.5),
                  cfg.condition_set)
    c = s["cells"][0]
    assert c["n_routes"] == 5 and c["aggregate"]["success_rate"] == pytest.approx(0.8)
    assert c["ci95"]["success_rate"] == pytest.approx(wilson_interval(4, 5))
    assert c["ci95"]["driving_score"] == pytest.approx(mean_interval([1, 1, 1, 1, 0.5]))


def test_report_shows_only_shipped_agents_and_the_paired_comparison(cfg, tmp_path):
    agents = [("imitation", "imitation", ""), ("gp3", "gp3", ""), ("follower", "follower", ""),
              ("random", "random", ""), ("gp3@0123456789", "gp3", "/x/mine.pt")]
    jobs = build_jobs("comparison", cfg, agents, towns=[Venue("town01")], routes=4, nets=[],
                      density="regular")
    # imitation fails routes 0 and 1, gp3 only route 0; the others arrive everywhere
    res = results(jobs, lambda j: 0.5 if (j.agent == "imitation" and j.route_index < 2)
                  or (j.agent == "gp3" and j.route_index == 0) else 1.0)
    s = summarize("comparison", jobs, res, cfg.condition_set, reference="imitation")
    (tmp_path / "cmp.json").write_text(json.dumps(s))
    assert "random" not in shipped_agents() and {"follower", "autopilot"} <= set(shipped_agents())
    out = write_report([tmp_path / "cmp.json"], tmp_path / "rep")
    text = (tmp_path / "rep" / "report.md").read_text()
    assert out["agents_left_out"] == ["random", "gp3@0123456789"]
    assert "Left out (not shipped): `random`, `gp3@0123456789`." in text
    assert "| random |" not in text and "| gp3@0123456789 |" not in text
    assert "### Comparison: the same routes for every agent" in text
    lo, hi = (100 * v for v in wilson_interval(3, 4))
    assert f"| gp3 | 75.0 [{lo:.1f}, {hi:.1f}] |" in text
    # gp3 - imitation, success: d = [0, 1, 0, 0] -> mean 0.25, SE 0.5 / 2 = 0.25, ratio 1
    paired = out["suites"]["comparison"]["paired"]["agents"]["gp3"]
    assert paired["success"]["mean_diff"] == pytest.approx(0.25)
    assert paired["success"]["se"] == pytest.approx(0.25)
    assert "| gp3 | 4 | 75.0 / 50.0 | +25.0 ± 25.0 (+1.00) |" in text
    assert "| gp3 | town01 regular | 4 | 75.0 / 50.0 | +25.0 ± 25.0 (+1.00) |" in text
    assert (tmp_path / "rep" / "comparison_success_rate.png").read_bytes()[:4] == b"\x89PNG"
    # every agent on request, and another reference
    write_report([tmp_path / "cmp.json"], tmp_path / "all", agents=["*"], reference="follower")
    text = (tmp_path / "all" / "report.md").read_text()
    assert "| random |" in text and "Paired against `follower`" in text and "Left out" not in text
