"""CaRL's reward (``reward.kind: carl``): route completion gained times soft-penalty factors, a
terminal penalty on terminating infractions; the paper's reward unchanged beside it; the training
profile that selects it, and the live run's saved config still resuming."""

import dataclasses
from pathlib import Path

import pytest
import torch

from gp3_ros.core.config import from_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.infractions import Infraction
from gp3_ros.rules.reward import compute_reward
from gp3_ros.rules.route import RouteProjection
from gp3_ros.training.config import TrainConfig, load_train_config

CFG = load_rules_config()
#: the live run's resume state, whichever run lives in training_state/ (at most one)
LIVE_STATES = sorted((Path(__file__).resolve().parents[1] / "training_state").glob("*/state.pt"))


def carl(**kw):
    return dataclasses.replace(CFG, reward=dataclasses.replace(CFG.reward, kind="carl", **kw))


def ego(v=5.0, yaw=0.0):
    return EgoState(0.0, 0.0, yaw, v, v, 0.0, 0.0, 0.0, 0.0)


def proj(lateral=0.0, heading=0.0, distance=None, deviation=None):
    return RouteProjection(10.0, lateral, heading, 3,
                           abs(lateral) if distance is None else distance, deviation)


def inf(kind):
    return Infraction(kind, 0.0, 0.0, 0.0)


def r_carl(cfg=None, v=5.0, progress=2.0, length=400.0, limit=10.0, p=None, infractions=()):
    return compute_reward(cfg or carl(), ego(v), p or proj(), 5.0, 13.9, 0.0, 0.0,
                          [inf(k) for k in infractions], progress_m=progress,
                          route_length_m=length, speed_limit=limit)


def test_carl_is_zero_without_progress_and_proportional_to_it():
    r, t = r_carl(progress=0.0)
    assert r == 0.0 and t["rc"] == 0.0
    assert set(t) == {"rc", "p_speed", "p_lanes", "p_centre", "r_term"}
    r1, _ = r_carl(progress=2.0, length=400.0)
    assert r1 == pytest.approx(100.0 * 2.0 / 400.0)  # percent of the route, CaRL's unit
    assert r_carl(progress=4.0)[0] == pytest.approx(2 * r1)
    assert r_carl(progress=4.0, length=800.0)[0] == pytest.approx(r1)
    assert r_carl(progress=-3.0)[0] == 0.0  # driving back earns nothing (and costs nothing)
    assert r_carl(carl(carl_progress_scale=1.0), progress=2.0)[0] == pytest.approx(0.005)
    with pytest.raises(InputError, match="route_length_m"):
        r_carl(length=0.0)


def test_each_soft_penalty_scales_the_progress_multiplicatively():
    base, _ = r_carl()
    # Speeding: 1.115 m/s over a 10 m/s limit is half of carl_overspeed_mps (2.23).
    r, t = r_carl(v=11.115)
    assert t["p_speed"] == pytest.approx(0.5) and r == pytest.approx(0.5 * base)
    assert r_carl(v=10.0)[1]["p_speed"] == 1.0 and r_carl(v=20.0)[0] == 0.0
    assert r_carl(v=12.0, limit=None)[1]["p_speed"] == 1.0  # no limit given: v_max (13.9)
    # Off the lane centre (deviation 1.2 m > 1.0): half the progress.
    r, t = r_carl(p=proj(1.2))
    assert t["p_centre"] == 0.5 and t["p_lanes"] == 1.0 and r == pytest.approx(0.5 * base)
    assert r_carl(p=proj(3.0, deviation=0.9))[1]["p_centre"] == 1.0  # in the lane band
    # Off the route lanes (deviation 2.0 m > 1.6): no progress counts (CaRL's factor 0).
    r, t = r_carl(p=proj(2.0))
    assert t["p_lanes"] == 0.0 and r == 0.0
    # All three at once multiply (factors set so that none is 0).
    cfg = carl(carl_outside_lanes_factor=0.4, carl_centre_factor=0.25)
    r, t = r_carl(cfg, v=11.115, p=proj(2.0))
    assert (t["p_speed"], t["p_lanes"], t["p_centre"]) == pytest.approx((0.5, 0.4, 0.25))
    assert r == pytest.approx(base * 0.5 * 0.4 * 0.25)


def test_terminal_penalty_on_terminating_infractions():
    base, _ = r_carl()
    for kind in ("collision_vehicle", "collision_pedestrian", "collision_layout", "red_light"):
        r, t = r_carl(infractions=[kind])
        assert t["r_term"] == -1.0 and r == pytest.approx(base - 1.0)
    for kind in ("stop_sign", "route_deviation", "wrong_way", "blocked"):
        assert r_carl(infractions=[kind])[1]["r_term"] == 0.0  # CaRL: the lost progress only
        r, t = r_carl(carl(carl_terminal_penalty=-0.3), infractions=[kind])
        assert t["r_term"] == -0.3 and r == pytest.approx(base - 0.3)
    assert r_carl(carl(carl_collision_penalty=-5.0),
                  infractions=["blocked", "collision_vehicle"])[1]["r_term"] == -5.0
    assert r_carl(infractions=[])[1]["r_term"] == 0.0


# (speed, yaw), (lateral, heading, distance, deviation), v_assigned, v_max, steer, prev_steer,
# infractions -> R and terms of the paper reward as computed before the carl kind existed.
PAPER_CASES = [
    (((4.0, 0.2), (-1.0, 0.0, None, None), 6.0, 12.0, 0.30, 0.25, []),
     0.03333333333333319, {"r_route": 0.0, "r_halt": 0.0, "r_vel": 0.8333333333333334,
                           "r_pos": -0.5, "r_hd": -0.20000000000000018, "r_act": -0.1,
                           "r_term": 0.0}),
    (((0.05, 3.0), (3.7, -3.0, None, None), 2.0, 10.0, -0.2, 0.4, ["collision_vehicle"]),
     -4.428185307179586, {"r_route": -1.0, "r_halt": -1.0, "r_vel": 0.8049999999999999,
                          "r_pos": -1.85, "r_hd": -0.28318530717958623, "r_act": -0.1,
                          "r_term": -1.0}),
    (((8.3, -0.4), (0.6, -0.1, 0.8, 0.0), 8.0, 13.9, 0.0, 0.005, ["blocked"]),
     0.2784172661870504, {"r_route": 0.0, "r_halt": 0.0, "r_vel": 0.9784172661870503,
                          "r_pos": -0.4, "r_hd": -0.2999999999999998, "r_act": 0.0,
                          "r_term": 0.0}),
    (((12.0, 1.0), (2.2, 0.5, 2.5, 0.9), 0.0, 13.9, 0.5, -0.5, ["red_light", "route_deviation"]),
     -2.7133093525179857, {"r_route": 0.0, "r_halt": 0.0, "r_vel": 0.13669064748201443,
                           "r_pos": -1.25, "r_hd": -0.5, "r_act": -0.1, "r_term": -1.0}),
]


@pytest.mark.parametrize("args,want_r,want_terms", PAPER_CASES)
def test_paper_kind_returns_exactly_what_it_did(args, want_r, want_terms):
    (v, yaw), (lat, hd, dist, dev), va, vm, st, pst, kinds = args
    p = proj(lat, hd, dist, dev)
    infs = [inf(k) for k in kinds]
    assert CFG.reward.kind == "paper"
    for extra in ({}, {"progress_m": 3.0, "route_length_m": 400.0, "speed_limit": 5.0}):
        r, t = compute_reward(CFG, ego(v, yaw), p, va, vm, st, pst, infs, **extra)
        assert r == want_r and t == want_terms


def test_bad_values_are_config_errors_naming_the_field(tmp_path):
    bad = tmp_path / "rules.yaml"
    bad.write_text("reward:\n  kind: carls\n")
    with pytest.raises(ConfigError, match=r"reward\.kind = 'carls' must be one of"):
        load_rules_config(bad)
    bad.write_text("reward:\n  carl_centre_factor: 1.5\n")
    with pytest.raises(ConfigError, match=r"reward\.carl_centre_factor = 1\.5 is out of range"):
        load_rules_config(bad)
    bad.write_text("reward:\n  carl_collision_penalty: 1.0\n")
    with pytest.raises(ConfigError, match="carl_collision_penalty"):
        load_rules_config(bad)
    with pytest.raises(ConfigError, match=r"env\.reward_kind = 'roach' must be one of"):
        load_train_config(overrides={"env": {"reward_kind": "roach"}})


def test_profile_selects_carl_and_differs_from_heads_only_in_reward_and_warmup():
    c = load_train_config(profile="cpu-ppo-carl")
    heads = load_train_config(profile="cpu-ppo-heads")
    assert c.env.reward_kind == "carl" and heads.env.reward_kind == "paper"
    assert load_train_config().env.reward_kind == "paper"
    assert c.ppo.freeze_encoder
    same = dataclasses.replace(c, env=dataclasses.replace(c.env, reward_kind="paper"),
                               ppo=dataclasses.replace(c.ppo, value_warmup_updates=3))
    assert same == heads


def test_trainer_gives_its_workers_the_profiles_reward(tmp_path, monkeypatch):
    from gp3_ros.env import vector_env
    from gp3_ros.training.runner import Trainer

    seen = {}
    monkeypatch.setattr(vector_env, "make_vector_env", lambda *a, **kw: seen.update(kw))
    for profile, kind in (("cpu-ppo-carl", "carl"), ("cpu-ppo-heads", "paper")):
        Trainer(load_train_config(profile=profile), tmp_path / profile,
                log=lambda s: None)._make_envs()
        rules = seen["rules_config"]
        assert rules.reward.kind == kind
        assert dataclasses.replace(rules, reward=dataclasses.replace(rules.reward,
                                                                     kind="paper")) == CFG
    with pytest.raises(InputError, match="reward_kind = 'carl': the ray backend"):
        Trainer(load_train_config(profile="cpu-ppo-carl"), tmp_path / "ray", backend="ray",
                log=lambda s: None)._make_envs()


@pytest.mark.skipif(not LIVE_STATES, reason="no live run's state in training_state/")
def test_the_live_runs_saved_config_still_resumes():
    # What Trainer._load_state compares (its run section aside): the saved config is a shipped
    # profile's as it reads now, so `gp3 train --profile P --resume` continues it. Read-only.
    from gp3_ros.training.config import profile_names

    assert len(LIVE_STATES) == 1  # one run at a time (training_state/README.md)
    obj = torch.load(LIVE_STATES[0], weights_only=False, map_location="cpu")
    saved = from_dict(TrainConfig, obj["config"], "config")
    matches = [name for name in profile_names()
               if dataclasses.replace(saved, run=load_train_config(profile=name).run)
               == load_train_config(profile=name)]
    assert matches, f"{LIVE_STATES[0]}: its config is no shipped profile's any more"


def test_the_world_pays_the_route_completion_it_records():
    # The world's progress_m: the carl reward over a drive sums to the route completion gained
    # from the spawn point (the spawn offset itself is not paid), every step's factor terms are
    # there, and no step pays for progress not driven.
    from gp3_ros.world.world import DrivingWorld

    w = DrivingWorld(town="town01", density="empty", seed=0, rules_config=carl())
    try:
        w.reset(seed=0)
        s0, total = w.projection.s, 0.0
        assert s0 > 1.0  # the spawn offset
        for _ in range(60):
            r = w.step([0.6, 0.0])
            assert set(r.terms) == {"rc", "p_speed", "p_lanes", "p_centre", "r_term"}
            assert r.terms["rc"] >= 0.0
            total += r.reward
        assert not r.terminated and w.projection.s > s0 + 10.0
        assert total == pytest.approx(100.0 * (w.projection.s - s0) / w.route.length, rel=1e-6)
    finally:
        w.close()
