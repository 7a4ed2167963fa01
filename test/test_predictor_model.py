"""The graph predictor's network, scene graph, batched predictor and checkpoint validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.prediction.checkpoint import load_checkpoint, save_checkpoint
from gp3_ros.prediction.graph import ModelConfig, TrainConfig
from gp3_ros.prediction.graph.blend_fit import (ETH_UCY_SCENE_FILES, ade_fde, blend_inputs,
                                                ensemble_inputs, fit_learned_blend,
                                                learned_blend_errors, learned_blend_weight,
                                                learned_blend_xy, nested_scene_roots)
from gp3_ros.prediction.graph.model import GraphTrajectron, VelocityGMM, backward_states
from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner
from gp3_ros.prediction.graph.scene_graph import (edges_within_radius, modulating_filter,
                                                  neighbour_sums)
from gp3_ros.prediction.interface import AgentHistories

torch.set_num_threads(1)


def small_config(**kw) -> ModelConfig:
    base = dict(node_hidden=8, edge_hidden=4, future_hidden=8, decoder_hidden=16,
                gmm_components=3, latent_values=4, pz_hidden=8, attention_hidden=4,
                neighbour_classes=["vehicle", "pedestrian"], edge_radius=5.0)
    base.update(kw)
    return ModelConfig(**base)


def histories(n: int, seed: int = 0, h: int = 8) -> AgentHistories:
    rng = np.random.default_rng(seed)
    start = rng.uniform(-20, 20, (n, 1, 2))
    vel = rng.normal(0, 2, (n, 1, 2))
    xy = start + vel * np.arange(h)[None, :, None] * 0.4
    valid = np.ones((n, h), bool)
    if n > 2:
        valid[1, :6] = False  # a new agent with two points
        valid[2, :7] = False  # a new agent with one point
    cls = np.where(np.arange(n) % 3 == 0, PEDESTRIAN, VEHICLE).astype(np.uint8)
    return AgentHistories(np.arange(n, dtype=np.int64) + 100, cls, xy, valid, 0.4)


# ----------------------------------------------------------------------------- scene graph
def test_edges_appear_and_vanish_with_distance_and_filter_ramps():
    h = 10
    node = torch.zeros(1, h, 2)
    # neighbour approaches from 10 m to 0 then leaves again: within 3 m at steps 4..6
    d = torch.tensor([10.0, 8, 6, 4, 2.5, 1, 2.5, 4, 6, 8])
    nb = torch.stack([d, torch.zeros(h)], -1)[None, None]
    valid = torch.ones(1, 1, h, dtype=torch.bool)
    edge = edges_within_radius(node, torch.ones(1, h, dtype=torch.bool), nb, valid, 3.0)
    assert edge[0, 0].tolist() == [False] * 4 + [True] * 3 + [False] * 3
    w = modulating_filter(edge, [0.25, 0.5, 0.75, 1.0], [1.0, 0.0])[0, 0]
    # ramps in over the first steps, lingers one step after leaving, then is gone
    assert w.tolist() == pytest.approx([0, 0, 0, 0, 0.25, 0.5, 0.75, 0.75, 0, 0])
    # an unobserved neighbour has no edge even when close
    valid[..., 5] = False
    edge2 = edges_within_radius(node, torch.ones(1, h, dtype=torch.bool), nb, valid, 3.0)
    assert not edge2[0, 0, 5]


def test_filter_edge_present_from_the_start_is_established():
    e = torch.ones(1, 4, dtype=torch.bool)
    assert modulating_filter(e, [0.25, 0.5, 1.0], [1.0, 0.0])[0].tolist() == [1.0] * 4


def test_neighbour_sums_per_type_weighted():
    states = torch.arange(2 * 3 * 1 * 2, dtype=torch.float32).reshape(1, 3, 1, 4)[..., :4]
    states = states.reshape(1, 3, 1, 4)
    w = torch.tensor([[[1.0], [0.5], [1.0]]])
    types = torch.tensor([[0, 0, 1]])
    s, tot = neighbour_sums(states, w, types, 2)
    assert torch.allclose(tot[0, :, 0], torch.tensor([1.5, 1.0]))
    assert torch.allclose(s[0, 0, 0], states[0, 0, 0] + 0.5 * states[0, 1, 0])
    assert torch.allclose(s[0, 1, 0], states[0, 2, 0])
    # a neighbour of no type (index == n_types) is ignored
    s2, _ = neighbour_sums(states, w, torch.tensor([[0, 2, 2]]), 2)
    assert torch.allclose(s2[0, 0, 0], states[0, 0, 0]) and torch.all(s2[0, 1] == 0)


# ----------------------------------------------------------------------------- dynamics
def test_backward_differences_do_not_use_the_future():
    xy = torch.tensor([[[0.0, 0], [1, 0], [3, 0], [6, 0]]])
    st = backward_states(xy, torch.ones(1, 4, dtype=torch.bool), 1.0)
    assert st[0, :, 2].tolist() == [0, 1, 2, 3]  # v_t = p_t - p_{t-1}
    assert st[0, :, 4].tolist() == [0, 0, 1, 1]  # a_t = v_t - v_{t-1}
    # changing the last point changes only the last velocity / acceleration
    xy2 = xy.clone()
    xy2[0, -1, 0] = 10
    st2 = backward_states(xy2, torch.ones(1, 4, dtype=torch.bool), 1.0)
    assert torch.equal(st[0, :-1], st2[0, :-1])


def test_integration_of_known_velocities_and_covariance_growth():
    cfg = small_config(gmm_components=1, latent_values=1, dt=0.5)
    m = GraphTrajectron(cfg)
    t = cfg.horizon
    v = torch.tensor([1.0, 2.0]).expand(1, 1, t, 1, 2).clone()
    v[..., 3:, :, 0] = -1.0  # turns back after three steps
    g = VelocityGMM(torch.zeros(1, 1, t, 1), v, torch.full((1, 1, t, 1, 2), np.log(0.2)),
                    torch.zeros(1, 1, t, 1))
    pg = m.integrate(g)
    x = np.cumsum([1, 1, 1, -1, -1, -1, -1][:t]) * 0.5
    y = np.arange(1, t + 1) * 2.0 * 0.5
    assert np.allclose(pg.mu[0, 0, :, 0, 0].numpy(), x)
    assert np.allclose(pg.mu[0, 0, :, 0, 1].numpy(), y)
    var = pg.cov[0, 0, :, 0, 0].numpy()
    assert np.allclose(var, np.arange(1, t + 1) * 0.25 * 0.04)  # Sigma_t = t dt^2 sigma_v^2
    assert np.all(np.diff(var) > 0)


# ----------------------------------------------------------------------------- batching
@pytest.mark.parametrize("n", [0, 1, 2, 7, 40])
def test_predictor_shapes_and_masking(n):
    torch.manual_seed(0)
    cfg = small_config(inference_modes=3)
    runner = ModelRunner(GraphTrajectron(cfg), "vehicle")
    ped = ModelRunner(GraphTrajectron(small_config(inference_modes=2)), "pedestrian")
    gp = GraphPredictor(vehicle=runner, pedestrian=ped)
    h = histories(n)
    p = gp.predict(h).check()
    assert p.xy.shape == (n, cfg.horizon, 2) and p.sigma.shape == (n, cfg.horizon)
    assert np.all(np.isfinite(p.xy)) and np.all(p.sigma >= 0)
    assert np.array_equal(p.ids, h.ids)
    if n:
        assert p.mode_xy.shape == (n, 3, cfg.horizon, 2)
        assert np.allclose(p.mode_prob.sum(1), 1.0)
    if n > 2:  # the agent with a single point falls back to constant velocity = standing
        assert np.allclose(p.xy[2], h.xy[2, -1])


def test_far_agents_do_not_influence_and_near_agents_do():
    torch.manual_seed(0)
    cfg = small_config(neighbour_classes=["vehicle"], edge_radius=10.0)
    m = GraphTrajectron(cfg)
    with torch.no_grad():  # make the edge path matter
        for p in m.parameters():
            p.add_(torch.randn_like(p) * 0.3)
    gp = GraphPredictor(vehicle=ModelRunner(m, "vehicle"), pedestrian=None)
    base = np.zeros((1, 8, 2))
    base[0, :, 0] = np.arange(8) * 0.4 * 5
    far = base + np.array([0.0, 500.0])
    near = base + np.array([0.0, 4.0])

    def pred(other):
        xy = np.concatenate([base, other])
        h = AgentHistories(np.array([1, 2]), np.array([VEHICLE, VEHICLE], np.uint8), xy,
                           np.ones((2, 8), bool))
        return gp.predict(h).xy[0]

    alone = gp.predict(AgentHistories(np.array([1]), np.array([VEHICLE], np.uint8), base,
                                      np.ones((1, 8), bool))).xy[0]
    assert np.allclose(pred(far), alone, atol=1e-5)
    assert not np.allclose(pred(near), alone, atol=1e-4)


def test_batched_equals_one_by_one_without_neighbours():
    torch.manual_seed(1)
    cfg = small_config(neighbour_classes=["vehicle"], edge_radius=1.0)
    gp = GraphPredictor(vehicle=ModelRunner(GraphTrajectron(cfg), "vehicle"), pedestrian=None)
    h = histories(6, seed=3)
    h.agent_class[:] = VEHICLE
    h.valid[:] = True
    all_at_once = gp.predict(h).xy
    for i in range(6):
        one = gp.predict(h.select(np.arange(6) == i)).xy[0]
        assert np.allclose(one, all_at_once[i], atol=1e-4)


# ----------------------------------------------------------------------------- fast inference
def _perturbed(cfg: ModelConfig, seed: int) -> GraphTrajectron:
    """A model whose every path (edges, attention, all GMM components) matters."""
    torch.manual_seed(seed)
    m = GraphTrajectron(cfg)
    with torch.no_grad():
        for prm in m.parameters():
            prm.add_(torch.randn_like(prm) * 0.3)
    return m.eval()


def _crowd(n: int, seed: int) -> AgentHistories:
    h = histories(n, seed=seed)
    if n > 4:  # close agents (edges), one that appears mid-history, one standing still
        h.xy[: n // 2] = h.xy[: n // 2] * 0.1
        h.valid[3, :3] = False
        h.xy[4] = h.xy[4, -1]
    return h


@pytest.mark.parametrize("classes", [["vehicle"], ["vehicle", "pedestrian"]])
@pytest.mark.parametrize("n", [1, 2, 9, 40])
def test_fast_inference_equals_the_reference_path(classes, n):
    vc = small_config(neighbour_classes=classes, inference_modes=3, edge_radius=8.0)
    pc = small_config(neighbour_classes=["pedestrian", "vehicle"][: len(classes)],
                      inference_modes=2, edge_radius=3.0)
    veh, ped = ModelRunner(_perturbed(vc, 1), "vehicle"), ModelRunner(_perturbed(pc, 2),
                                                                      "pedestrian")
    fast = GraphPredictor(vehicle=veh, pedestrian=ped, config=precision_config("fp32"))
    ref = GraphPredictor(vehicle=veh, pedestrian=ped, reference=True)
    h = _crowd(n, seed=n)
    a, b = fast.predict(h), ref.predict(h)
    for k in ("xy", "sigma", "mode_xy", "mode_sigma", "mode_prob"):
        assert np.allclose(getattr(a, k), getattr(b, k), rtol=1e-5, atol=1e-5), k
    assert not np.allclose(a.xy, fast.fallback.predict(h).xy, atol=1e-3)  # the models ran
    # the bf16 recurrent product: the same function to bf16 rounding (p(z|x) is float32), except
    # where the heaviest GMM component is a near-tie that the rounding flips (these random,
    # perturbed models have far-apart components: one agent of 40 moves by metres)
    c = GraphPredictor(vehicle=veh, pedestrian=ped, config=precision_config("bf16")).predict(h)
    err = np.abs(c.xy - b.xy).max(-1).max(-1)
    assert np.median(err) < 0.01 and np.mean(err < 0.05) >= 0.9
    assert np.allclose(c.mode_prob, b.mode_prob, rtol=1e-5, atol=1e-5)


def precision_config(precision: str):
    """The shipped predictor config with ``inference.decoder_precision`` set."""
    from dataclasses import replace

    from gp3_ros.prediction.graph import load_predictor_config

    cfg = load_predictor_config()
    return replace(cfg, inference=replace(cfg.inference, decoder_precision=precision))


def test_fast_prepare_and_decoder_equal_the_reference_on_windows():
    from gp3_ros.prediction.datasets import extract_windows, grid_from_rows
    from gp3_ros.prediction.graph.evaluation import window_tensors
    from gp3_ros.prediction.graph.fast import FastInference

    rng = np.random.default_rng(4)
    f, ids, xy = [], [], []
    for a in range(10):  # agents crossing a small area, some leaving early
        t = np.arange(rng.integers(0, 6), rng.integers(20, 30))
        v = rng.normal(0, 1.0, 2)
        f.append(t)
        ids.append(np.full(t.size, a))
        xy.append(rng.uniform(-3, 3, 2) + v * (t[:, None] - 10) * 0.4)
    g = grid_from_rows(np.concatenate(f), np.concatenate(ids), np.concatenate(xy),
                       np.full(sum(x.size for x in f), PEDESTRIAN, np.uint8))
    ws = extract_windows(g, 8, 7, 3.0, 8, PEDESTRIAN, [PEDESTRIAN])
    assert len(ws) > 20
    m = _perturbed(small_config(neighbour_classes=["pedestrian"], edge_radius=3.0,
                                inference_modes=3), 5)
    fi = FastInference(m)
    t = window_tensors(ws)
    args = (t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"], t["nb_class"])
    with torch.inference_mode():
        i1, i2 = m.prepare(*args), fi.prepare(*args)
        assert float(i1.edge_any.sum()) > 0  # neighbours present
        for k in ("origin", "rot", "node", "edges", "edge_any", "v_now"):
            assert torch.allclose(getattr(i1, k), getattr(i2, k), atol=1e-6), k
        x1, x2 = m.encode(i1), fi.encode(i1)
        assert torch.allclose(x1, x2, atol=1e-5)
        lp = torch.log_softmax(m.p_z(x1), -1)
        for u, v in zip(m.top_modes(x1, lp, i1.v_now, 3), fi.top_modes(x1, lp, i1.v_now, 3)):
            assert torch.allclose(u, v, rtol=1e-5, atol=1e-5)


def test_each_model_decodes_its_own_inference_modes():
    veh = ModelRunner(GraphTrajectron(small_config(inference_modes=2)), "vehicle")
    ped = ModelRunner(GraphTrajectron(small_config(inference_modes=3)), "pedestrian")
    h = histories(9)
    p = GraphPredictor(vehicle=veh, pedestrian=ped).predict(h)
    assert p.mode_xy.shape[1] == 3
    cand = (h.agent_class == VEHICLE) & h.valid.all(1)
    assert np.all(p.mode_prob[cand, 2] == 0) and np.allclose(p.mode_prob[cand, :2].sum(1), 1)
    assert np.allclose(p.mode_xy[cand, 2], p.mode_xy[cand, 1])  # padded with its last mode


# ----------------------------------------------------------------------------- training
@pytest.mark.slow
def test_short_training_run_lowers_the_loss(tmp_path):
    from gp3_ros.prediction.datasets import grid_from_rows, extract_windows
    from gp3_ros.prediction.graph.training import train

    rng = np.random.default_rng(0)
    rows = []
    for a in range(12):  # agents on straight lines with a gentle curve
        v = rng.uniform(0.8, 1.6)
        th = rng.uniform(-np.pi, np.pi)
        w = rng.uniform(-0.2, 0.2)
        t = np.arange(40)
        ang = th + w * t * 0.4
        xy = np.cumsum(np.stack([np.cos(ang), np.sin(ang)], 1) * v * 0.4, 0) + rng.uniform(-5, 5, 2)
        rows.append((t, np.full(40, a), xy))
    f = np.concatenate([r[0] for r in rows])
    ids = np.concatenate([r[1] for r in rows])
    xy = np.concatenate([r[2] for r in rows])
    g = grid_from_rows(f, ids, xy, np.full(f.shape, PEDESTRIAN, np.uint8))
    ws = extract_windows(g, 8, 7, 3.0, 8, PEDESTRIAN, [PEDESTRIAN])
    assert len(ws) > 100
    mc = small_config(neighbour_classes=["pedestrian"], edge_radius=3.0, pos_scale=2.0,
                      vel_scale=1.5, acc_scale=1.5)
    tc = TrainConfig(batch_size=32, val_every=10**6, checkpoint_every=10**6, kl_anneal_center=50,
                     kl_anneal_width=10.0)
    out = tmp_path / "m.pt"

    def val_loss(model):
        from gp3_ros.prediction.graph.evaluation import window_tensors

        torch.manual_seed(0)
        t = window_tensors(ws)
        inp = model.prepare(t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"],
                            t["nb_class"])
        with torch.no_grad():
            return model.loss(inp, t["fut_xy"], 1.0, 0.0, 100.0, 0.5)[0].item()

    torch.manual_seed(0)
    before = val_loss(GraphTrajectron(mc))
    train("pedestrian", mc, tc, ws, None, out, steps=150, seed=0, show_progress=False,
          tensorboard=False, log=lambda *a: None)
    model, cfg, cls, obj = load_checkpoint(out)
    assert cls == "pedestrian" and obj["meta"]["step"] == 150
    assert val_loss(model) < before - 1.0
    # resumable state written next to it
    assert (tmp_path / "m.pt.train.pt").is_file()


# ----------------------------------------------------------------------------- checkpoints
class Evil:  # an arbitrary object: must never be unpickled
    pass


def test_checkpoint_roundtrip_and_validation(tmp_path):
    cfg = small_config()
    m = GraphTrajectron(cfg)
    p = tmp_path / "ok.pt"
    save_checkpoint(p, "vehicle", cfg, m, {"note": "x"})
    m2, cfg2, cls, obj = load_checkpoint(p)
    assert cls == "vehicle" and cfg2 == cfg
    for k, v in m.state_dict().items():
        assert torch.equal(v, m2.state_dict()[k])

    raw = torch.load(p, weights_only=True)
    bad = dict(raw, format_version=99)
    torch.save(bad, tmp_path / "ver.pt")
    with pytest.raises(InputError, match="format_version"):
        load_checkpoint(tmp_path / "ver.pt")

    sd = dict(raw["state_dict"])
    k = next(iter(sd))
    sd[k] = torch.zeros(3, 3, 3)
    torch.save(dict(raw, state_dict=sd), tmp_path / "shape.pt")
    with pytest.raises(InputError, match="shape"):
        load_checkpoint(tmp_path / "shape.pt")

    torch.save(dict(raw, config={**raw["config"], "bogus": 1}), tmp_path / "cfg.pt")
    with pytest.raises(InputError, match="bogus"):
        load_checkpoint(tmp_path / "cfg.pt")

    (tmp_path / "junk.pt").write_bytes(b"this is not a checkpoint")
    with pytest.raises(InputError, match="not a valid checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")

    torch.save({"kind": "gp3_ros.predictor", "obj": Evil()}, tmp_path / "evil.pt")
    with pytest.raises(InputError):
        load_checkpoint(tmp_path / "evil.pt")

    with pytest.raises(InputError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


def test_config_pedestrian_defaults_and_bad_values(tmp_path):
    from gp3_ros.core.errors import ConfigError
    from gp3_ros.prediction.graph import load_predictor_config

    c = load_predictor_config()
    assert c.vehicle.model.edge_radius == 45.0
    assert c.pedestrian.model.edge_radius == 3.0
    assert c.vehicle.model.node_hidden == 32 and c.vehicle.model.edge_hidden == 8
    assert c.vehicle.model.decoder_hidden == 128 and c.vehicle.model.gmm_components == 16
    assert c.vehicle.train.lr == 1e-3 and c.vehicle.train.lr_min == 1e-5
    p = tmp_path / "p.yaml"
    p.write_text("pedestrian:\n  model:\n    gmm_components: 4\n")
    c2 = load_predictor_config(p)
    assert c2.pedestrian.model.gmm_components == 4 and c2.pedestrian.model.edge_radius == 3.0
    p.write_text("vehicle:\n  model:\n    edge_radius: -1\n")
    with pytest.raises(ConfigError, match="edge_radius"):
        load_predictor_config(p)
    p.write_text("vehicle:\n  model:\n    neighbour_classes: [cyclist]\n")
    with pytest.raises(ConfigError, match="cyclist"):
        load_predictor_config(p)


def test_decode_joint_equals_each_models_own_decoder():
    """Stacked decoding of several models (rows padded to the largest model) gives each model's
    own result, whatever the row counts and order, and across repeated calls (reused buffers)."""
    from gp3_ros.prediction.graph.fast import FastInference, decode_joint, joint_key

    fis = [FastInference(_perturbed(small_config(neighbour_classes=["pedestrian"],
                                                 inference_modes=3), s)) for s in (7, 8, 9)]
    assert len({joint_key(f) for f in fis}) == 1
    gen = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        cases = (((5, 12, 1), (3, 2, 3)), ((12, 5, 30), (1, 3, 2)), ((4, 4, 4), (2, 2, 2)))
        for sizes, modes in cases:
            items, refs = [], []
            for fi, b, k in zip(fis, sizes, modes):
                x = torch.randn(b, fi.model.x_dim, generator=gen)
                lp = torch.log_softmax(torch.randn(b, fi.cfg.latent_values, generator=gen), -1)
                v_now = torch.randn(b, 2, generator=gen)
                refs.append(fi.model.top_modes(x, lp, v_now, k))
                top, a = fi.decoder_start(x, lp, k)
                items.append((fi, a, top.indices, v_now, b, k))
            for (mu, sig), (rmu, rsig, _) in zip(decode_joint(items), refs):
                assert mu.shape == rmu.shape and sig.shape == rsig.shape
                assert torch.allclose(mu, rmu, rtol=1e-5, atol=1e-5)
                assert torch.allclose(sig, rsig, rtol=1e-5, atol=1e-5)
                assert torch.isfinite(mu).all() and float(mu.abs().max()) > 1e-3


def test_fast_states_equal_backward_states_exactly():
    from gp3_ros.prediction.graph.fast import _states
    from gp3_ros.prediction.graph.model import backward_states

    g = torch.Generator().manual_seed(1)
    xy = torch.randn(12, 8, 2, generator=g) * 30
    full = torch.ones(12, 8, dtype=torch.bool)
    assert torch.equal(_states(xy, full, 0.4), backward_states(xy, full, 0.4))
    part = full.clone()
    part[2, :5] = False
    part[7, :7] = False
    assert torch.equal(_states(xy, part, 0.4), backward_states(xy, part, 0.4))


@pytest.mark.parametrize("component,latent", [("mode", "expected"), ("mode", "most_likely"),
                                              ("mean", "expected")])
def test_model_runner_fast_equals_reference(component, latent):
    cfg = small_config(neighbour_classes=["vehicle"], inference_modes=3, edge_radius=8.0,
                       component_estimate=component, latent_estimate=latent)
    runner = ModelRunner(_perturbed(cfg, 11), "vehicle")
    h = _crowd(9, seed=2)
    args = (h.xy, h.valid, h.xy, h.valid, h.agent_class, np.arange(9))
    fast, ref = runner.run(*args, modes=3), runner.run(*args, modes=3, reference=True)
    for u, v in zip(fast, ref):
        assert u.dtype == np.float64 and u.shape == v.shape
        assert np.allclose(u, v, rtol=1e-5, atol=1e-5)


def test_nested_scene_folds_hold_each_training_scene_out_once(tmp_path):
    """20 folds (5 splits x their 4 training scenes); a fold's test part is exactly the held-out
    scene's train + val files, absent from its train and val parts; the split's own test scene
    is nowhere in its folds."""
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS
    stems = {st: sc for sc, sts in ETH_UCY_SCENE_FILES.items() for st in sts}
    always = ("crowds_zara03", "uni_examples")
    for split in ETH_UCY_SPLITS:
        for part in ("train", "val"):
            d = tmp_path / "eth_ucy" / split / part
            d.mkdir(parents=True)
            for st, sc in list(stems.items()) + [(a, None) for a in always]:
                if sc != split:
                    (d / f"{st}_{part}.txt").write_text("0\t1\t0.0\t0.0\n")
    folds = nested_scene_roots(tmp_path / "eth_ucy", tmp_path / "roots")
    assert len(folds) == 20 and len({(a, b) for a, b, _ in folds}) == 20
    for split, scene, root in folds:
        parts = {p: sorted(f.name for f in (root / split / p).iterdir())
                 for p in ("train", "val", "test")}
        want = sorted(f"{st}_{p}.txt" for st in ETH_UCY_SCENE_FILES[scene] for p in ("train",
                                                                                   "val"))
        assert parts["test"] == want
        for p in ("train", "val"):
            assert not set(parts[p]) & set(want) and parts[p]
            assert not any(f.startswith(st) for f in parts[p]
                           for st in ETH_UCY_SCENE_FILES[split])
            assert all(any(f.startswith(a) for f in parts[p]) for a in always)
    # made twice: the same links, no error
    assert nested_scene_roots(tmp_path / "eth_ucy", tmp_path / "roots") == folds


@pytest.mark.slow
def test_learned_blend_learns_where_the_model_beats_constant_velocity():
    """Synthetic folds: the model is exact for fast agents and far off for slow ones, constant
    velocity the reverse; the fitted weight goes to the model where it is right, and the blend
    scores below both the model and constant velocity."""
    rng = np.random.default_rng(0)

    def fold(n):
        fast = rng.random(n) < 0.5
        fut = rng.normal(0, 1, (n, 7, 2)).cumsum(1)
        off = rng.normal(0, 1.0, (n, 7, 2))
        xy = np.where(fast[:, None, None], fut, fut + off)
        cv = np.where(fast[:, None, None], fut + off, fut)
        one = np.ones(n)
        return {"xy": xy, "cv": cv, "fut": fut, "sigma_T": one, "spread_T": one,
                "mode_sigma_T": one, "speed": np.where(fast, 1.5, 0.1) + rng.normal(0, .05, n),
                "accel": one}

    folds = [fold(400) for _ in range(3)]
    params = fit_learned_blend(folds, steps=300)
    test = fold(400)
    r = learned_blend_errors(test, params)
    assert r["ade"] < 0.5 * min(ade_fde(test["xy"], test["fut"])["ade"],
                                ade_fde(test["cv"], test["fut"])["ade"])
    assert 0.3 < r["mean_w"] < 0.7


@pytest.mark.slow
def test_per_step_blend_learns_where_in_the_horizon_the_model_is_right():
    """Synthetic folds: the model is off at the first three steps and exact after them,
    constant velocity the reverse, the same for every agent (no feature can tell). One weight
    per agent cannot pick the better of the two per step; one intercept per step does, so its
    weight rises along the horizon and it beats the per-agent blend on new windows."""
    rng = np.random.default_rng(2)
    early = np.arange(7) < 3

    def fold(n):
        fut = rng.normal(0, 1, (n, 7, 2)).cumsum(1)
        off = rng.normal(0, 1.0, (n, 7, 2))
        xy = np.where(early[None, :, None], fut + off, fut)
        cv = np.where(early[None, :, None], fut, fut + off)
        one = np.ones(n)
        return {"xy": xy, "cv": cv, "fut": fut, "sigma_T": one, "spread_T": one,
                "mode_sigma_T": one, "speed": one + rng.normal(0, .05, n), "accel": one}

    folds = [fold(300) for _ in range(3)]
    per_step = fit_learned_blend(folds, steps=300, per_step=True)
    per_agent = fit_learned_blend(folds, steps=300)
    assert len(per_step["b"]) == 7 and isinstance(per_agent["b"], float)
    test = fold(300)
    w = learned_blend_weight(test, per_step)
    assert w.shape == (300, 7) and learned_blend_weight(test, per_agent).shape == (300, 1)
    assert w[:, :3].mean() < 0.2 and w[:, 3:].mean() > 0.8
    assert learned_blend_errors(test, per_step)["ade"] < \
        0.6 * learned_blend_errors(test, per_agent)["ade"]


@pytest.mark.slow
def test_axes_blend_keeps_the_speed_profile_and_drops_the_turn():
    """Synthetic folds: the model gets the along-track part of the future exactly (people slow
    down) and adds a random turn across it; constant velocity neither. One weight for the
    whole departure must trade the one against the other; the blend with an across-track
    weight learns w_along -> 1, w_across -> 0 and beats it on new windows. A still agent gets
    one weight for both axes, and with equal weights the two blends are the same."""
    from gp3_ros.prediction.graph.cv_blend import combine
    rng = np.random.default_rng(4)

    def fold(n):
        ang = rng.uniform(-np.pi, np.pi, n)
        vel = np.stack([np.cos(ang), np.sin(ang)], -1) * rng.uniform(0.8, 1.6, n)[:, None]
        k = np.arange(1, 8)[None, :, None] * 0.4
        cv = vel[:, None] * k
        slow = (1 - 0.08 * np.arange(1, 8))[None, :, None]  # the along-track truth
        fut = cv * slow + rng.normal(0, 0.02, (n, 7, 2))
        perp = np.stack([-vel[:, 1], vel[:, 0]], -1)
        xy = cv * slow + perp[:, None] * k * rng.normal(0, 0.6, (n, 1, 1))
        one = np.ones(n)
        return {"xy": xy, "cv": cv, "fut": fut, "vel": vel, "sigma_T": one, "spread_T": one,
                "mode_sigma_T": one, "speed": np.linalg.norm(vel, axis=-1), "accel": one}

    folds = [fold(300) for _ in range(3)]
    iso = fit_learned_blend(folds, steps=300, per_step=True)
    axes = fit_learned_blend(folds, steps=300, per_step=True, axes=True)
    assert len(axes["b_across"]) == 7 and "b_across" not in iso
    assert axes["fit_score"] < iso["fit_score"]
    test = fold(300)
    assert learned_blend_errors(test, axes)["ade"] < 0.5 * min(
        learned_blend_errors(test, iso)["ade"], ade_fde(test["cv"], test["fut"])["ade"])

    xy, cv = test["xy"][:4], test["cv"][:4]
    w = rng.uniform(0, 1, (4, 7))
    vel = test["vel"][:4].copy()
    assert np.allclose(combine(xy, cv, w, w, vel), combine(xy, cv, w, None, vel))
    vel[0] = 0.0  # still: w for both parts, whatever w_across says
    out = combine(xy, cv, w, np.zeros_like(w), vel)
    assert np.allclose(out[0], combine(xy[:1], cv[:1], w[:1], None, vel[:1])[0])
    assert not np.allclose(out[1], combine(xy[1:2], cv[1:2], w[1:2], None, vel[1:2])[0])
    with pytest.raises(ValueError, match="last velocity"):
        learned_blend_xy({k: v for k, v in test.items() if k != "vel"}, axes)


def _walkers(seed: int):
    """ETH/UCY-like pedestrian windows of a few agents walking straight at random speeds."""
    from gp3_ros.prediction.datasets import extract_windows, grid_from_rows

    rng = np.random.default_rng(seed)
    f, ids, xy = [], [], []
    for a in range(6):
        t = np.arange(0, 24)
        f.append(t)
        ids.append(np.full(t.size, a))
        xy.append(rng.uniform(-3, 3, 2) + rng.normal(0, 1, 2) * t[:, None] * 0.4
                  + rng.normal(0, 0.05, (t.size, 2)))
    g = grid_from_rows(np.concatenate(f), np.concatenate(ids), np.concatenate(xy),
                       np.full(6 * 24, PEDESTRIAN, np.uint8))
    return extract_windows(g, 8, 7, 3.0, 8, PEDESTRIAN, [PEDESTRIAN])


@pytest.mark.parametrize("across", [False, True], ids=["isotropic", "along-across"])
def test_checkpoint_cv_blend_is_what_every_inference_path_predicts(tmp_path, across):
    """A checkpoint's fitted blend (``cv_blend``, with or without its across-track weight)
    changes the most likely trajectory exactly as the study that fitted it scored it, in ``gp3
    eval-predictor``'s path and in both paths of ``GraphPredictor``; sigma and the modes stay
    the model's; a bad blend is a clear error."""
    from gp3_ros.prediction.graph.evaluation import model_outputs
    ws = _walkers(6)
    cfg = small_config(neighbour_classes=["pedestrian"], inference_modes=3)
    m = _perturbed(cfg, 7)
    d = blend_inputs(m, ws)
    params = {"features": ["log sigma_T", "log spread_T", "log mode_sigma_T", "speed",
                           "log accel", "log disagreement_T"],
              "mean": [0.0] * 6, "std": [1.0] * 6, "a": [0.3, -0.2, 0.1, 0.5, -0.4, -0.3],
              "b": np.linspace(-2, 2, 7).tolist()}
    if across:
        params.update(a_across=[-0.1, 0.2, 0.0, -0.5, 0.3, 0.1], b_across=[-1.5])
    save_checkpoint(tmp_path / "b.pt", "pedestrian", cfg, m, extra={"cv_blend": params})
    mb = load_checkpoint(tmp_path / "b.pt")[0]
    gen = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        plain = model_outputs(m, ws, 1, gen, with_nll=False, with_samples=False)
        blended = model_outputs(mb, ws, 1, gen, with_nll=False, with_samples=False)
    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    assert ade_fde(blended["xy"], fut)["ade"] == pytest.approx(
        learned_blend_errors(d, params)["ade"], rel=1e-5)
    assert np.abs(blended["xy"] - plain["xy"]).max() > 1e-3  # the blend did something
    assert np.array_equal(blended["sigma"], plain["sigma"])
    from gp3_ros.prediction.graph.evaluation import evaluate

    assert "blended" in evaluate(mb, ws, baselines=False)["model_most_likely"]
    assert evaluate(m, ws, baselines=False)["model_most_likely"] == "the model's own"

    # GraphPredictor: fast and reference paths blend alike, as the blend of the plain outputs
    h = AgentHistories(np.arange(len(ws), dtype=np.int64), np.full(len(ws), PEDESTRIAN,
                       np.uint8), ws.node_xy[:, :ws.history].astype(np.float64),
                       np.ones((len(ws), ws.history), bool), 0.4)
    fast = GraphPredictor(vehicle=None, pedestrian=ModelRunner(mb, "pedestrian"),
                          config=precision_config("fp32")).predict(h)
    ref = GraphPredictor(vehicle=None, pedestrian=ModelRunner(mb, "pedestrian"),
                         reference=True).predict(h)
    base = GraphPredictor(vehicle=None, pedestrian=ModelRunner(m, "pedestrian"),
                          config=precision_config("fp32")).predict(h)
    want = mb.cv_blend.apply(base.xy, base.sigma, base.mode_xy, base.mode_sigma,
                             base.mode_prob, h.xy, 0.4)
    assert np.allclose(fast.xy, want, atol=1e-5) and np.allclose(ref.xy, want, atol=1e-4)
    assert np.allclose(fast.mode_xy, base.mode_xy) and np.allclose(fast.sigma, base.sigma)

    for bad, field in (({**params, "b": [0.0, 1.0]}, "cv_blend.b"),
                       ({**params, "a": [float("nan")] * 6}, "cv_blend.a"),
                       ({**params, "std": [0.0] * 6}, "cv_blend.std"),
                       ({**params, "features": ["speed"]}, "cv_blend.features"),
                       ({**params, "a_across": [0.0] * 6, "b_across": None},
                        "cv_blend.a_across is given without cv_blend.b_across"),
                       ({**params, "a_across": [0.0] * 5, "b_across": [0.0]},
                        "cv_blend.a_across has 5 values"),
                       ({**params, "a_across": [0.0] * 6, "b_across": [0.0] * 3},
                        "cv_blend.b_across has 3 values")):
        save_checkpoint(tmp_path / "bad.pt", "pedestrian", cfg, m, extra={"cv_blend": bad})
        with pytest.raises(InputError, match=field.replace(".", r"\.")):
            load_checkpoint(tmp_path / "bad.pt")


def test_ensemble_inputs_average_the_members_and_count_their_disagreement():
    """An ensemble's point estimate is its members' mean, its total sigma grows with how far
    the members disagree, and a one-member ensemble is that member unchanged."""
    rng = np.random.default_rng(1)
    n = 50
    fut = rng.normal(0, 1, (n, 7, 2)).cumsum(1)
    one = np.ones(n)

    def member(noise):
        return {"xy": fut + noise, "cv": fut + 1.0, "fut": fut, "sigma_T": one,
                "spread_T": 0.5 * one, "mode_sigma_T": 0.8 * one, "speed": one, "accel": one}

    e = rng.normal(0, 0.5, (n, 7, 2))
    a, b = member(e), member(-e)  # opposite errors: their mean is exact
    ens = ensemble_inputs([a, b])
    np.testing.assert_allclose(ens["xy"], fut)
    assert ade_fde(ens["xy"], fut)["ade"] < 1e-12 < ade_fde(a["xy"], fut)["ade"]
    assert (ens["sigma_T"] > 1.0).all()  # the disagreement adds to the members' own sigma
    np.testing.assert_allclose(ens["sigma_T"], np.sqrt(1.0 + (e[:, -1] ** 2).sum(-1) / 2))
    np.testing.assert_array_equal(ens["spread_T"], a["spread_T"])
    same = ensemble_inputs([a, member(e)])
    np.testing.assert_allclose(same["sigma_T"], one)  # members that agree add nothing
    assert ensemble_inputs([a]) is a
