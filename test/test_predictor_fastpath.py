"""The native passes of the fast inference path (scene-graph inputs, decoder start, point
estimate of the head, stacked encoders) against the reference path of ``model.py`` and against
their PyTorch fallbacks."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from gp3_ros.prediction.graph import ModelConfig, native
from gp3_ros.prediction.graph.fast import (FastInference, _torch_head_post, _torch_start,
                                           encode_joint, encoder_key)
from gp3_ros.prediction.graph.model import GraphTrajectron

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _forced(monkeypatch):
    """The native passes on any CPU (``auto`` leaves them off without AVX-512), built anew."""
    monkeypatch.setenv("GP3_NATIVE", "1")
    monkeypatch.setattr(native, "_STATE", {})


def _lib():
    lib = native.library()
    if lib is None:  # no compiler here: the fallback is covered by test_predictor_native
        pytest.skip(f"native library not available: {native.status()}")
    return lib


def _config(**kw) -> ModelConfig:
    base = dict(node_hidden=8, edge_hidden=4, future_hidden=8, decoder_hidden=16,
                gmm_components=3, latent_values=4, pz_hidden=8, attention_hidden=4,
                neighbour_classes=["vehicle", "pedestrian"], edge_radius=5.0)
    base.update(kw)
    return ModelConfig(**base)


def _scene(n: int, spread: float, seed: int, h: int = 8):
    """World-frame histories of ``n`` agents (about ``spread`` m apart, up to 60 m from the
    origin): partial histories, an agent standing still, a slow one, classes mixed."""
    g = torch.Generator().manual_seed(seed)
    n_all, n = n, max(n, 5)
    start = (torch.rand(n, 1, 2, generator=g) - 0.5) * 2 * spread + 40.0
    vel = torch.randn(n, 1, 2, generator=g) * 1.5
    xy = start + vel * torch.arange(h)[None, :, None] * 0.4
    xy = xy + torch.randn(n, h, 2, generator=g) * 0.05
    valid = torch.ones(n, h, dtype=torch.bool)
    valid[1, :5] = False  # appears mid-history
    valid[2, :7] = False  # one point
    xy[3] = xy[3, -1]  # standing still
    xy[4] = xy[4, -1] + (torch.arange(h)[:, None] - h + 1) * torch.tensor([0.03, 0.01])  # slow
    xy[~valid] = 0.0
    cls = (torch.arange(n) % 3 == 0).long()  # 0 vehicle, 1 pedestrian
    return xy[:n_all], valid[:n_all], cls[:n_all]


@pytest.mark.parametrize("classes", [["vehicle"], ["vehicle", "pedestrian"]])
@pytest.mark.parametrize("heading", [True, False])
@pytest.mark.parametrize("n,spread", [(1, 5.0), (7, 4.0), (40, 20.0)])
def test_native_scene_inputs_equal_the_reference_prepare(classes, heading, n, spread,
                                                          monkeypatch):
    _lib()
    m = GraphTrajectron(_config(neighbour_classes=classes, heading_normalise=heading,
                                edge_radius=6.0, heading_min_speed=0.2)).eval()
    fi = FastInference(m)
    xy, valid, cls = _scene(n, spread, seed=n)
    mask = ~torch.eye(n, dtype=torch.bool)  # an agent is not its own neighbour
    args = (xy, valid, xy, valid, cls, mask)
    with torch.inference_mode():
        ref = m.prepare(*args)
        got = fi.prepare(*args)
        with monkeypatch.context() as mp:  # the PyTorch fallback of the fast path
            mp.setitem(native._STATE, "lib", None)
            fb = fi.prepare(*args)
    if n > 1:
        assert float(ref.edge_any.sum()) > 0  # edges exist...
        assert float(ref.edge_any.sum()) < ref.edge_any.numel() or n < 10  # ...not everywhere
    for k in ("origin", "rot", "node", "edges", "edge_any", "v_now"):
        r, a, b = getattr(ref, k), getattr(got, k), getattr(fb, k)
        assert a.shape == r.shape and a.dtype == r.dtype, k
        # float32 rounding of world coordinates up to 60 m (the reference sums them before
        # moving to the target's frame; the native pass sums relative positions in double)
        assert torch.allclose(a, r, rtol=1e-5, atol=2e-6), (k, float((a - r).abs().max()))
        assert torch.allclose(b, r, rtol=1e-5, atol=2e-6), k


def test_native_scene_inputs_reject_inconsistent_shapes():
    lib = _lib()
    st = torch.zeros(5, 8, 6)
    ok = dict(node_valid=torch.ones(2, 8, dtype=torch.bool),
              nb_valid=torch.ones(3, 8, dtype=torch.bool), mask=None,
              nb_type=torch.zeros(3, dtype=torch.int64), lut=torch.zeros(256, 8),
              scale=torch.ones(6))
    native.scene_inputs(lib, st, *ok.values(), 3.0, True, 0.2, 0.4, 1)
    with pytest.raises(ValueError, match="shapes"):
        native.scene_inputs(lib, torch.zeros(4, 8, 6), *ok.values(), 3.0, True, 0.2, 0.4, 1)
    bad = dict(ok, nb_type=torch.zeros(3, dtype=torch.int32))
    with pytest.raises(ValueError, match="nb_type"):
        native.scene_inputs(lib, st, *bad.values(), 3.0, True, 0.2, 0.4, 1)


def test_native_head_post_equals_the_torch_fallback():
    lib = _lib()
    g = torch.Generator().manual_seed(3)
    rows, t_len, kk = 23, 7, 16

    class Cfg:
        log_sigma_min, log_sigma_max, dt = -4.0, 3.0, 0.4

    p = torch.randn(rows, t_len, 5 * kk, generator=g) * 2
    p[:, :, 3 * kk:] += torch.linspace(-8, 8, 2 * kk)  # log stds beyond both clamps
    p[0, :, :kk] = 0.5  # exact ties: the first maximal component, as torch.argmax
    bias = torch.randn(5 * kk, generator=g)
    v0 = torch.randn(rows, 2, generator=g)
    steps = torch.arange(1, t_len + 1, dtype=torch.float32)[:, None]
    mu_r, sig_r = torch.empty(rows, t_len, 2), torch.empty(rows, t_len)
    _torch_head_post(p + bias, v0, kk, Cfg, steps, mu_r, sig_r)
    mu, sig = torch.empty(rows, t_len, 2), torch.empty(rows, t_len)
    native.head_post(lib, p, v0, kk, Cfg.log_sigma_min, Cfg.log_sigma_max, Cfg.dt, mu, sig,
                     bias)
    assert torch.allclose(mu, mu_r, rtol=1e-5, atol=1e-5)
    assert torch.allclose(sig, sig_r, rtol=1e-5, atol=1e-6)
    mu2, sig2 = torch.empty(rows, t_len, 2), torch.empty(rows, t_len)
    native.head_post(lib, (p + bias).contiguous(), v0, kk, -4.0, 3.0, 0.4, mu2, sig2)
    assert torch.allclose(mu2, mu, rtol=1e-6, atol=1e-6) and torch.allclose(sig2, sig)
    with pytest.raises(ValueError):
        native.head_post(lib, p[:, :, :-1], v0, kk, -4.0, 3.0, 0.4, mu, sig)


def test_native_decoder_start_equals_the_torch_fallback():
    lib = _lib()
    m = GraphTrajectron(_config(decoder_hidden=40, latent_values=6)).eval()
    fi = FastInference(m)
    g = torch.Generator().manual_seed(4)
    b, k, n = 5, 3, 19  # rows past b k are padding
    x = torch.randn(b, m.x_dim, generator=g)
    log_pz = torch.log_softmax(torch.randn(b, 6, generator=g), -1)
    v_now = torch.randn(b, 2, generator=g)
    with torch.inference_mode():
        top, a = fi.decoder_start(x, log_pz, k)
        bufs = [torch.full((n, w), 9.0) for w in (4 * 40, 40, 40, 2)]
        ref = [torch.full((n, w), 9.0) for w in (4 * 40, 40, 40, 2)]
        native.dec_start(lib, a, fi.w_z, top.indices, v_now, k, *bufs)
        _torch_start(fi, a, top.indices, v_now, k, *ref)
    for u, v in zip(bufs, ref):
        assert torch.allclose(u, v, rtol=1e-6, atol=1e-6)
        assert torch.all(u[b * k:] == 0)
    assert torch.equal(bufs[3][:b * k].reshape(b, k, 2), v_now[:, None].expand(b, k, 2))
    with pytest.raises(ValueError):
        native.dec_start(lib, a, fi.w_z, top.indices, v_now, k, *(t[:b * k - 1] for t in bufs))


def test_encode_joint_equals_each_models_own_encoder():
    """Stacked encoders (rows padded to the largest batch) give each model's own encoding,
    whatever the batch sizes, with a model of other sizes in the same call, and across repeated
    calls (reused buffers); without the native library each model's nn.LSTM runs."""
    torch.manual_seed(0)
    ms = [GraphTrajectron(_config(neighbour_classes=c, node_hidden=nh)).eval()
          for c, nh in ((["pedestrian"], 8), (["vehicle"], 8), (["vehicle", "pedestrian"], 6))]
    fis = [FastInference(m) for m in ms]
    assert encoder_key(fis[0]) == encoder_key(fis[1]) != encoder_key(fis[2])
    with torch.inference_mode():
        for sizes, seed in (((5, 12, 3), 1), ((12, 1, 7), 2), ((4, 4, 4), 3)):
            items = []
            for fi, n in zip(fis, sizes):
                xy, valid, cls = _scene(n, 4.0, seed=seed + n)
                items.append((fi, fi.prepare(xy, valid, xy, valid, cls,
                                             ~torch.eye(n, dtype=torch.bool))))
            refs = [m.encode(inp) for m, (_, inp) in zip(ms, items)]
            for lib_on in (True, False):
                saved = native._STATE.get("lib"), "lib" in native._STATE
                if not lib_on:
                    native._STATE["lib"] = None
                try:
                    got = encode_joint(items)
                finally:
                    if not lib_on:
                        if saved[1]:
                            native._STATE["lib"] = saved[0]
                        else:
                            native._STATE.pop("lib", None)
                for r, a, (fi, inp) in zip(refs, got, items):
                    assert a.shape == r.shape
                    assert torch.allclose(a, r, atol=1e-5), float((a - r).abs().max())
                    assert torch.allclose(fi.encode_reference(inp), r, atol=1e-5)
                assert float(refs[0].abs().max()) > 1e-3


# Appended to a revision's predictor.py: its predictions move 1 m in x, so a baseline that ran
# this tree's code instead of the revision's would show no difference.
_SHIFT_ONE_METRE = """

_gp3_test_unshifted_predict = GraphPredictor.predict


def _gp3_test_shifted_predict(self, *args, **kwargs):
    out = _gp3_test_unshifted_predict(self, *args, **kwargs)
    out.xy[..., 0] += 1.0
    return out


GraphPredictor.predict = _gp3_test_shifted_predict
"""


def test_bench_baseline_rev_times_the_revisions_own_code_beside_this_tree(tmp_path, monkeypatch):
    """``--baseline-rev REV`` runs REV's ``fast.py`` / ``predictor.py`` from git: a revision whose
    predictor is this tree's gives the same predictions, one whose predictor shifts them by 1 m
    gives exactly that difference; an unknown revision is a one-line error."""
    import shutil
    import subprocess
    from pathlib import Path

    from gp3_ros.benchmarks.predictor import _baseline_rev, make_scene
    from gp3_ros.core.errors import InputError
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    graph = Path(__file__).resolve().parents[1] / "gp3_ros" / "prediction" / "graph"
    repo = tmp_path / "repo"
    inside = repo / "gp3_ros" / "prediction" / "graph"
    inside.mkdir(parents=True)

    def git(*args):
        subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                       env={**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
                            "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"})

    git("init", "-q")
    for name in ("fast.py", "predictor.py"):
        shutil.copy(graph / name, inside / name)
    git("add", "-A")
    git("commit", "-q", "-m", "this tree")
    git("tag", "same")
    (inside / "predictor.py").write_text((graph / "predictor.py").read_text() + _SHIFT_ONE_METRE)
    git("commit", "-q", "-am", "shifted")
    git("tag", "shifted")
    monkeypatch.setenv("GIT_DIR", str(repo / ".git"))  # the bench's `git show` reads this repo

    cfg = load_predictor_config()
    torch.manual_seed(0)
    gp = GraphPredictor(ModelRunner(GraphTrajectron(cfg.vehicle.model), "vehicle"),
                        ModelRunner(GraphTrajectron(cfg.pedestrian.model), "pedestrian"), cfg)
    scene = make_scene(6, 4, seed=2)
    same = _baseline_rev(gp, scene, "same", 3)
    assert same["rev"] == "same" and same["this_tree_cpu_ms"] > 0 and same["baseline_cpu_ms"] > 0
    assert same["max_abs_xy_this_tree_vs_baseline_m"] < 1e-4  # the same function
    shifted = _baseline_rev(gp, scene, "shifted", 3)
    assert shifted["max_abs_xy_this_tree_vs_baseline_m"] == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(InputError, match="baseline-rev"):
        _baseline_rev(gp, make_scene(2, 1), "no-such-revision-xyz", 1)


def test_bench_floor_counts_the_decoder_products_of_the_scene():
    """``gp3 bench predictor --floor``: rows = targets x inference modes of the larger model
    (the padding of ``decode_joint``), the FLOPs of 7 recurrent and one head product, and a
    model missing from the scene is not counted."""
    from gp3_ros.benchmarks.predictor import _products_floor, make_scene
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    cfg = load_predictor_config()
    gp = GraphPredictor(ModelRunner(GraphTrajectron(cfg.vehicle.model), "vehicle"),
                        ModelRunner(GraphTrajectron(cfg.pedestrian.model), "pedestrian"), cfg)
    r = _products_floor(gp, make_scene(50, 30), 2)
    kv, kp = cfg.vehicle.model.inference_modes, cfg.pedestrian.model.inference_modes
    sh = r["shapes"]
    assert sh["models"] == 2 and sh["rows"] == max(50 * kv, 30 * kp) and sh["hidden"] == 128
    want = 2 * 2 * sh["rows"] * 128 * (7 * 512 + 7 * sh["head_outputs"]) / 1e6
    assert r["mflop"] == pytest.approx(want) and r["cpu_ms"] > 0 and r["gflop_per_s"] > 0
    only_vehicles = _products_floor(gp, make_scene(50, 0), 2)["shapes"]
    assert only_vehicles["models"] == 1 and only_vehicles["rows"] == 50 * kv


@pytest.mark.parametrize("estimate,k", [("expected", 5), ("expected", 1), ("most_likely", 3)])
def test_native_finish_equals_the_torch_combination(estimate, k, monkeypatch):
    _lib()
    m = GraphTrajectron(_config(latent_estimate=estimate)).eval()
    fi = FastInference(m)
    g = torch.Generator().manual_seed(k)
    b, t_len = 9, 7
    xy, valid, cls = _scene(b, 4.0, seed=k)
    with torch.inference_mode():
        inp = fi.prepare(xy, valid, xy, valid, cls, ~torch.eye(b, dtype=torch.bool))
    mu = torch.randn(b, k, t_len, 2, generator=g) * 3
    sig = torch.rand(b, k, t_len, generator=g) + 0.1
    log_p = torch.log_softmax(torch.randn(b, k, generator=g), -1) + 0.3  # not normalised
    got = fi.finish(inp, mu, sig, log_p)
    with monkeypatch.context() as mp:
        mp.setitem(native._STATE, "lib", None)
        ref = fi.finish(inp, mu, sig, log_p)
    mean, msig = m.combine_modes(mu, sig, log_p)  # the reference path's combination
    assert np.allclose(got[0], m.to_world(inp, mean).numpy(), rtol=1e-5, atol=1e-5)
    assert np.allclose(got[1], msig.numpy(), rtol=1e-5, atol=1e-6)
    for a, r in zip(got, ref):
        assert a.shape == r.shape and a.dtype == r.dtype
        assert np.allclose(a, r, rtol=1e-5, atol=1e-5)
    assert np.allclose(got[4].sum(-1), 1.0, atol=1e-6)


def test_cv_component_is_constant_velocity_and_the_fast_path_keeps_it():
    """``cv_component``: component 0's velocity mean is the last velocity exactly (the reference
    decoder, the samples' mixture, and the fast path with its head rows zeroed), an untrained
    model predicts constant velocity, and the fast path equals the reference."""
    from gp3_ros.core.config import from_dict, to_dict
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    assert ModelConfig().cv_component is False  # the default of checkpoints before the key
    legacy = to_dict(_config())
    legacy.pop("cv_component")
    assert from_dict(ModelConfig, legacy, "config").cv_component is False
    torch.manual_seed(0)
    cfg = _config(cv_component=True, neighbour_classes=["pedestrian"], inference_modes=3)
    m = GraphTrajectron(cfg).eval()
    g = torch.Generator().manual_seed(5)
    x = torch.randn(6, m.x_dim, generator=g)
    v = torch.randn(6, 2, generator=g)
    with torch.inference_mode():
        lp = torch.log_softmax(m.p_z(x), -1)
        mu, sig, _ = m.top_modes(x, lp, v, 3)  # untrained: the CV component is the heaviest
        cv = v[:, None, None] * (torch.arange(1, cfg.horizon + 1)[None, None, :, None] * cfg.dt)
        assert torch.allclose(mu, cv.expand_as(mu), atol=1e-6)
        with torch.no_grad():  # trained-like weights: other components win somewhere
            m.head.weight.normal_(0, 0.3, generator=g)
            m.head.bias.normal_(0, 1.0, generator=g)
            m.head.bias[0] = 1.5  # the CV component the heaviest in some steps, not all
        gm = m.decode(x, m.latent_onehot(lp.topk(3, -1).indices), v)
        assert torch.equal(gm.mu[..., 0, :], v[:, None, None].expand_as(gm.mu[..., 0, :]))
        assert float((gm.mu[..., 1:, :] - v[:, None, None, None]).abs().max()) > 0.1
    r = ModelRunner(m, "pedestrian")
    xy, valid, cls = _scene(9, 3.0, seed=2)
    from gp3_ros.core.state import PEDESTRIAN
    from gp3_ros.prediction.interface import AgentHistories

    h = AgentHistories(np.arange(9), np.full(9, PEDESTRIAN, np.uint8), xy.double().numpy(),
                       valid.numpy(), 0.4)
    from dataclasses import replace

    from gp3_ros.prediction.graph import load_predictor_config

    pc = load_predictor_config()
    pc = replace(pc, inference=replace(pc.inference, decoder_precision="fp32"))
    a = GraphPredictor(None, r, pc).predict(h)
    b = GraphPredictor(None, r, pc, reference=True).predict(h)
    assert np.allclose(a.xy, b.xy, rtol=1e-5, atol=1e-5)
    assert np.allclose(a.mode_xy, b.mode_xy, rtol=1e-5, atol=1e-5)
    m2 = GraphTrajectron(_config(neighbour_classes=["pedestrian"], inference_modes=3)).eval()
    m2.load_state_dict(m.state_dict())  # same weights without the key: not CV
    assert not np.allclose(GraphPredictor(None, ModelRunner(m2, "pedestrian"), pc).predict(h).xy,
                           a.xy, atol=1e-3)
