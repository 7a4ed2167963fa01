"""The GP3Net policy network, its Beta action head and its checkpoints."""

import math

import numpy as np
import pytest
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.observation.builder import ObservationConfig
from gp3_ros.policy import PolicyConfig, load_policy, save_policy
from gp3_ros.policy.distribution import BetaActions
from gp3_ros.policy.network import GP3NetPolicy


def _small_cfg(**kw):
    return PolicyConfig(conv_channels=[4, 8], conv_kernels=[3, 3], conv_strides=[2, 2],
                        measurement_hidden=[16], state_hidden=32, state_dim=16, policy_hidden=16,
                        value_hidden=16, **kw)


@pytest.mark.slow
def test_beta_actions_in_range_and_match_torch():
    torch.manual_seed(0)
    alpha = torch.rand(64, 2) * 5 + 0.2
    beta = torch.rand(64, 2) * 5 + 0.2
    d = BetaActions(alpha, beta)
    a = d.sample()
    assert a.shape == (64, 2) and (a >= -1).all() and (a <= 1).all()
    # The density over [-1, 1] is the Beta's over [0, 1] through u = (a + 1) / 2 (Jacobian 1/2).
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Beta(alpha, beta),
        [torch.distributions.AffineTransform(-1.0, 2.0)])
    inner = (a + 1) / 2
    ok = (inner > 1e-3) & (inner < 1 - 1e-3)
    a_ok = torch.where(ok, a, torch.zeros_like(a))
    assert torch.allclose(d.log_prob(a_ok), ref.log_prob(a_ok).sum(-1), atol=1e-4)
    ent = torch.distributions.Beta(alpha, beta).entropy() + math.log(2.0)
    assert torch.allclose(d.entropy(), ent.sum(-1), atol=1e-5)


def test_beta_mode_and_mean():
    # alpha = 3, beta = 2: mode (3-1)/(3+2-2) = 2/3 in [0, 1] -> 1/3 in [-1, 1]
    # alpha = 0.5, beta = 2: no interior mode -> the mean 0.5/2.5 = 0.2 -> -0.6
    d = BetaActions(torch.tensor([[3.0, 0.5]]), torch.tensor([[2.0, 2.0]]))
    assert d.mode().tolist()[0] == pytest.approx([1.0 / 3.0, -0.6])
    # a very concentrated Beta samples at its mode
    d = BetaActions(torch.full((1000, 2), 400.0), torch.full((1000, 2), 100.0))
    assert d.sample().mean(0).tolist() == pytest.approx([0.6, 0.6], abs=0.01)


def test_undecided_marks_a_nearly_flat_density_whose_action_is_coasting():
    d = BetaActions(torch.tensor([[1.001, 1.001], [1.001, 3.0], [1.2, 1.001]]),
                    torch.tensor([[1.001, 1.001], [60.0, 3.0], [1.001, 1.001]]))
    assert d.undecided().tolist() == [[True, True], [False, False], [False, True]]
    assert abs(float(d.mode()[0, 0])) < 1e-3  # flat: neither throttle nor brake
    assert float(d.mode()[1, 0]) < -0.99  # alpha at its floor, beta large: full brake


def test_network_shapes_and_paper_sizes():
    m = GP3NetPolicy(PolicyConfig(), 21, 192, 192)
    convs = [l for l in m.encoder.cnn if isinstance(l, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size[0]) for c in convs] == [
        (21, 8, 5), (8, 16, 5), (16, 32, 5), (32, 64, 3), (64, 128, 3), (128, 256, 3)]
    fcs = [l for l in m.encoder.fuse if isinstance(l, torch.nn.Linear)]
    assert [f.out_features for f in fcs] == [512, 256]
    assert m.alpha_head.out_features == 2 and m.beta_head.out_features == 2
    bev = torch.randint(0, 256, (3, 192, 192, 21), dtype=torch.uint8)
    dist, v = m(bev, torch.zeros(3, 5))
    assert v.shape == (3,) and dist.alpha.shape == (3, 2)
    assert (dist.alpha > 1).all() and (dist.beta > 1).all()  # min_concentration 1
    a, lp, v2 = m.act(bev, torch.zeros(3, 5), deterministic=True)
    assert torch.equal(a, dist.mode()) and lp.shape == (3,)


@pytest.mark.slow
def test_bf16_autocast_matches_fp32_closely(monkeypatch):
    import gp3_ros.policy.network as network

    monkeypatch.setattr(network, "bf16_native", lambda: True)  # bf16 here even if emulated
    torch.manual_seed(1)
    m = GP3NetPolicy(PolicyConfig(), 21, 192, 192)
    bev = torch.randint(0, 256, (4, 192, 192, 21), dtype=torch.uint8)
    meas = torch.rand(4, 5)
    d32, v32 = m(bev, meas)
    d16, v16 = m(bev, meas, autocast=True)
    assert d16.alpha.dtype == torch.float32  # distribution math stays fp32
    assert not torch.equal(v32, v16)  # the CNN did run in bf16
    assert torch.allclose(d32.mode(), d16.mode(), atol=0.02)
    assert torch.allclose(v32, v16, atol=0.02)


def test_bf16_autocast_is_fp32_where_the_cpu_would_emulate_it(monkeypatch):
    """Without AMX / AVX-512 bf16 the training batches run in fp32 (emulated bf16 measured 8x
    slower), bit for bit the plain forward."""
    import gp3_ros.policy.network as network

    monkeypatch.setattr(network, "bf16_native", lambda: False)
    torch.manual_seed(1)
    m = GP3NetPolicy(_small_cfg(), 3, 32, 32)
    bev = torch.randint(0, 256, (4, 32, 32, 3), dtype=torch.uint8)
    meas = torch.rand(4, 5)
    (d32, v32), (d16, v16) = m(bev, meas), m(bev, meas, autocast=True)
    assert torch.equal(v32, v16) and torch.equal(d32.alpha, d16.alpha)


def test_checkpoint_roundtrip_and_errors(tmp_path):
    torch.manual_seed(2)
    m = GP3NetPolicy(_small_cfg(), 3, 32, 32)
    p = tmp_path / "p.pt"
    save_policy(p, m, "none", ObservationConfig(), {"note": "t"})
    lp = load_policy(p)
    assert lp.prediction == "none" and lp.meta["note"] == "t"
    for k, v in m.state_dict().items():
        assert torch.equal(v, lp.model.state_dict()[k])
    bev = np.random.default_rng(0).integers(0, 256, (3, 32, 32), dtype=np.uint8)
    a = lp.act(bev, np.zeros(5, np.float32))
    assert a.shape == (2,) and a.dtype == np.float64 and np.all(np.abs(a) <= 1)
    assert np.array_equal(a, lp.act(bev, np.zeros(5, np.float32)))  # pure
    with pytest.raises(InputError, match="bev has shape"):
        lp.act(bev[:2], np.zeros(5, np.float32))
    with pytest.raises(InputError, match="measurements"):
        lp.act(bev, np.array([np.nan] * 5, np.float32))

    with pytest.raises(InputError, match="does not exist"):
        load_policy(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a valid checkpoint"):
        load_policy(tmp_path / "junk.pt")
    obj = torch.load(p, weights_only=True)
    bad = dict(obj, state_dict=dict(obj["state_dict"]))
    k0 = next(iter(bad["state_dict"]))
    bad["state_dict"][k0] = torch.zeros(1)
    torch.save(bad, tmp_path / "shape.pt")
    with pytest.raises(InputError, match="has shape"):
        load_policy(tmp_path / "shape.pt")
    torch.save(dict(obj, kind="gp3_ros.predictor"), tmp_path / "kind.pt")
    with pytest.raises(InputError, match="kind"):
        load_policy(tmp_path / "kind.pt")
    torch.save(dict(obj, config=dict(obj["config"], state_dim=-3)), tmp_path / "cfg.pt")
    with pytest.raises(InputError, match="bad config"):
        load_policy(tmp_path / "cfg.pt")


class _Evil:
    def __reduce__(self):
        return (print, ("this code ran",))


def test_checkpoint_loads_no_code(tmp_path, capsys):
    torch.save({"kind": "gp3_ros.policy", "format_version": 1, "x": _Evil()}, tmp_path / "e.pt")
    with pytest.raises(InputError, match="refused|not a valid"):
        load_policy(tmp_path / "e.pt")
    assert "this code ran" not in capsys.readouterr().out


def test_shipped_name_missing_is_one_line(monkeypatch, tmp_path):
    from gp3_ros.policy import checkpoint as ck

    monkeypatch.setattr(ck, "share_dir", lambda: tmp_path)
    with pytest.raises(InputError, match="not installed"):
        load_policy("gp3")
    with pytest.raises(InputError, match="not a shipped model"):
        ck.policy_path("nope")


def test_checkpoints_from_before_the_option_keep_seeing_the_previous_action(tmp_path):
    m = GP3NetPolicy(_small_cfg(), 3, 32, 32)
    assert m.cfg.previous_action_input is False  # the default hides it (copycat)
    p = tmp_path / "old.pt"
    save_policy(p, m, "none", ObservationConfig())
    obj = torch.load(p, weights_only=True)
    del obj["config"]["previous_action_input"]  # as written before the option existed
    torch.save(obj, p)
    assert load_policy(p).model.cfg.previous_action_input is True
