"""PPO's clipped update (Schulman et al. 2017), read top to bottom as in CleanRL's
``ppo_continuous_action.py``: the loss of one minibatch (:func:`ppo_losses`) and the epochs over a
rollout with the target-KL stop (:func:`ppo_update`). Every diagnostic is returned for logging.
"""

from __future__ import annotations

import numpy as np
import torch

from gp3_ros.training.buffer import RolloutBuffer
from gp3_ros.training.config import PPOSettings


def ppo_losses(new_log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor,
               new_value: torch.Tensor, returns: torch.Tensor, entropy: torch.Tensor,
               clip_ratio: float, value_coef: float, entropy_coef: float,
               value_scale: float = 1.0) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The paper's L = -(clipped surrogate) + c1 * value loss - c2 * entropy (to minimise).

    The value loss compares values and returns in units of ``value_scale`` (the policy
    config's: what the value head predicts)."""
    # A concentrated Beta makes log-probabilities steep: bound the log-ratio so that one extreme
    # sample cannot overflow exp() (the clipped objective ignores such ratios anyway).
    log_ratio = (new_log_prob - old_log_prob).clamp(-20.0, 20.0)
    ratio = log_ratio.exp()
    pg1 = -advantages * ratio
    pg2 = -advantages * ratio.clamp(1.0 - clip_ratio, 1.0 + clip_ratio)
    policy_loss = torch.max(pg1, pg2).mean()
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


@torch.no_grad()
def reference_densities(reference, bev: np.ndarray, meas: np.ndarray, device: torch.device,
                        chunk: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """The frozen reference policy's Beta parameters (alpha, beta), each (N, A), at every
    rollout state: computed once per update, since the reference does not change while the
    epochs run."""
    alphas, betas = [], []
    for i in range(0, len(bev), chunk):
        dist, _ = reference(torch.from_numpy(bev[i:i + chunk]).to(device),
                            torch.from_numpy(meas[i:i + chunk]).to(device), autocast=True)
        alphas.append(dist.alpha.cpu())
        betas.append(dist.beta.cpu())
    return torch.cat(alphas), torch.cat(betas)


def ppo_update(policy, optimizer, buf: RolloutBuffer, s: PPOSettings, device: torch.device,
               generator: np.random.Generator, value_only: bool = False,
               label_eps: float = 0.02, reference=None) -> dict[str, float]:
    """Epochs of minibatch updates over ``buf``; stops early when the mean approximate KL of an
    epoch exceeds ``target_kl``. ``value_only``: only the value head learns (critic warm-up).
    ``s.bc_coef > 0`` adds ``bc_coef * imitation_loss`` (labels pulled ``label_eps`` inside the
    action box, as in the DAgger phase). ``reference`` (a frozen policy) with
    ``s.ref_kl_coef > 0`` adds ``ref_kl_coef * KL(pi || pi_ref)``, analytic for the Betas, and
    logs it as ``ref_kl`` (also when its weight is 0, as a diagnostic)."""
    from gp3_ros.policy.distribution import BetaActions

    n = buf.steps * buf.n_envs
    bev, meas = buf.flat("bev"), buf.flat("measurements")
    ref = None if reference is None else reference_densities(reference, bev, meas, device)
    expert = torch.from_numpy(buf.flat("expert_actions"))
    actions = torch.from_numpy(buf.flat("actions"))
    old_lp = torch.from_numpy(buf.flat("log_probs"))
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
            dist, value = policy(torch.from_numpy(bev[idx]).to(device),
                                 torch.from_numpy(meas[idx]).to(device), autocast=True)
            adv = adv_all[idx].to(device)
            if s.normalize_advantages:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            new_lp = dist.log_prob(actions[idx].to(device))
            returns = ret_all[idx].to(device)
            loss, d = ppo_losses(new_lp, old_lp[idx].to(device), adv, value, returns,
                                 dist.entropy(), s.clip_ratio, s.value_coef, s.entropy_coef,
                                 policy.cfg.value_scale)
            if s.bc_coef > 0.0 and not value_only:
                bc = imitation_loss(dist, expert[idx].to(device), label_eps)
                if bc is not None:
                    loss = loss + s.bc_coef * bc
                    d["bc_nll"] = bc.detach()
            if ref is not None:
                ref_kl = dist.kl(BetaActions(ref[0][idx].to(device), ref[1][idx].to(device)))
                ref_kl = ref_kl.mean()
                d["ref_kl"] = ref_kl.detach()
                if s.ref_kl_coef > 0.0 and not value_only:
                    loss = loss + s.ref_kl_coef * ref_kl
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
            grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), s.max_grad_norm
                                                       if s.max_grad_norm > 0 else float("inf"))
            if not torch.isfinite(grad_norm):
                optimizer.zero_grad(set_to_none=True)
                skipped += 1
                continue
            optimizer.step()
            d["grad_norm"] = grad_norm.detach()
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
              "loss"):
        out.setdefault(k, float("nan"))  # no minibatch ran (all skipped): logged as NaN
    var_y = float(np.var(buf.flat("returns")))
    out["explained_variance"] = (float("nan") if var_y == 0 else
                                 1.0 - float(np.var(buf.flat("returns") - old_v)) / var_y)
    out["epochs"] = float(epochs_done)
    out["stopped_early"] = float(stopped_early)
    out["minibatches"] = float(count)
    out["skipped_minibatches"] = float(skipped)
    return out
