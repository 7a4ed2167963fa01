"""gp3 train end to end on a tiny configuration: checkpoints, exact resume, the Ray backend."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.policy import PolicyConfig, load_policy
from gp3_ros.policy.network import GP3NetPolicy
from gp3_ros.training.config import load_train_config
from gp3_ros.training.runner import Trainer

TINY_POLICY = PolicyConfig(conv_channels=[4, 8], conv_kernels=[5, 3], conv_strides=[4, 4],
                           measurement_hidden=[16], state_hidden=32, state_dim=16,
                           policy_hidden=16, value_hidden=16)


def _cfg(ppo_updates, n_envs=1, **env):
    return load_train_config(profile="cpu", overrides={
        "env": {"towns": ["town02"], "n_envs": n_envs, "density": "empty", "prediction": "cv",
                "max_episode_steps": 40, **env},
        "dagger": {"rounds": 1, "steps_per_round": 24, "minibatch_size": 8},
        "ppo": {"rollout_steps": 12, "minibatch_size": 6, "epochs": 2,
                "value_warmup_updates": 1},
        "run": {"ppo_updates": ppo_updates, "seed": 3, "torch_threads": 1}})


def _state(run_dir):
    return torch.load(run_dir / "state.pt", weights_only=True)


def _same(a, b):
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k
    oa, ob = a["optimizer"]["state"], b["optimizer"]["state"]
    assert oa.keys() == ob.keys()
    for k in oa:
        for name in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(torch.as_tensor(oa[k][name]), torch.as_tensor(ob[k][name]))


@pytest.mark.slow
def test_resume_is_exact_and_outputs_load(tmp_path):
    full = tmp_path / "full"
    r = Trainer(_cfg(2), full, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    assert r["dagger_rounds_done"] == 1 and r["ppo_updates_done"] == 2
    assert (full / "imitation.pt").is_file() and (full / "policy.pt").is_file()
    lp = load_policy(full / "policy.pt")
    assert lp.prediction == "cv" and lp.model.input_shape == (21, 192, 192)
    lines = (full / "progress.jsonl").read_text().splitlines()
    assert len(lines) == 3  # one DAgger round, two PPO updates

    part = tmp_path / "part"
    Trainer(_cfg(1), part, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    with pytest.raises(InputError, match="already holds a run"):
        Trainer(_cfg(2), part, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    Trainer(_cfg(2), part, TINY_POLICY, resume=True, show_progress=False,
            log=lambda s: None).run()
    _same(_state(full), _state(part))
    assert len((part / "progress.jsonl").read_text().splitlines()) == 3
    # another config cannot resume this run
    with pytest.raises(InputError, match="differs"):
        Trainer(_cfg(3, density="regular"), part, TINY_POLICY, resume=True,
                show_progress=False, log=lambda s: None).run()


@pytest.mark.slow
def test_cli_errors_are_one_line(tmp_path):
    def gp3(*args):
        return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", *args],
                              capture_output=True, text=True, timeout=120)

    r = gp3("train", "--run-dir", str(tmp_path / "x"), "--resume")
    assert r.returncode == 2 and "does not exist" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = gp3("train", "--run-dir", str(tmp_path / "x"), "--profile", "nope")
    assert r.returncode == 2 and "profile" in r.stderr
    r = gp3("train", "--run-dir", str(tmp_path / "x"), "--towns", "atlantis")
    assert r.returncode == 2 and "atlantis" in r.stderr
    r = gp3("train", "--run-dir", str(tmp_path / "x"), "--seed", "-5")
    assert r.returncode == 2
    (tmp_path / "file").write_text("")
    for run_dir, says in (("/proc/forbidden", "--run-dir /proc/forbidden: cannot create it"),
                          (str(tmp_path / "file"), "not a directory"),
                          (str(tmp_path / "file" / "sub"), "cannot create it")):
        r = gp3("train", "--run-dir", run_dir, "--ppo-updates", "1")
        assert r.returncode == 2 and says in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    for args, says in ((("--device", "tpu"), "--device 'tpu'"),
                       (("--device", "cuda:x"), "--device 'cuda:x'"),
                       (("--init", str(tmp_path / "none.pt")), "no such file")):
        r = gp3("train", "--run-dir", str(tmp_path / "y"), *args)
        assert r.returncode == 2 and says in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.slow
def test_ray_backend_two_local_workers(tmp_path):
    r = Trainer(_cfg(1, n_envs=2), tmp_path / "ray", TINY_POLICY, backend="ray",
                show_progress=False, log=lambda s: None).run()
    assert r["ppo_updates_done"] == 1 and r["ppo_env_steps"] == 24
    assert (tmp_path / "ray" / "policy.pt").is_file()


@pytest.mark.slow
def test_sigterm_keeps_the_last_update_and_resume_finishes(tmp_path):
    """SIGTERM mid-run: exit 130, the state of the last finished update is intact, --resume
    continues to the end."""
    import json
    import os
    import signal
    import time

    import yaml

    pol = tmp_path / "policy.yaml"
    pol.write_text(yaml.safe_dump({k: getattr(TINY_POLICY, k) for k in (
        "conv_channels", "conv_kernels", "conv_strides", "measurement_hidden", "state_hidden",
        "state_dim", "policy_hidden", "value_hidden")}))
    run = tmp_path / "run"
    args = [sys.executable, "-m", "gp3_ros.cli.main", "train", "--run-dir", str(run),
            "--policy-config", str(pol), "--towns", "town02", "--n-envs", "1", "--density",
            "empty", "--prediction", "cv", "--dagger-rounds", "0", "--rollout-steps", "8",
            "--threads", "1", "--quiet"]
    p = subprocess.Popen(args + ["--ppo-updates", "1000"], stderr=subprocess.PIPE, text=True)
    prog = run / "progress.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and (not prog.is_file() or
                                      len(prog.read_text().splitlines()) < 2):
        time.sleep(0.5)
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-500:]
    done = _state(run)["train_state"]["ppo_updates_done"]
    assert done >= 2
    r = subprocess.run(args + ["--resume", "--ppo-updates", str(done + 1), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-500:]
    assert json.loads(r.stdout)["ppo_updates_done"] == done + 1
    lines = [json.loads(x) for x in prog.read_text().splitlines()]
    assert [x["index"] for x in lines] == list(range(done + 1))


def _warm_cfg(rounds):
    cfg = _cfg(0)
    cfg.dagger.rounds = rounds
    cfg.dagger.warm_epochs = 1.5  # two checkpointed chunks: a pass and a half pass
    return cfg


@pytest.mark.slow
def test_warm_passes_train_on_earlier_labels_and_resume_exactly(tmp_path):
    src = tmp_path / "src"
    Trainer(_cfg(0), src, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    labels = src / "labels"
    full = tmp_path / "full"
    Trainer(_warm_cfg(1), full, TINY_POLICY, warm_labels=labels, show_progress=False,
            log=lambda s: None).run()
    phases = [json.loads(x)["phase"] for x in (full / "progress.jsonl").read_text().splitlines()]
    assert phases == ["warm", "warm", "dagger"]
    st = _state(full)["train_state"]
    assert st["warm_passes_done"] == 2 and st["labels"] == 2 * 24
    # interrupted right after the first warm pass was saved, then resumed: the same run
    part = tmp_path / "part"

    def stop_after_first_pass(line):
        if line.startswith("warm pass 0"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Trainer(_warm_cfg(1), part, TINY_POLICY, warm_labels=labels, show_progress=False,
                log=stop_after_first_pass).run()
    assert _state(part)["train_state"]["warm_passes_done"] == 1
    Trainer(_warm_cfg(1), part, TINY_POLICY, warm_labels=labels, resume=True,
            show_progress=False, log=lambda s: None).run()
    _same(_state(full), _state(part))
    assert (part / "progress.jsonl").read_text().count('"warm"') == 2


def test_stopped_labels_are_capped_per_minibatch():
    from gp3_ros.training.dagger import LabelStore, sampling_weights

    store = LabelStore((1, 2, 2), 1000)
    for i in range(100):  # 80 standing still, 20 moving
        v = 0.0 if i < 80 else 5.0
        store.add(np.zeros((1, 2, 2), np.uint8), np.array([0, 0, 0, v, 0]), np.zeros(2), 0)
    p = sampling_weights(store, 0.25)
    assert p is not None and abs(p.sum() - 1) < 1e-9
    assert abs(p[:80].sum() - 0.25) < 1e-9  # the stopped share of a draw
    assert sampling_weights(store, 0.9) is None  # 80 % is under a 90 % cap: uniform


def test_braking_labels_are_raised_to_their_floor_beside_the_stopped_cap():
    from gp3_ros.training.dagger import LabelStore, sampling_weights

    store = LabelStore((1, 2, 2), 1000)
    for i in range(100):  # 50 standing, 5 braking while moving, 45 cruising
        v, acc = (0.0, -1.0) if i < 50 else (5.0, -0.8) if i < 55 else (5.0, 0.3)
        store.add(np.zeros((1, 2, 2), np.uint8), np.array([0, 0, 0, v, 0]),
                  np.array([acc, 0.0]), 0)
    p = sampling_weights(store, 0.25, braking_fraction=0.3)
    assert abs(p.sum() - 1) < 1e-9
    assert abs(p[:50].sum() - 0.25) < 1e-9  # the cap still holds
    assert abs(p[50:55].sum() - 0.3) < 1e-9  # braking raised from 5 % to its floor
    assert np.allclose(p[55:], p[55])  # the rest keep their relative weights
    assert abs(p[55:].sum() - 0.45) < 1e-9
    # a floor under the collected share changes nothing but the cap: shared as collected
    q = sampling_weights(store, 0.25, braking_fraction=0.05)
    assert abs(q[50:55].sum() - 0.75 * 5 / 50) < 1e-9
    assert np.allclose(q[50:], q[50])
    # no floor: exactly the cap-only weights
    assert np.array_equal(sampling_weights(store, 0.25, 0.0), sampling_weights(store, 0.25))


def test_previous_action_input_off_ignores_the_previous_action():
    import dataclasses

    torch.manual_seed(0)
    bev = torch.randint(0, 255, (2, 192, 192, 21), dtype=torch.uint8)
    m1 = torch.tensor([[0.0, 0.0, 0.0, 3.0, 0.1]] * 2)
    m2 = torch.tensor([[1.0, 0.7, -0.5, 3.0, 0.1]] * 2)
    off = GP3NetPolicy(TINY_POLICY, 21, 192, 192).eval()
    on = GP3NetPolicy(dataclasses.replace(TINY_POLICY, previous_action_input=True),
                      21, 192, 192).eval()
    on.load_state_dict(off.state_dict())
    with torch.no_grad():
        assert torch.equal(off(bev, m1)[0].alpha, off(bev, m2)[0].alpha)
        assert not torch.equal(on(bev, m1)[0].alpha, on(bev, m2)[0].alpha)


def test_labels_keep_their_prediction_mode_and_a_none_run_zeroes_their_future(tmp_path):
    from gp3_ros.core.errors import InputError
    from gp3_ros.training.dagger import LabelStore

    bev = np.full((2, 2, 4), 200, np.uint8)  # (H, W, C): the network layout
    made = LabelStore((2, 2, 4), 10, prediction="cv")
    made.add(bev, np.zeros(5), np.zeros(2), 0)
    made.save_round(tmp_path / "round_000.npz", 0)
    none = LabelStore((2, 2, 4), 10, prediction="none", future_channels=2)
    none.load_round(tmp_path / "round_000.npz")
    out = none.batch(np.array([0]))[0][0]
    assert (out[..., :2] == 200).all() and (out[..., 2:] == 0).all()  # O_c/O_p kept, O_f emptied
    same = LabelStore((2, 2, 4), 10, prediction="cv", future_channels=2)
    same.load_round(tmp_path / "round_000.npz")
    assert (same.batch(np.array([0]))[0] == 200).all()
    with pytest.raises(InputError, match="recorded with O_f from prediction 'cv'"):
        LabelStore((2, 2, 4), 10, prediction="graph").load_round(tmp_path / "round_000.npz")


def test_channels_first_label_files_of_earlier_runs_load_in_the_network_layout(tmp_path):
    """Label files written (C, H, W) before the store kept the network layout load converted,
    pixel for pixel; a shape that is neither layout is refused in one line."""
    from gp3_ros.core.errors import InputError
    from gp3_ros.policy.layout import network_layout
    from gp3_ros.training.dagger import LabelStore

    rng = np.random.default_rng(0)
    chw = rng.integers(0, 256, (3, 4, 5), dtype=np.uint8)
    old = LabelStore((3, 4, 5), 10, prediction="cv")  # as an earlier run stored them
    old.add(chw, np.zeros(5), np.zeros(2), 0)
    old.save_round(tmp_path / "round_000.npz", 0)
    store = LabelStore((4, 5, 3), 10, prediction="cv")
    store.load_round(tmp_path / "round_000.npz")
    got = store.batch(np.array([0]))[0][0]
    assert np.array_equal(got, network_layout(chw))
    assert np.array_equal(got[1, 2], chw[:, 1, 2])  # pixel (1, 2) holds the channels in order
    with pytest.raises(InputError, match="bev_shape"):
        LabelStore((5, 4, 3), 10, prediction="cv").load_round(tmp_path / "round_000.npz")


def test_labels_of_the_first_follower_are_converted_exactly_to_the_stop_rule(tmp_path):
    """Version-1 files (no expert_version) get the current expert's labels: a stop demand
    (v_assigned = v + acc / gain <= 0.05) becomes a full brake, moving or standing; every other
    label, and a file already at the current version, is left as it was."""
    from gp3_ros.agents.autopilot import RouteFollowerAgent
    from gp3_ros.training.dagger import LabelStore, upgrade_follower_labels

    g = RouteFollowerAgent.GAIN
    #           (v, v_assigned): stopping at 3 m/s, standing at a red light, creeping to a stop
    #           0.3 -> 0, slowing to 2 (no stop), moving off, a clipped full brake
    cases = [(3.0, 0.0), (0.0, 0.0), (0.3, 0.0), (6.0, 2.0), (0.0, 5.0), (9.0, 0.0)]
    meas = np.zeros((len(cases), 5), np.float32)
    meas[:, 3] = [v for v, _ in cases]
    acc = np.clip([g * (va - v) for v, va in cases], -1.0, 1.0)
    old = np.stack([acc, np.full(len(cases), 0.2)], 1).astype(np.float32)
    new = upgrade_follower_labels(old, meas, 1)
    assert new[:, 0].tolist() == pytest.approx([-1.0, -1.0, -1.0, acc[3], acc[4], -1.0])
    assert (new[:, 1] == old[:, 1]).all()
    assert (upgrade_follower_labels(old, meas, RouteFollowerAgent.LABEL_VERSION) == old).all()

    bev = np.zeros((2, 2, 1), np.uint8)
    store = LabelStore((2, 2, 1), 100)
    for m, a in zip(meas, old):
        store.add(bev, m, a, 0)
    store.save_round(tmp_path / "round_000.npz", 0)
    with np.load(tmp_path / "round_000.npz") as z:  # a first-session file: no version key
        legacy = {k: z[k] for k in z.files if k != "expert_version"}
    np.savez(tmp_path / "round_001.npz", **legacy)
    current, converted = LabelStore((2, 2, 1), 100), LabelStore((2, 2, 1), 100)
    current.load_round(tmp_path / "round_000.npz")
    converted.load_round(tmp_path / "round_001.npz")
    assert np.array_equal(np.stack(current.actions), old)
    assert np.array_equal(np.stack(converted.actions), new)


def test_imitation_term_uses_only_the_labelled_rows():
    from gp3_ros.policy.distribution import BetaActions
    from gp3_ros.training.ppo import imitation_loss

    dist = BetaActions(torch.tensor([[2.0, 3.0], [4.0, 1.5], [1.2, 1.2]]),
                       torch.tensor([[3.0, 2.0], [1.5, 4.0], [5.0, 1.1]]))
    lab = torch.tensor([[0.5, -0.2], [float("nan"), float("nan")], [-1.0, 0.3]])
    want = -torch.stack([dist.log_prob(torch.tensor([[0.5, -0.2]]).expand(3, 2))[0],
                         dist.log_prob(torch.tensor([[-0.98, 0.3]]).expand(3, 2))[2]]).mean()
    assert float(imitation_loss(dist, lab, 0.02)) == pytest.approx(float(want), rel=1e-6)
    assert imitation_loss(dist, torch.full((3, 2), float("nan")), 0.02) is None


@pytest.mark.slow
def test_ppo_with_imitation_term_and_episodes_that_run_on(tmp_path):
    """dagger rounds 0 + bc_coef: the env gets the expert, the update logs its imitation NLL;
    continue_episodes changes what the second update sees (same seeds otherwise), and a run
    stopped after one update resumes to the end."""
    from dataclasses import replace

    def cfg(updates, go_on):
        c = _cfg(updates)
        return replace(c, dagger=replace(c.dagger, rounds=0),
                       ppo=replace(c.ppo, bc_coef=0.5, continue_episodes=go_on))

    runs = {}
    for go_on in (False, True):
        d = tmp_path / f"go_on_{go_on}"
        Trainer(cfg(2, go_on), d, TINY_POLICY, show_progress=False, log=lambda s: None).run()
        lines = [json.loads(x) for x in (d / "progress.jsonl").read_text().splitlines()]
        assert [x["phase"] for x in lines] == ["ppo", "ppo"]
        assert "bc_nll" not in lines[0] and np.isfinite(lines[1]["bc_nll"])  # 0: value only
        runs[go_on] = _state(d)
    assert any(not torch.equal(v, runs[True]["state_dict"][k])
               for k, v in runs[False]["state_dict"].items())
    part = tmp_path / "part"
    Trainer(cfg(1, True), part, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    r = Trainer(cfg(2, True), part, TINY_POLICY, resume=True, show_progress=False,
                log=lambda s: None).run()
    assert r["ppo_updates_done"] == 2


@pytest.mark.slow
def test_ppo_anchored_to_the_warm_start_resumes_with_the_same_reference(tmp_path):
    """``ref_kl_coef``: the reference (the policy as PPO starts, here after the DAgger round) is
    saved with the state, a run stopped after one PPO update resumes bit-identical to one that
    ran through, and the curve lines carry ``ref_kl``."""
    from dataclasses import replace

    def cfg(updates):
        c = _cfg(updates)
        return replace(c, ppo=replace(c.ppo, ref_kl_coef=1.0))

    full = tmp_path / "full"
    Trainer(cfg(3), full, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    lines = [json.loads(x) for x in (full / "progress.jsonl").read_text().splitlines()]
    assert [x["phase"] for x in lines] == ["dagger", "ppo", "ppo", "ppo"]
    assert all(np.isfinite(x["ref_kl"]) for x in lines[1:])
    st = _state(full)
    assert "reference_state_dict" in st
    # the reference is the policy PPO started from: the exported imitation model
    imit = load_policy(full / "imitation.pt").model.state_dict()
    assert all(torch.equal(v, imit[k]) for k, v in st["reference_state_dict"].items())
    part = tmp_path / "part"
    Trainer(cfg(2), part, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    Trainer(cfg(3), part, TINY_POLICY, resume=True, show_progress=False,
            log=lambda s: None).run()
    _same(st, _state(part))
    # a state saved without its reference cannot resume an anchored run
    old = _state(part)
    del old["reference_state_dict"]
    torch.save(old, part / "state.pt")
    with pytest.raises(InputError, match="reference policy"):
        Trainer(cfg(4), part, TINY_POLICY, resume=True, show_progress=False,
                log=lambda s: None).run()


def test_a_failed_close_terminates_the_workers_and_marks_the_env_closed(tmp_path):
    """An interrupt mid-step makes the vector env's close fail: the workers are terminated
    here and the env marked closed, so gymnasium's ``__del__`` does not retry the close at exit
    (a traceback after ``gp3 train: interrupted``)."""

    class Proc:
        def __init__(self, alive):
            self.alive, self.terminated, self.joined = alive, False, False

        def is_alive(self):
            return self.alive

        def terminate(self):
            self.terminated, self.alive = True, False

        def join(self, timeout=None):
            self.joined = True

    class Envs:
        closed = False

        def __init__(self):
            self.processes = [Proc(True), Proc(False)]

        def close(self, timeout=None, terminate=False):
            raise EOFError

    logs = []
    t = Trainer(_cfg(1), tmp_path / "r", TINY_POLICY, show_progress=False, log=logs.append)
    t.envs = Envs()
    t._close_envs()
    assert t.envs.closed and logs == ["closing the environment workers: EOFError (ignored)"]
    assert [p.terminated for p in t.envs.processes] == [True, False]
    assert all(p.joined for p in t.envs.processes)


def _heads_cfg(ppo_updates):
    """The frozen-encoder method on the tiny run: heads-only updates, overlapped collection,
    the actor's learning-rate ramp after a value warm-up, an anchor that halves every update."""
    return load_train_config(profile="cpu", overrides={
        "env": {"towns": ["town02"], "n_envs": 1, "density": "empty", "prediction": "cv",
                "max_episode_steps": 40},
        "dagger": {"rounds": 0},
        "ppo": {"rollout_steps": 12, "minibatch_size": 6, "epochs": 2, "value_warmup_updates": 1,
                "freeze_encoder": True, "overlap_collection": True, "actor_lr_ramp_updates": 2,
                "ref_kl_coef": 1.0, "ref_kl_halflife_updates": 1.0, "target_kl": 0.0},
        "run": {"ppo_updates": ppo_updates, "seed": 3, "torch_threads": 1}})


@pytest.mark.slow
def test_frozen_encoder_trains_the_heads_from_features_and_resumes_from_a_small_state(tmp_path):
    warm = tmp_path / "warm"
    Trainer(_cfg(0), warm, TINY_POLICY, show_progress=False, log=lambda s: None).run()
    init = warm / "imitation.pt"
    start = load_policy(init).model.state_dict()

    full = tmp_path / "full"
    Trainer(_heads_cfg(3), full, TINY_POLICY, init_checkpoint=init, show_progress=False,
            log=lambda s: None).run()
    end = load_policy(full / "policy.pt").model.state_dict()
    enc = [k for k in start if k.startswith("encoder.")]
    assert enc and all(torch.equal(start[k], end[k]) for k in enc)  # the encoder is frozen
    assert not torch.equal(start["value_head.0.weight"], end["value_head.0.weight"])
    assert not torch.equal(start["alpha_head.weight"], end["alpha_head.weight"])  # after warm-up
    st = _state(full)
    assert not any(k.startswith("encoder.") for k in st["state_dict"])  # heads only
    assert not any(k.startswith("encoder.") for k in st["reference_state_dict"])
    assert st["frozen_encoder"]["path"] == str(init)
    recs = [json.loads(x) for x in (full / "progress.jsonl").read_text().splitlines()]
    assert [r["lagged"] for r in recs] == [False, True, True]  # overlap: one update behind
    lr = _heads_cfg(3).ppo.learning_rate  # warm-up (actor still), then the ramp over 2 updates
    assert [r["actor_lr"] for r in recs] == pytest.approx([0.0, 0.5 * lr, lr])
    assert [r["ref_kl_coef"] for r in recs] == pytest.approx([1.0, 0.5, 0.25])
    assert all(np.isfinite(r["lag_weight_mean"]) for r in recs[1:])
    assert np.isnan(recs[0]["lag_weight_mean"])

    part = tmp_path / "part"
    Trainer(_heads_cfg(2), part, TINY_POLICY, init_checkpoint=init, show_progress=False,
            log=lambda s: None).run()
    other = tmp_path / "other.pt"
    other.write_bytes(init.read_bytes() + b"")  # same bytes: accepted
    Trainer(_heads_cfg(3), part, TINY_POLICY, init_checkpoint=other, resume=True,
            show_progress=False, log=lambda s: None).run()
    assert _state(part)["train_state"]["ppo_updates_done"] == 3
    with pytest.raises(InputError, match="pass it again as --init"):
        Trainer(_heads_cfg(4), part, TINY_POLICY, resume=True, show_progress=False,
                log=lambda s: None).run()
    Trainer(_cfg(1), tmp_path / "warm2", TINY_POLICY, show_progress=False,
            log=lambda s: None).run()
    with pytest.raises(InputError, match="is not the frozen encoder's"):
        Trainer(_heads_cfg(4), part, TINY_POLICY, resume=True, show_progress=False,
                init_checkpoint=tmp_path / "warm2" / "policy.pt", log=lambda s: None).run()


class _ScriptedCollector:
    """A collector whose episodes end on a script: worker 0 is cut by the step cap (truncated)
    at step 1, worker 1 crashes (terminated) at step 1; rewards 1 everywhere."""

    def __init__(self, rng):
        self.n, self.env_steps, self.busy_s, self.t = 2, 0, 0.0, 0
        self.rng = rng
        self.labels = np.full((2, 2), np.nan, np.float32)
        self.episode_start = np.ones(2, np.float32)
        self.obs = self._obs()

    def _obs(self):
        return {"bev": self.rng.integers(0, 256, (2, 8, 8, 1), dtype=np.uint8),
                "measurements": self.rng.normal(size=(2, 5)).astype(np.float32)}

    def reset(self, seeds):
        self.obs = self._obs()

    def step(self, actions):
        from gp3_ros.training.rollout import StepOut

        self.t += 1
        self.env_steps += 2
        end = self.t == 2
        trunc, term = np.array([end, False]), np.array([False, end])
        final = [self._obs() if end else None, self._obs() if end else None]
        final = [None if f is None else {k: v[0] for k, v in f.items()} for f in final]
        if end:
            self.final = final
        self.obs = self._obs()
        self.episode_start = (trunc | term).astype(np.float32)
        return StepOut(self.obs, np.ones(2, np.float32), term, trunc, final, self.labels)


def test_a_truncated_episode_is_bootstrapped_with_the_critic_and_a_terminated_one_is_not(
        tmp_path):
    from gp3_ros.training.buffer import RolloutBuffer

    cfg = load_train_config(profile="cpu", overrides={
        "ppo": {"rollout_steps": 8, "gamma": 0.9}, "dagger": {"rounds": 0}})
    tiny = PolicyConfig(conv_channels=[4], conv_kernels=[3], conv_strides=[2],
                        measurement_hidden=[8], state_hidden=8, state_dim=8, policy_hidden=8,
                        value_hidden=8, bf16_autocast=False)
    torch.manual_seed(0)
    model = GP3NetPolicy(tiny, 1, 8, 8).eval()
    trainer = Trainer(cfg, tmp_path / "run", tiny, show_progress=False, log=lambda s: None)
    trainer._first_update = 0
    col = _ScriptedCollector(np.random.default_rng(0))
    buf = RolloutBuffer(8, 2, (8, 8, 1))

    class Bar:
        def update(self, n):
            pass

    trainer._collect_rollout(model, col, buf, 0, Bar())
    fo = col.final[0]
    with torch.no_grad():
        _, v = model(torch.from_numpy(fo["bev"][None]), torch.from_numpy(fo["measurements"][None]))
    assert buf.rewards[1, 0] == pytest.approx(1.0 + 0.9 * float(v[0]), rel=1e-6)  # cut: V(final)
    assert buf.rewards[1, 1] == 1.0  # crashed: no bootstrap
    assert (np.delete(buf.rewards, 1, axis=0) == 1.0).all()  # no other step is touched
    assert buf.episode_starts[2].tolist() == [1.0, 1.0]  # both begin anew after step 1
