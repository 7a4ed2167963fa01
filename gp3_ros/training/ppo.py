"""PPO's clipped update (Schulman et al. 2017), read top to bottom as in CleanRL's
``ppo_continuous_action.py``: the loss of one minibatch (:func:`ppo_losses`) and the epochs over a
rollout with the target-KL stop (:func:`ppo_update`). Every diagnostic is returned for logging.
"""

from __future__ import annotations

import numpy as np
import torch

from gp3_ros.policy.distribution import BetaActions
from gp3_ros.training.buffer import RolloutBuffer
from gp3_ros.training.config import PPOSettings
from gp3_ros.training.transfer import to_device


def actor_critic_parameters(policy: torch.nn.Module, trainable_only: bool = True
                            ) -> tuple[list[torch.nn.Parameter], list[torch.nn.Parameter]]:
    """The actor's weights (everything but the value head: the encoder, shared, counts as the
    actor's) and the critic's (the value head): the split the optimizer's learning-rate groups
    and per-head gradient clipping both use."""
    actor, critic = [], []
    for name, p in policy.named_parameters():
        if trainable_only and not p.requires_grad:
            continue
        (critic if name.startswith("value_head.") else actor).append(p)
    return actor, critic


def clip_gradients(policy: torch.nn.Module, max_norm: float, scope: str = "global"
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Clip the gradients in place; returns the norms before clipping: (all, actor, critic).
    ``scope`` "global" bounds the norm over every weight, "per_head" the actor's and the
    critic's apart. ``max_norm`` 0 = no clipping."""
    limit = max_norm if max_norm > 0 else float("inf")
    actor, critic = actor_critic_parameters(policy)
    actor_g = [p.grad for p in actor if p.grad is not None]
    critic_g = [p.grad for p in critic if p.grad is not None]
    zero = torch.zeros(())
    n_actor = torch.nn.utils.get_total_norm(actor_g) if actor_g else zero
    n_critic = torch.nn.utils.get_total_norm(critic_g) if critic_g else zero
    n_all = torch.sqrt(n_actor.float() ** 2 + n_critic.float() ** 2)
    if scope == "global":
        torch.nn.utils.clip_grads_with_norm_(actor + critic, limit, n_all)
    elif scope == "per_head":
        torch.nn.utils.clip_grads_with_norm_(actor, limit, n_actor)
        torch.nn.utils.clip_grads_with_norm_(critic, limit, n_critic)
    else:
        raise ValueError(f"scope = {scope!r} must be global or per_head")
    return n_all, n_actor, n_critic


def ppo_losses(new_log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor,
               new_value: torch.Tensor, returns: torch.Tensor, entropy: torch.Tensor,
               clip_ratio: float, value_coef: float, entropy_coef: float,
               value_scale: float = 1.0, weights: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The paper's L = -(clipped surrogate) + c1 * value loss - c2 * entropy (to minimise).

    The value loss compares values and returns in units of ``value_scale`` (the policy
    config's: what the value head predicts). ``weights`` (per sample): the decoupled objective
    of a lagged rollout (Hilton et al. 2022), ``old_log_prob`` then being the proximal policy's
    (the learner's at the update's start) and ``weights`` = pi_prox / pi_behaviour, truncated."""
    # A concentrated Beta makes log-probabilities steep: bound the log-ratio so that one extreme
    # sample cannot overflow exp() (the clipped objective ignores such ratios anyway).
    log_ratio = (new_log_prob - old_log_prob).clamp(-20.0, 20.0)
    ratio = log_ratio.exp()
    pg1 = -advantages * ratio
    pg2 = -advantages * ratio.clamp(1.0 - clip_ratio, 1.0 + clip_ratio)
    per_sample = torch.max(pg1, pg2)
    policy_loss = (per_sample if weights is None else weights * per_sample).mean()
    value_loss = 0.5 * ((new_value - returns) / value_scale).pow(2).mean()
    entropy_mean = entropy.mean()
    loss = policy_loss + value_coef * value_loss - entropy_coef * entropy_mean
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()  # the unbiased k3 estimator
        clip_fraction = ((ratio - 1.0).abs() > clip_ratio).float().mean()
    return loss, {"policy_loss": policy_loss.detach(), "value_loss": value_loss.detach(),
                  "entropy": entropy_mean.detach(), "approx_kl": approx_kl,
                  "clip_fraction": clip_fraction}


def imitation_loss(dist, expert_actions: torch.Tensor, label_eps: float) -> torch.Tensor | None:
    """Mean -log pi(expert action) over the minibatch rows that have a label (None if none):
    the optional ``bc_coef`` term, the DAgger phase's likelihood on the rollout's own states."""
    has = ~torch.isnan(expert_actions[:, 0])
    if not bool(has.any()):
        return None
    lim = 1.0 - label_eps
    target = expert_actions.nan_to_num(0.0).clamp(-lim, lim)
    nll = -dist.log_prob(target)
    return nll[has].mean()


def evaluate(policy, buf: RolloutBuffer, idx, device: torch.device, autocast: bool = True):
    """(distribution, value) of ``policy`` at the buffer's states ``idx`` (an index array or a
    slice): the whole network on stored observations, or only its heads on stored encoder
    features (a frozen encoder)."""
    if buf.features is not None:
        return policy.heads(to_device(buf.flat("features")[idx], device))
    return policy(to_device(buf.flat("bev")[idx], device),
                  to_device(buf.flat("measurements")[idx], device), autocast=autocast)


@torch.no_grad()
def densities(policy, buf: RolloutBuffer, device: torch.device, chunk: int = 256
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """``policy``'s Beta parameters (alpha, beta), each (N, A), at every rollout state: for a
    policy that does not change while the epochs run (the frozen reference; the proximal policy
    of a lagged rollout), computed once per update."""
    n = buf.steps * buf.n_envs
    alphas, betas = [], []
    for i in range(0, n, chunk):
        dist, _ = evaluate(policy, buf, slice(i, i + chunk), device)
        alphas.append(dist.alpha.cpu())
        betas.append(dist.beta.cpu())
    return torch.cat(alphas), torch.cat(betas)


def ppo_update(policy, optimizer, buf: RolloutBuffer, s: PPOSettings, device: torch.device,
               generator: np.random.Generator, value_only: bool = False,
               label_eps: float = 0.02, reference=None, ref_kl_coef: float | None = None,
               lag_weight_clip: float | None = None) -> dict[str, float]:
    """Epochs of minibatch updates over ``buf``; stops early when the mean approximate KL of an
    epoch exceeds ``target_kl``. ``value_only``: only the value head learns (critic warm-up).
    ``s.bc_coef > 0`` adds ``bc_coef * imitation_loss`` (labels pulled ``label_eps`` inside the
    action box, as in the DAgger phase). ``reference`` (a frozen policy) with
    ``s.ref_kl_coef > 0`` adds ``ref_kl_coef * KL(pi || pi_ref)``, analytic for the Betas, and
    logs it as ``ref_kl`` (also when its weight is 0, as a diagnostic); ``ref_kl_coef`` (when
    given) replaces ``s.ref_kl_coef`` (a decaying anchor). A ``buf.lagged`` rollout is corrected
    for its policy lag (decoupled PPO; ``lag_weight_clip`` defaults to ``s.lag_weight_clip``).
    ``buf.features``: only the heads are evaluated (a frozen encoder)."""
    ref_kl_coef = s.ref_kl_coef if ref_kl_coef is None else float(ref_kl_coef)
    lag_weight_clip = s.lag_weight_clip if lag_weight_clip is None else float(lag_weight_clip)

    n = buf.steps * buf.n_envs
    ref = None if reference is None else densities(reference, buf, device)
    expert = torch.from_numpy(buf.flat("expert_actions"))
    actions = torch.from_numpy(buf.flat("actions"))
    old_lp = torch.from_numpy(buf.flat("log_probs"))
    lag_w = None
    if buf.lagged:  # collected with the weights before the last update: clip around the
        # learner's own policy now (the proximal one) and weigh by pi_prox / pi_behaviour
        prox = BetaActions(*densities(policy, buf, device))
        prox_lp = prox.log_prob(actions)
        lag_w = (prox_lp - old_lp).clamp(max=20.0).exp().clamp(max=lag_weight_clip)
        old_lp = prox_lp
    adv_all = torch.from_numpy(buf.flat("advantages"))
    ret_all = torch.from_numpy(buf.flat("returns"))
    old_v = buf.flat("values")
    mb = min(s.minibatch_size, n)
    sums: dict[str, float] = {}
    count = 0
    epochs_done = 0
    skipped = 0
    stopped_early = False
    for epoch in range(s.epochs):
        order = generator.permutation(n)
        kls = []
        for start in range(0, n - mb + 1, mb):
            idx = np.sort(order[start:start + mb])
            dist, value = evaluate(policy, buf, idx, device)
            adv = adv_all[idx].to(device)
            if s.normalize_advantages:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            new_lp = dist.log_prob(actions[idx].to(device))
            returns = ret_all[idx].to(device)
            loss, d = ppo_losses(new_lp, old_lp[idx].to(device), adv, value, returns,
                                 dist.entropy(), s.clip_ratio, s.value_coef, s.entropy_coef,
                                 policy.cfg.value_scale,
                                 None if lag_w is None else lag_w[idx].to(device))
            if s.bc_coef > 0.0 and not value_only:
                bc = imitation_loss(dist, expert[idx].to(device), label_eps)
                if bc is not None:
                    loss = loss + s.bc_coef * bc
                    d["bc_nll"] = bc.detach()
            if ref is not None:
                ref_kl = dist.kl(BetaActions(ref[0][idx].to(device), ref[1][idx].to(device)))
                ref_kl = ref_kl.mean()
                d["ref_kl"] = ref_kl.detach()
                if ref_kl_coef > 0.0 and not value_only:
                    loss = loss + ref_kl_coef * ref_kl
            if value_only:  # critic warm-up: only the value head learns; the policy is kept
                loss = 0.5 * ((value - returns) / policy.cfg.value_scale).pow(2).mean()
            if not torch.isfinite(loss):  # never let one bad minibatch poison the weights
                skipped += 1
                continue
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if value_only:
                for name, p in policy.named_parameters():
                    if not name.startswith("value_head."):
                        p.grad = None  # Adam skips parameters without a gradient
            grad_norm, grad_actor, grad_critic = clip_gradients(policy, s.max_grad_norm,
                                                                s.grad_clip_scope)
            if not torch.isfinite(grad_norm):
                optimizer.zero_grad(set_to_none=True)
                skipped += 1
                continue
            optimizer.step()
            d["grad_norm"] = grad_norm.detach()
            d["grad_norm_actor"] = grad_actor.detach()
            d["grad_norm_critic"] = grad_critic.detach()
            d["acc_undecided"] = dist.undecided()[:, 0].float().mean().detach()
            d["loss"] = loss.detach()
            for k, v in d.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            count += 1
            kls.append(float(d["approx_kl"]))
        epochs_done = epoch + 1
        if not value_only and s.target_kl > 0 and kls and np.mean(kls) > s.target_kl:
            stopped_early = True
            break
    out = {k: v / max(count, 1) for k, v in sums.items()}
    for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "grad_norm",
              "grad_norm_actor", "grad_norm_critic", "loss"):
        out.setdefault(k, float("nan"))  # no minibatch ran (all skipped): logged as NaN
    var_y = float(np.var(buf.flat("returns")))
    out["explained_variance"] = (float("nan") if var_y == 0 else
                                 1.0 - float(np.var(buf.flat("returns") - old_v)) / var_y)
    out["lag_weight_mean"] = float("nan") if lag_w is None else float(lag_w.mean())
    out["epochs"] = float(epochs_done)
    out["stopped_early"] = float(stopped_early)
    out["minibatches"] = float(count)
    out["skipped_minibatches"] = float(skipped)
    return out
