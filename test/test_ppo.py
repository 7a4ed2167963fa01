"""PPO pieces against hand-computed values, and a tiny seeded run that learns."""

import numpy as np
import pytest
import torch

from gp3_ros.policy import PolicyConfig
from gp3_ros.policy.network import GP3NetPolicy
from gp3_ros.training.buffer import RolloutBuffer, compute_gae
from gp3_ros.training.config import PPOSettings, load_train_config
from gp3_ros.training.ppo import ppo_losses, ppo_update


def test_gae_hand_computed():
    # One worker, 3 steps, gamma 0.5, lambda 0.5, episode boundary before step 2.
    r = np.array([[1.0], [2.0], [3.0]], np.float32)
    v = np.array([[0.5], [1.0], [2.0]], np.float32)
    starts = np.array([[1.0], [0.0], [1.0]], np.float32)
    adv, ret = compute_gae(r, v, starts, np.array([4.0], np.float32), np.array([0.0], np.float32),
                           0.5, 0.5)
    d2 = 3.0 + 0.5 * 4.0 - 2.0  # 3.0, bootstrapped by next_value
    d1 = 2.0 + 0.0 - 1.0  # 1.0: obs 2 starts a new episode, nothing flows back
    d0 = 1.0 + 0.5 * 1.0 - 0.5  # 1.0
    a2 = d2
    a1 = d1
    a0 = d0 + 0.25 * a1
    assert adv[:, 0].tolist() == pytest.approx([a0, a1, a2])
    assert ret[:, 0].tolist() == pytest.approx([a0 + 0.5, a1 + 1.0, a2 + 2.0])
    # next_episode_start cuts the bootstrap
    adv, _ = compute_gae(r, v, starts, np.array([4.0], np.float32), np.array([1.0], np.float32),
                         0.5, 0.5)
    assert adv[2, 0] == pytest.approx(1.0)


def test_clipped_objective_hand_computed():
    old = torch.zeros(4)
    new = torch.log(torch.tensor([1.5, 0.5, 1.1, 0.7]))  # ratios
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    loss, d = ppo_losses(new, old, adv, torch.tensor([1.0, 2.0, 0.0, 0.0]),
                         torch.tensor([0.0, 0.0, 0.0, 0.0]), torch.tensor([0.3, 0.3, 0.3, 0.3]),
                         clip_ratio=0.2, value_coef=0.5, entropy_coef=0.1)
    # per sample: max(-A r, -A clip(r)): A=1, r=1.5 -> -1.2; A=1, r=0.5 -> -0.5;
    # A=-1, r=1.1 -> 1.1; A=-1, r=0.7 -> 0.8 (clip to 0.8 is the larger)
    pg = np.mean([-1.2, -0.5, 1.1, 0.8])
    vl = 0.5 * np.mean([1.0, 4.0, 0.0, 0.0])
    assert float(d["policy_loss"]) == pytest.approx(pg, abs=1e-6)
    assert float(d["value_loss"]) == pytest.approx(vl)
    assert float(loss) == pytest.approx(pg + 0.5 * vl - 0.1 * 0.3, abs=1e-6)
    assert float(d["clip_fraction"]) == pytest.approx(0.75)  # 1.5, 0.5, 0.7 outside [0.8, 1.2]
    r = np.array([1.5, 0.5, 1.1, 0.7])
    assert float(d["approx_kl"]) == pytest.approx(np.mean((r - 1) - np.log(r)), abs=1e-6)


def test_profiles():
    paper = load_train_config(profile="paper").ppo
    assert (paper.clip_ratio, paper.epochs, paper.gamma, paper.target_kl, paper.gae_lambda,
            paper.learning_rate) == (0.2, 30, 0.99, 0.01, 0.97, 3e-5)
    cpu = load_train_config(profile="cpu").ppo
    assert cpu.epochs == 10 and cpu.clip_ratio == 0.2
    # the anchored profile is the no-entropy one plus the anchor, so the two runs compare
    from dataclasses import replace

    kl, noent = load_train_config(profile="cpu-ppo-kl"), load_train_config(profile="cpu-ppo-noent")
    assert kl.ppo.ref_kl_coef > 0 and noent.ppo.ref_kl_coef == 0
    assert replace(kl, ppo=replace(kl.ppo, ref_kl_coef=0.0)) == noent
    # and the dense-rollout one is the anchored one in dense traffic, nothing else
    dense = load_train_config(profile="cpu-ppo-kl-dense")
    assert dense.env.density == "dense" and kl.env.density == "regular"
    assert replace(dense, env=replace(dense.env, density="regular")) == kl
    from gp3_ros.core.errors import ConfigError

    with pytest.raises(ConfigError, match="profile"):
        load_train_config(profile="nope")
    with pytest.raises(ConfigError, match="epochs"):
        load_train_config(overrides={"ppo": {"epochs": 0}})


def test_shipped_train_yaml_is_the_documented_defaults_and_names_every_key():
    """config/train.yaml is the dataclasses' defaults, and writes every key out (a reader finds
    each setting there, with its comment)."""
    import dataclasses

    import yaml

    from gp3_ros.core.paths import config_dir
    from gp3_ros.training.config import TrainConfig

    assert load_train_config() == TrainConfig()
    data = yaml.safe_load((config_dir() / "train.yaml").read_text())
    for sec in dataclasses.fields(TrainConfig):
        want = {f.name for f in dataclasses.fields(getattr(TrainConfig(), sec.name))}
        assert set(data[sec.name]) == want, sec.name


@pytest.mark.slow
def test_tiny_ppo_run_improves_return():
    """A contextual bandit through the real network, buffer, GAE and update: the best action is
    acc = the value written in the measurements, steer = 0; PPO must raise the mean reward."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cfg = PolicyConfig(conv_channels=[4], conv_kernels=[3], conv_strides=[2],
                       measurement_hidden=[32], state_hidden=32, state_dim=32, policy_hidden=32,
                       value_hidden=32, speed_scale=1.0, bf16_autocast=False)
    model = GP3NetPolicy(cfg, 1, 8, 8)
    s = PPOSettings(rollout_steps=64, epochs=4, minibatch_size=64, learning_rate=3e-3,
                    gamma=0.0, gae_lambda=0.0, target_kl=0.0, entropy_coef=0.0)
    opt = torch.optim.Adam(model.parameters(), lr=s.learning_rate)
    n = 4
    buf = RolloutBuffer(s.rollout_steps, n, (8, 8, 1))
    means = []
    for upd in range(12):
        for t in range(s.rollout_steps):
            target = rng.uniform(-0.8, 0.8, n).astype(np.float32)
            meas = np.zeros((n, 5), np.float32)
            meas[:, 3] = target
            obs = {"bev": np.zeros((n, 8, 8, 1), np.uint8), "measurements": meas}
            a, lp, v = model.act(torch.from_numpy(obs["bev"]), torch.from_numpy(meas))
            a = a.numpy()
            buf.add(t, obs, np.ones(n), a, lp.numpy(), v.numpy())
            buf.rewards[t] = -np.abs(a[:, 0] - target) - np.abs(a[:, 1])
        adv, ret = compute_gae(buf.rewards, buf.values, buf.episode_starts, np.zeros(n),
                               np.ones(n), s.gamma, s.gae_lambda)
        buf.advantages[:], buf.returns[:] = adv, ret
        means.append(float(buf.rewards.mean()))
        stats = ppo_update(model, opt, buf, s, torch.device("cpu"), rng)
        assert np.isfinite(stats["loss"]) and stats["epochs"] == 4
    assert np.mean(means[-3:]) > np.mean(means[:3]) + 0.15, means


def _tiny_model() -> GP3NetPolicy:
    """A policy small enough for a unit test: one conv, 8 units everywhere, 1 x 8 x 8 input."""
    cfg = PolicyConfig(conv_channels=[4], conv_kernels=[3], conv_strides=[2],
                       measurement_hidden=[8], state_hidden=8, state_dim=8, policy_hidden=8,
                       value_hidden=8, bf16_autocast=False)
    return GP3NetPolicy(cfg, 1, 8, 8)


@pytest.mark.slow
def test_value_only_update_keeps_the_policy():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    model = _tiny_model()
    buf = RolloutBuffer(16, 2, (8, 8, 1))
    buf.bev[:] = rng.integers(0, 256, buf.bev.shape)
    buf.actions[:] = rng.uniform(-0.9, 0.9, buf.actions.shape)
    buf.returns[:] = 80.0
    buf.advantages[:] = rng.normal(size=buf.advantages.shape)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    s = PPOSettings(rollout_steps=16, epochs=3, minibatch_size=8)
    ppo_update(model, opt, buf, s, torch.device("cpu"), rng, value_only=True)
    after = model.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(k.startswith("value_head.") for k in changed)


def test_extreme_log_ratios_do_not_poison_the_update():
    loss, d = ppo_losses(torch.tensor([500.0, 0.0]), torch.tensor([0.0, 0.0]),
                         torch.tensor([-1.0, 1.0]), torch.zeros(2), torch.zeros(2),
                         torch.zeros(2), 0.2, 0.5, 0.0)
    assert torch.isfinite(loss) and torch.isfinite(d["approx_kl"])


def test_an_update_whose_minibatches_are_all_skipped_still_reports_every_figure():
    """Every minibatch non-finite (here: NaN returns): no step is taken, the weights are kept,
    and the figures the trainer logs are there, as NaN, with the skip count."""
    rng = np.random.default_rng(0)
    model = _tiny_model()
    buf = RolloutBuffer(8, 2, (8, 8, 1))
    buf.returns[:] = np.nan
    before = {k: v.clone() for k, v in model.state_dict().items()}
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    stats = ppo_update(model, opt, buf, PPOSettings(rollout_steps=8, epochs=2, minibatch_size=8),
                       torch.device("cpu"), rng)
    assert stats["skipped_minibatches"] == 4 and stats["minibatches"] == 0
    assert all(np.isnan(stats[k]) for k in ("approx_kl", "loss", "policy_loss", "clip_fraction"))
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in before.items())


@pytest.mark.slow
def test_the_reference_kl_term_holds_the_policy_near_its_anchor():
    """The same strongly advantaged update with and without ``ref_kl_coef``: the anchored policy
    ends closer (in KL) to the frozen reference, and the figure is logged either way."""
    import copy

    from gp3_ros.training.ppo import densities

    rng = np.random.default_rng(0)
    buf = RolloutBuffer(16, 2, (8, 8, 1))
    buf.bev[:] = rng.integers(0, 256, buf.bev.shape)
    buf.actions[:] = 0.8
    buf.advantages[:] = 1.0 + rng.random(buf.advantages.shape)  # every sample: more of this action
    final = {}
    for coef in (0.0, 100.0):
        torch.manual_seed(0)
        model = _tiny_model()
        ref = copy.deepcopy(model)
        with torch.no_grad():
            dist, _ = model(torch.from_numpy(buf.flat("bev")), torch.from_numpy(buf.flat(
                "measurements")))
            buf.log_probs[:] = dist.log_prob(torch.from_numpy(buf.flat("actions"))).numpy(
            ).reshape(buf.log_probs.shape)
        opt = torch.optim.Adam(model.parameters(), lr=1e-2)
        s = PPOSettings(rollout_steps=16, epochs=40, minibatch_size=32, target_kl=0.0,
                        clip_ratio=10.0, max_grad_norm=0.0, normalize_advantages=False,
                        ref_kl_coef=coef)
        stats = ppo_update(model, opt, buf, s, torch.device("cpu"), np.random.default_rng(1),
                           reference=ref)
        assert np.isfinite(stats["ref_kl"])
        a, b = densities(ref, buf, torch.device("cpu"))
        from gp3_ros.policy.distribution import BetaActions

        with torch.no_grad():
            dist, _ = model(torch.from_numpy(buf.flat("bev")), torch.from_numpy(buf.flat(
                "measurements")))
            final[coef] = float(dist.kl(BetaActions(a, b)).mean())
    assert final[0.0] > 0.05
    assert final[100.0] < 0.2 * final[0.0]


def _filled_buffer(seed=0, steps=16, n=2):
    rng = np.random.default_rng(seed)
    buf = RolloutBuffer(steps, n, (8, 8, 1))
    buf.bev[:] = rng.integers(0, 256, buf.bev.shape)
    buf.measurements[:] = rng.normal(size=buf.measurements.shape)
    buf.actions[:] = rng.uniform(-0.9, 0.9, buf.actions.shape)
    buf.advantages[:] = rng.normal(size=buf.advantages.shape)
    buf.returns[:] = rng.normal(size=buf.returns.shape)
    return buf


def _behaviour_log_probs(model, buf):
    with torch.no_grad():
        dist, v = model(torch.from_numpy(buf.flat("bev")), torch.from_numpy(buf.flat(
            "measurements")))
        buf.log_probs[:] = dist.log_prob(torch.from_numpy(buf.flat("actions"))).numpy().reshape(
            buf.log_probs.shape)
        buf.values[:] = v.numpy().reshape(buf.values.shape)


def test_the_target_kl_stop_ends_the_epochs_once_the_policy_has_moved_that_far():
    """A large step moves the policy past target_kl in the first epoch: the update stops there
    and says so; without the stop (target_kl 0) every epoch runs."""
    out = {}
    for target in (1e-4, 0.0):
        torch.manual_seed(0)
        model = _tiny_model()
        buf = _filled_buffer()
        _behaviour_log_probs(model, buf)
        s = PPOSettings(rollout_steps=16, epochs=5, minibatch_size=8, learning_rate=1e-2,
                        target_kl=target, max_grad_norm=0.0)
        opt = torch.optim.Adam(model.parameters(), lr=s.learning_rate)
        out[target] = ppo_update(model, opt, buf, s, torch.device("cpu"),
                                 np.random.default_rng(0))
    assert out[1e-4]["epochs"] == 1 and out[1e-4]["stopped_early"] == 1.0
    assert out[1e-4]["approx_kl"] > 1e-4
    assert out[0.0]["epochs"] == 5 and out[0.0]["stopped_early"] == 0.0


def test_advantage_normalisation_makes_the_update_blind_to_their_scale_and_offset():
    """Standardised per minibatch, advantages A and 100 A + 7 give the same update (value loss
    off); unnormalised they do not."""
    def run(scale, offset, normalize):
        torch.manual_seed(0)
        model = _tiny_model()
        buf = _filled_buffer()
        _behaviour_log_probs(model, buf)
        buf.advantages[:] = buf.advantages * scale + offset
        s = PPOSettings(rollout_steps=16, epochs=2, minibatch_size=8, learning_rate=1e-3,
                        target_kl=0.0, value_coef=0.0, entropy_coef=0.0, max_grad_norm=0.0,
                        normalize_advantages=normalize)
        opt = torch.optim.Adam(model.parameters(), lr=s.learning_rate)
        ppo_update(model, opt, buf, s, torch.device("cpu"), np.random.default_rng(0))
        return model.state_dict()

    a, b = run(1.0, 0.0, True), run(100.0, 7.0, True)
    assert all(torch.allclose(a[k], b[k], atol=1e-5) for k in a)
    c, d = run(1.0, 0.0, False), run(100.0, 7.0, False)
    assert any(not torch.allclose(c[k], d[k], atol=1e-3) for k in c)


def test_a_lagged_rollout_is_clipped_around_the_learners_policy_and_weighted_to_the_behaviour():
    """Decoupled PPO: a lagged rollout whose behaviour policy is the learner's own gives the
    plain update (weights 1); one from another policy is weighted by pi_learner / pi_behaviour,
    truncated at lag_weight_clip."""
    def run(lagged, shift=0.0, clip=1.0):
        torch.manual_seed(0)
        model = _tiny_model()
        buf = _filled_buffer()
        _behaviour_log_probs(model, buf)
        buf.log_probs[:] += shift  # the behaviour policy's density, as if it were another one
        buf.lagged = lagged
        s = PPOSettings(rollout_steps=16, epochs=2, minibatch_size=8, learning_rate=1e-3,
                        target_kl=0.0, lag_weight_clip=clip)
        opt = torch.optim.Adam(model.parameters(), lr=s.learning_rate)
        st = ppo_update(model, opt, buf, s, torch.device("cpu"), np.random.default_rng(0))
        return model.state_dict(), st

    plain, st0 = run(False)
    same, st1 = run(True)
    assert np.isnan(st0["lag_weight_mean"]) and st1["lag_weight_mean"] == pytest.approx(1.0)
    assert all(torch.allclose(plain[k], same[k], atol=1e-6) for k in plain)
    # behaviour density e^0.5 higher than the learner's: weight e^-0.5 (clipped ratio unchanged)
    shifted, st2 = run(True, shift=0.5)
    assert st2["lag_weight_mean"] == pytest.approx(np.exp(-0.5), rel=1e-4)
    # clipping is around the learner's policy (so the ratio is the plain one), but the
    # surrogate is weighed down against the value loss: another update
    assert any(not torch.allclose(plain[k], shifted[k], atol=1e-6) for k in plain)
    # behaviour density lower: the weight e^0.5 is truncated at the clip
    _, st3 = run(True, shift=-0.5, clip=1.2)
    assert st3["lag_weight_mean"] == pytest.approx(1.2, rel=1e-6)


def test_a_frozen_encoders_buffer_of_features_gives_the_same_update_as_its_observations():
    """With the encoder frozen, the heads trained on stored features equal the heads trained
    through the (frozen) encoder on the observations."""
    from gp3_ros.training.ppo import evaluate

    torch.manual_seed(0)
    obs_buf = _filled_buffer()
    models = []
    for mode in ("obs", "features"):
        torch.manual_seed(1)
        model = _tiny_model()
        model.encoder.requires_grad_(False)
        _behaviour_log_probs(model, obs_buf)
        buf = obs_buf
        if mode == "features":
            buf = RolloutBuffer(16, 2, feature_dim=model.cfg.state_dim)
            for name in ("actions", "log_probs", "values", "advantages", "returns",
                         "episode_starts", "expert_actions"):
                getattr(buf, name)[:] = getattr(obs_buf, name)
            with torch.no_grad():
                buf.features[:] = model.features(
                    torch.from_numpy(obs_buf.flat("bev")),
                    torch.from_numpy(obs_buf.flat("measurements"))).numpy().reshape(
                    buf.features.shape)
            d1, _ = evaluate(model, buf, slice(0, 32), torch.device("cpu"))
            d2, _ = evaluate(model, obs_buf, slice(0, 32), torch.device("cpu"))
            assert torch.allclose(d1.alpha, d2.alpha, atol=1e-6)
        s = PPOSettings(rollout_steps=16, epochs=2, minibatch_size=8, learning_rate=1e-3,
                        target_kl=0.0)
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad],
                               lr=s.learning_rate)
        ppo_update(model, opt, buf, s, torch.device("cpu"), np.random.default_rng(0))
        models.append(model.state_dict())
    assert all(torch.allclose(models[0][k], models[1][k], atol=1e-5) for k in models[0])


def test_beta_actions_at_the_bounds_stay_finite_and_in_the_box():
    """Actions exactly at -1 / +1 (a full brake, full lock) have finite log-densities (kept EPS
    inside), samples of extreme concentrations stay in [-1, 1], and mode / entropy / KL are
    finite at the concentration clamp."""
    from gp3_ros.policy.distribution import BetaActions

    conc = torch.tensor([[1.001, 500.0], [500.0, 1.001], [500.0, 500.0]])
    d = BetaActions(conc, conc.flip(1))
    edges = torch.tensor([[-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
    assert torch.isfinite(d.log_prob(edges)).all()
    torch.manual_seed(0)
    for _ in range(20):
        a = d.sample()
        assert ((a >= -1.0) & (a <= 1.0)).all() and torch.isfinite(d.log_prob(a)).all()
    assert torch.isfinite(d.entropy()).all() and torch.isfinite(d.mode()).all()
    assert torch.isfinite(d.kl(BetaActions(conc.flip(1), conc))).all()
    assert (d.mode().abs() <= 1.0).all()


def test_per_head_clipping_bounds_the_actor_and_the_critic_apart():
    """A large critic gradient scales the actor's step down under the global norm, not per head."""
    from gp3_ros.training.ppo import actor_critic_parameters, clip_gradients

    def grads(scope):
        torch.manual_seed(0)
        policy = _tiny_model()
        actor, critic = actor_critic_parameters(policy)
        for p in actor:
            p.grad = torch.full_like(p, 0.1)
        for p in critic:
            p.grad = torch.full_like(p, 10.0)
        n_all, n_actor, n_critic = clip_gradients(policy, 0.5, scope)
        norm = torch.nn.utils.get_total_norm
        return (n_all, n_actor, n_critic, float(norm([p.grad for p in actor])),
                float(norm([p.grad for p in critic])))

    n_all, n_actor, n_critic, actor_after, critic_after = grads("per_head")
    assert float(n_critic) > 0.5 and float(n_actor) > 0.5
    assert float(n_all) == pytest.approx(float(torch.hypot(n_actor, n_critic)), rel=1e-5)
    assert actor_after == pytest.approx(0.5, rel=1e-4)  # each head at the limit
    assert critic_after == pytest.approx(0.5, rel=1e-4)
    _, _, _, actor_global, critic_global = grads("global")
    assert float(torch.hypot(torch.tensor(actor_global), torch.tensor(critic_global))) == \
        pytest.approx(0.5, rel=1e-4)
    assert actor_global < 0.05 * actor_after  # the critic's norm shrank the actor's step
    with pytest.raises(ValueError, match="scope"):
        clip_gradients(_tiny_model(), 0.5, "both")
