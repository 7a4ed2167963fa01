"""Metrics of the graph model beside the constant-velocity / -acceleration baselines.

On the same windows (targets with a full history and a full future), for every predictor:

- ``ade`` / ``fde``: mean / final L2 error (m) of the most likely prediction.
- ``min_ade_20`` / ``min_fde_20``: best of 20 samples (each metric minimised over the samples
  separately, the usual protocol). The model samples z from p(z|x), then per step a GMM
  component and a velocity, integrated to positions; a baseline samples 20 trajectories from its
  Gaussian (one standard-normal offset per sample scaled by the per-step sigma: a coherent
  trajectory, not per-step jitter).
- ``nll``: negative log-likelihood (nats) of the ground-truth position per step, averaged over
  the horizon: the model's integrated GMM marginalised over all z values with p(z|x); a baseline's
  isotropic Gaussian with its sigma.
- ``kde_nll``: Trajectron++'s KDE NLL (nats): per step a Gaussian kernel density estimate
  (Scott's bandwidth, as ``scipy.stats.gaussian_kde``) over ``kde_samples`` (2000) samples of the
  predictor's distribution, evaluated at the ground-truth position, the log-density clipped below
  at -20; the model's samples as for best-of-N (z from p(z|x), component, velocity), a baseline's
  from its isotropic Gaussian (the same sigma model as its ``nll``). Only when ``kde_samples`` > 0.
- ``mse``: the paper's MSE, the mean squared L2 error (m^2) of the most likely prediction.

Top-level values are over the full horizon, the windows' own (7 steps = 2.8 s by default, 12 =
4.8 s on the ETH/UCY protocol; the baselines predict the same); ``per_step`` gives each metric
with the horizon cut at every step (``t`` in seconds; ``fde`` there is the error at that step,
``nll`` the NLL at that step).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from gp3_ros.prediction.baselines import (ConstantAccelerationPredictor,
                                          ConstantVelocityPredictor, KinematicBaselineConfig)
from gp3_ros.prediction.datasets import WindowSet
from gp3_ros.prediction.graph.model import VelocityGMM
from gp3_ros.prediction.interface import AgentHistories

METRICS = ["ade", "fde", "min_ade_20", "min_fde_20", "nll", "kde_nll", "mse"]
KDE_LOG_PDF_MIN = -20.0  # Trajectron++'s lower bound of the KDE log-density
KDE_CHUNK = 64  # windows per KDE block (memory: chunk x samples x horizon x 2 doubles)


def kde_nll(samples: np.ndarray, gt: np.ndarray,
            log_pdf_min: float = KDE_LOG_PDF_MIN) -> np.ndarray:
    """Trajectron++'s KDE NLL per window and step: ``samples`` (B, N, T, 2), ``gt`` (B, T, 2).

    Per (window, step) a 2-D Gaussian KDE of the N samples with Scott's rule (the kernel
    covariance is the samples' unbiased covariance times ``N ** (-2 / 6)``: scipy's
    ``gaussian_kde`` default), log-density at ``gt`` clipped below at ``log_pdf_min``; returns
    ``-log p`` (B, T). A degenerate sample set (singular covariance, where scipy raises) gets the
    bound (NLL ``-log_pdf_min``).
    """
    s = np.asarray(samples, np.float64)
    g = np.asarray(gt, np.float64)
    n = s.shape[1]
    if n < 2:
        raise ValueError(f"kde_nll needs at least 2 samples, got {n}")
    c = s - s.mean(1, keepdims=True)
    f2 = n ** (-1.0 / 3.0)  # Scott's factor n^(-1/(d+4)), squared, d = 2
    vxx = (c[..., 0] ** 2).sum(1) / (n - 1) * f2  # (B, T)
    vyy = (c[..., 1] ** 2).sum(1) / (n - 1) * f2
    vxy = (c[..., 0] * c[..., 1]).sum(1) / (n - 1) * f2
    det = vxx * vyy - vxy ** 2
    ok = np.isfinite(det) & (det > 1e-300 * np.maximum(vxx * vyy, 1e-300))
    safe = np.where(ok, det, 1.0)
    d = g[:, None] - s  # (B, N, T, 2)
    maha = (vyy[:, None] * d[..., 0] ** 2 - 2 * vxy[:, None] * d[..., 0] * d[..., 1]
            + vxx[:, None] * d[..., 1] ** 2) / safe[:, None]
    e = -0.5 * maha
    m = e.max(1)
    lse = m + np.log(np.exp(e - m[:, None]).sum(1))
    logp = lse - math.log(n) - math.log(2 * math.pi) - 0.5 * np.log(safe)
    logp = np.where(ok, logp, log_pdf_min)
    return -np.maximum(logp, log_pdf_min)


def kde_nll_chunked(samples_fn, gt: np.ndarray, chunk: int = KDE_CHUNK) -> np.ndarray:
    """:func:`kde_nll` over blocks of windows; ``samples_fn(lo, hi)`` gives their samples."""
    out = np.empty(gt.shape[:2])
    for lo in range(0, gt.shape[0], chunk):
        hi = min(lo + chunk, gt.shape[0])
        out[lo:hi] = kde_nll(samples_fn(lo, hi), gt[lo:hi])
    return out


def window_tensors(ws: WindowSet) -> dict[str, torch.Tensor]:
    h = ws.history
    node = torch.from_numpy(np.ascontiguousarray(ws.node_xy))
    return {"node_xy": node[:, :h], "node_valid": torch.ones(node.shape[0], h, dtype=torch.bool),
            "fut_xy": node[:, h:], "nb_xy": torch.from_numpy(ws.nb_xy),
            "nb_valid": torch.from_numpy(ws.nb_valid),
            "nb_class": torch.from_numpy(ws.nb_class.astype(np.int64))}


def sample_given_latents(g: VelocityGMM, z: torch.Tensor, dt: float,
                         generator: torch.Generator | None = None) -> torch.Tensor:
    """Position samples (B, N, T, 2) of the decoded mixtures of every z (``g``: (B, Z, T, K)),
    sample n using latent ``z[b, n]``: per step a component by inverse CDF of its weights, then
    a velocity from that component's Gaussian, integrated (the distribution of
    :meth:`GraphTrajectron.sample` on ``decode(x, onehot(z))``, without decoding per sample or
    gathering every component's parameters per sample)."""
    b, zn, t_len, k = g.log_pi.shape
    n = z.shape[1]
    cdf = torch.cumsum(g.log_pi.exp(), -1).reshape(b, zn * t_len, k)
    cdf[..., -1] = float("inf")  # rounding: the last component catches u near 1
    rows = (z[:, :, None] * t_len + torch.arange(t_len)).reshape(b, n * t_len)  # (B, N*T)
    u = torch.rand(b, n * t_len, 1, generator=generator)
    c = torch.gather(cdf, 1, rows[..., None].expand(b, n * t_len, k))
    comp = torch.searchsorted(c, u)[..., 0]  # (B, N*T): the number of cdf values below u
    flat = rows * k + comp  # index into (Z*T*K)

    def at(a: torch.Tensor) -> torch.Tensor:  # (B, Z, T, K, ...) -> (B, N*T, ...)
        a2 = a.reshape(b, zn * t_len * k, -1)
        return torch.gather(a2, 1, flat[..., None].expand(b, n * t_len, a2.shape[-1]))

    mu, ls, rho = at(g.mu), at(g.log_sigma), at(g.corr)[..., 0]
    e = torch.randn(b, n * t_len, 2, generator=generator)
    sig = ls.exp()
    vx = mu[..., 0] + sig[..., 0] * e[..., 0]
    vy = mu[..., 1] + sig[..., 1] * (rho * e[..., 0] + torch.sqrt(1 - rho ** 2) * e[..., 1])
    v = torch.stack([vx, vy], -1).reshape(b, n, t_len, 2)
    return torch.cumsum(v, dim=2) * dt


@torch.inference_mode()
def model_outputs(model, ws: WindowSet, n_samples: int, generator: torch.Generator,
                  with_nll: bool = True, with_samples: bool = True,
                  kde_samples: int = 0,
                  kde_generator: torch.Generator | None = None) -> dict[str, np.ndarray]:
    """Most likely prediction, per-step NLL and samples of the model on windows (world frame);
    with ``kde_samples`` > 0 also the per-step KDE NLL of that many samples (drawn with
    ``kde_generator``, so that the best-of-N samples do not depend on whether it is computed)."""
    t = window_tensors(ws)
    inp = model.prepare(t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"], t["nb_class"])
    x = model.encode(inp)
    log_pz = torch.log_softmax(model.p_z(x), -1)
    b = x.shape[0]
    mu, sig, lp_modes = model.top_modes(x, log_pz, inp.v_now, model.cfg.inference_modes)
    ml, ml_sig = model.combine_modes(mu, sig, lp_modes)
    out = {"xy": model.to_world(inp, ml).double().numpy(), "sigma": ml_sig.double().numpy()}
    if model.cv_blend is not None:
        out["xy"] = model.cv_blend.apply(
            out["xy"], out["sigma"], model.to_world(inp, mu).double().numpy(),
            sig.double().numpy(), torch.softmax(lp_modes, -1).double().numpy(),
            t["node_xy"].double().numpy(), model.cfg.dt, t["node_valid"].numpy())
    g_all = None
    if with_nll or kde_samples > 0:
        g_all = model.decode(x, model.all_latents(b), inp.v_now)  # every z: (B, Z, T, K)
    if with_nll:
        y = model.local_future(inp, t["fut_xy"])
        pg = model.integrate(g_all)
        lp = model.log_prob(pg, y)  # (B, Z, T)
        out["nll"] = (-torch.logsumexp(log_pz[..., None] + lp, 1)).double().numpy()
    if kde_samples > 0:
        kgen = kde_generator if kde_generator is not None else generator
        zk = torch.multinomial(log_pz.exp(), kde_samples, replacement=True, generator=kgen)

        def kde_block(lo: int, hi: int) -> np.ndarray:
            g = VelocityGMM(g_all.log_pi[lo:hi], g_all.mu[lo:hi], g_all.log_sigma[lo:hi],
                            g_all.corr[lo:hi])
            s = sample_given_latents(g, zk[lo:hi], model.cfg.dt, kgen)  # local
            rot, org = inp.rot[lo:hi], inp.origin[lo:hi]
            w = torch.einsum("bij,bntj->bnti", rot, s) + org[:, None, None]
            return w.double().numpy()

        out["kde_nll"] = kde_nll_chunked(kde_block, t["fut_xy"].double().numpy())
    if with_samples:
        zi = torch.multinomial(log_pz.exp(), n_samples, replacement=True, generator=generator)
        g = model.decode(x, model.latent_onehot(zi), inp.v_now)
        s = model.sample(g, generator)
        out["samples"] = model.to_world(inp, s).double().numpy()
    return out


def baseline_outputs(predictor, ws: WindowSet, n_samples: int, rng: np.random.Generator,
                     kde_samples: int = 0,
                     kde_rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
    h = ws.history
    m = len(ws)
    hist = AgentHistories(ws.agent.astype(np.int64), ws.node_class.copy(),
                          ws.node_xy[:, :h].astype(np.float64), np.ones((m, h), bool),
                          dt=getattr(predictor, "dt", 0.4))
    p = predictor.predict(hist)
    fut = ws.node_xy[:, h:].astype(np.float64)
    sig = np.maximum(p.sigma, 1e-6)
    d2 = ((p.xy - fut) ** 2).sum(-1)
    nll = np.log(2 * math.pi * sig ** 2) + d2 / (2 * sig ** 2)
    e = rng.standard_normal((m, n_samples, 1, 2))
    samples = p.xy[:, None] + e * sig[:, None, :, None]
    out = {"xy": p.xy, "sigma": p.sigma, "nll": nll, "samples": samples}
    if kde_samples > 0:
        krng = kde_rng if kde_rng is not None else rng

        def kde_block(lo: int, hi: int) -> np.ndarray:
            ek = krng.standard_normal((hi - lo, kde_samples, 1, 2))
            return p.xy[lo:hi, None] + ek * sig[lo:hi, None, :, None]

        out["kde_nll"] = kde_nll_chunked(kde_block, fut)
    return out


class MetricAccumulator:
    """Sums per-step errors over batches; :meth:`result` gives the JSON-ready dict."""

    def __init__(self, horizon: int, dt: float):
        self.t_len, self.dt = horizon, dt
        self.n = 0
        self.disp = np.zeros(horizon)  # sum of L2 error per step
        self.sq = np.zeros(horizon)
        self.nll = np.zeros(horizon)
        self.kde = np.zeros(horizon)
        self.has_kde = False
        self.min_ade = np.zeros(horizon)  # sum of min over samples of ADE cut at step t
        self.min_fde = np.zeros(horizon)
        self.has_nll = False
        self.has_samples = False

    def add(self, out: dict[str, np.ndarray], fut: np.ndarray) -> None:
        err = np.linalg.norm(out["xy"] - fut, axis=-1)  # (B, T)
        self.n += err.shape[0]
        self.disp += err.sum(0)
        self.sq += (err ** 2).sum(0)
        if "nll" in out:
            self.has_nll = True
            self.nll += out["nll"].sum(0)
        if "kde_nll" in out:
            self.has_kde = True
            self.kde += out["kde_nll"].sum(0)
        if "samples" in out:
            self.has_samples = True
            se = np.linalg.norm(out["samples"] - fut[:, None], axis=-1)  # (B, S, T)
            cum = np.cumsum(se, -1) / np.arange(1, self.t_len + 1)
            self.min_ade += cum.min(1).sum(0)
            self.min_fde += se.min(1).sum(0)

    def result(self) -> dict:
        n = max(self.n, 1)
        steps = np.arange(1, self.t_len + 1)
        ade = np.cumsum(self.disp / n) / steps
        fde = self.disp / n
        mse = np.cumsum(self.sq / n) / steps
        per = {"t": (steps * self.dt).round(6).tolist(), "ade": ade.tolist(), "fde": fde.tolist(),
               "mse": mse.tolist()}
        res = {"ade": float(ade[-1]), "fde": float(fde[-1])}
        if self.has_samples:
            per["min_ade_20"] = (self.min_ade / n).tolist()
            per["min_fde_20"] = (self.min_fde / n).tolist()
            res["min_ade_20"] = per["min_ade_20"][-1]
            res["min_fde_20"] = per["min_fde_20"][-1]
        if self.has_nll:
            per["nll"] = (self.nll / n).tolist()
            res["nll"] = float(np.mean(self.nll / n))
        if self.has_kde:
            per["kde_nll"] = (self.kde / n).tolist()
            res["kde_nll"] = float(np.mean(self.kde / n))
        res["mse"] = float(mse[-1])
        res["per_step"] = per
        return res


def evaluate(model, ws: WindowSet, samples: int = 20, seed: int = 0, batch_size: int = 1024,
             baselines: bool = True, baseline_config: KinematicBaselineConfig | None = None,
             with_nll: bool = True, with_samples: bool = True, progress=None,
             kde_samples: int = 0) -> dict:
    """The full report on ``ws``: ``{"model": ..., "constant_velocity": ..., ...}``;
    ``kde_samples`` > 0 adds ``kde_nll`` (Trajectron++'s KDE NLL of that many samples)."""
    horizon = ws.horizon
    dt = model.cfg.dt if model is not None else 0.4
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    # the KDE's samples from their own streams: best-of-N figures are the same with or without it
    kgen = torch.Generator().manual_seed(seed + 1)
    krng = np.random.default_rng(seed + 1)
    preds = {}
    if model is not None:
        preds["model"] = None
    if baselines:
        # the baselines predict the windows' horizon (their config's sigma model, any horizon)
        bc = replace(baseline_config or KinematicBaselineConfig(), horizon=horizon)
        preds["constant_velocity"] = ConstantVelocityPredictor(bc)
        preds["constant_acceleration"] = ConstantAccelerationPredictor(bc)
    acc = {k: MetricAccumulator(horizon, dt) for k in preds}
    starts = range(0, len(ws), batch_size)
    if progress is not None:
        starts = progress(starts)
    for s in starts:
        b = ws.subset(np.arange(s, min(s + batch_size, len(ws))))
        fut = b.node_xy[:, ws.history:].astype(np.float64)
        for name, p in preds.items():
            if p is None:
                out = model_outputs(model, b, samples, gen, with_nll, with_samples, kde_samples,
                                    kgen)
            else:
                out = baseline_outputs(p, b, samples, rng, kde_samples, krng)
            acc[name].add(out, fut)
    report = {k: a.result() for k, a in acc.items()}
    report["n_windows"] = len(ws)
    if model is not None:  # what the "model" row's most likely trajectory is
        report["model_most_likely"] = ("blended with constant velocity (checkpoint cv_blend)"
                                       if model.cv_blend is not None else "the model's own")
    return report


def mean_reports(reports: list[dict]) -> dict:
    """Element-wise mean of several reports (the ETH/UCY five-split mean)."""
    out: dict = {}
    for key in reports[0]:
        vals = [r[key] for r in reports]
        if isinstance(vals[0], dict):
            out[key] = mean_reports(vals)
        elif isinstance(vals[0], list):
            out[key] = np.mean(np.asarray(vals, float), 0).tolist()
        elif isinstance(vals[0], (int, float)):
            out[key] = float(np.mean(vals))
    return out


def table(report: dict, title: str = "") -> list[str]:
    """Human-readable lines (metres / nats) for stderr and the docs."""
    lines = [title] if title else []
    lines.append(f"{'predictor':24s} " + " ".join(f"{m:>10s}" for m in METRICS))
    for name, r in report.items():
        if not isinstance(r, dict) or "ade" not in r:
            continue
        vals = " ".join(f"{r.get(m, float('nan')):10.3f}" for m in METRICS)
        lines.append(f"{name:24s} {vals}")
    return lines
