"""``GraphPredictor``: the learned predictor behind the prediction interface.

``predict(AgentHistories) -> PredictedTrajectories``. Each class is routed to its model
(vehicles -> the vehicle model, pedestrians -> the pedestrian model); all agents of a class are
predicted in one batched pass: every agent is a target and every agent of the model's neighbour
classes is a candidate neighbour (the scene graph keeps those within the edge radius at each
step), so there is no per-agent Python loop. Agents of a class without a model, or with fewer
than ``min_history`` observed points, get constant velocity (the documented fallback).

Outputs: ``inference_modes`` modes = the most likely z values, each with its GMM point estimate
(``component_estimate``) and isotropic sigma per step (sqrt of the mean eigenvalue of the
integrated covariance), with p(z|x) renormalised over the modes kept (mode 0 = the most likely
z); and the most likely trajectory (``latent_estimate``: mode 0, or the p(z|x)-weighted average
of the modes with the mixture's total spread as sigma).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.core.paths import share_dir
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.prediction.baselines import ConstantVelocityPredictor
from gp3_ros.prediction.checkpoint import load_checkpoint
from gp3_ros.prediction.graph.config import (CLASS_BY_NAME, PredictorConfig,
                                             load_predictor_config)
from gp3_ros.prediction.graph.fast import (FastInference, decode_joint, encode_joint, joint_key,
                                           resolve_precision)
from gp3_ros.prediction.interface import AgentHistories, PredictedTrajectories


def _resolve(path: str | Path) -> Path:
    p = Path(path)
    return p if p.is_absolute() or p.exists() else share_dir() / p


class ModelRunner:
    """One loaded model: batched inference on (targets, candidate neighbours).

    Inference goes through :class:`.fast.FastInference` (the same function as the reference
    path of ``model.py`` with fewer operations: ``run(..., reference=True)`` takes the
    reference path; ``test_predictor_model`` checks that both agree). The fast path holds a
    snapshot of the model's weights taken here: build a new runner after changing them.
    """

    def __init__(self, model, agent_class: str):
        self.model = model.eval()
        self.cfg = model.cfg
        self.agent_class = agent_class
        self.fast = FastInference(self.model)

    @classmethod
    def from_file(cls, path: str | Path) -> "ModelRunner":
        model, _, agent_class, _ = load_checkpoint(_resolve(path))
        return cls(model, agent_class)

    @torch.inference_mode()
    def run(self, node_xy: np.ndarray, node_valid: np.ndarray, nb_xy: np.ndarray,
            nb_valid: np.ndarray, nb_class: np.ndarray, self_index: np.ndarray,
            modes: int, reference: bool = False) -> tuple[np.ndarray, ...]:
        """Targets (N, H, 2)/(N, H), candidates (C, H, 2)/(C, H)/(C,) shared by all targets;
        ``self_index[i]`` = the candidate that is target ``i`` (or -1).

        Returns world-frame ``xy`` (N, T, 2) and ``sigma`` (N, T) of the most likely trajectory,
        ``mode_xy`` (N, M, T, 2), ``mode_sigma`` (N, M, T), ``mode_prob`` (N, M) with mode 0 the
        most likely z.
        """
        args = self.inputs(node_xy, node_valid, nb_xy, nb_valid, nb_class, self_index)
        m = self.model
        if reference:
            inp = m.prepare(*args)
            x = m.encode(inp)
            log_pz = torch.log_softmax(m.p_z(x), -1)
            mu, sig, lp = m.top_modes(x, log_pz, inp.v_now, modes)
            ml, ml_sig = m.combine_modes(mu, sig, lp)
            out = (m.to_world(inp, ml), ml_sig, m.to_world(inp, mu), sig,
                   torch.softmax(lp, -1))
            out = tuple(o.double().numpy() for o in out)
        else:
            out = tuple(o.astype(np.float64) for o in self.fast.run(*args, modes))
        return self.blend(out, node_xy, node_valid)

    def blend(self, out: tuple, node_xy: np.ndarray, node_valid: np.ndarray) -> tuple:
        """:meth:`run`'s outputs with the model's fitted constant-velocity blend applied to the
        most likely trajectory (unchanged where the checkpoint has none)."""
        if self.model.cv_blend is None:
            return out
        xy = self.model.cv_blend.apply(*(np.asarray(o, np.float64) for o in out), node_xy,
                                       self.cfg.dt, node_valid)
        return (xy,) + tuple(out[1:])

    @staticmethod
    def inputs(node_xy: np.ndarray, node_valid: np.ndarray, nb_xy: np.ndarray,
               nb_valid: np.ndarray, nb_class: np.ndarray, self_index: np.ndarray) -> tuple:
        """numpy arrays of :meth:`run` -> the tensors of ``prepare`` (with the neighbour mask)."""
        n, c = node_xy.shape[0], nb_xy.shape[0]
        if c == 0:  # one invalid dummy neighbour keeps the shapes non-empty
            nb_xy = np.zeros((1,) + nb_xy.shape[1:])
            nb_valid = np.zeros((1,) + nb_valid.shape[1:], bool)
            nb_class = np.zeros(1, np.int64)
            c = 1
        mask = np.ones((n, c), bool)
        rows = np.flatnonzero(self_index >= 0)
        mask[rows, self_index[rows]] = False  # an agent is not its own neighbour
        return (torch.from_numpy(node_xy).float(), torch.from_numpy(node_valid),
                torch.from_numpy(nb_xy).float(), torch.from_numpy(nb_valid),
                torch.from_numpy(nb_class.astype(np.int64)), torch.from_numpy(mask))


def _run_joint(jobs: list, precision: str = "fp32") -> list[tuple[np.ndarray, ...]]:
    """Fast inference of several (runner, prepare-args, modes) jobs, with the decoders of the
    models that can share them (same :func:`.fast.joint_key`) run as one batched pass
    (:func:`.fast.decode_joint`: stacked weights, one ``baddbmm`` per step for all models).
    Returns :meth:`ModelRunner.run`'s outputs per job (float32 arrays on the joint path: the
    caller copies them into float64 arrays)."""
    states, results = [], [None] * len(jobs)
    prepared = []
    for j, (runner, args, modes) in enumerate(jobs):
        fi = runner.fast
        if fi.cfg.component_estimate != "mode":
            results[j] = fi.run(*args, modes)
            continue
        prepared.append((j, fi.prepare(*args)))
    xs = encode_joint([(jobs[j][0].fast, inp) for j, inp in prepared])
    for (j, inp), x in zip(prepared, xs):
        runner, _, modes = jobs[j]
        fi = runner.fast
        log_pz = torch.log_softmax(runner.model.p_z(x), -1)
        top, a = fi.decoder_start(x, log_pz, modes)
        b, k = x.shape[0], top.indices.shape[1]
        states.append((j, fi, inp, top, (fi, a, top.indices, inp.v_now, b, k)))
    groups: dict[tuple, list] = {}
    for st in states:
        groups.setdefault(joint_key(st[1]), []).append(st)
    for group in groups.values():
        decoded = decode_joint([st[4] for st in group], precision)
        for (j, fi, inp, top, _), (mu, sig) in zip(group, decoded):
            results[j] = fi.finish(inp, mu, sig, top.values)
    return results


class GraphPredictor:
    """The learned predictor: a model per class, constant velocity where there is none.

    ``vehicle`` / ``pedestrian``: ``"default"`` (the weights named in ``config/predictor.yaml``
    ``inference``), a checkpoint path, a :class:`ModelRunner`, or None (constant velocity for
    that class). A missing or invalid file raises :class:`InputError`. Each model decodes its
    own ``inference_modes``; ``mode_*`` have the largest count, a model with fewer repeats its
    last mode at probability 0.
    """

    name = "graph"

    def __init__(self, vehicle: ModelRunner | str | Path | None = "default",
                 pedestrian: ModelRunner | str | Path | None = "default",
                 config: PredictorConfig | None = None, reference: bool = False):
        self.reference = reference  # True: the reference (slow) inference path, for checks
        self.config = config or load_predictor_config()
        inf = self.config.inference
        self.runners: dict[int, ModelRunner] = {}
        for cls_id, spec, default in ((VEHICLE, vehicle, inf.vehicle_weights),
                                      (PEDESTRIAN, pedestrian, inf.pedestrian_weights)):
            if spec is None:
                continue
            runner = spec if isinstance(spec, ModelRunner) else ModelRunner.from_file(
                default if str(spec) == "default" else spec)
            self.runners[cls_id] = runner
        horizons = {r.cfg.horizon for r in self.runners.values()}
        if len(horizons) > 1:
            raise InputError(f"vehicle and pedestrian models predict different horizons "
                             f"{sorted(horizons)}")
        self.horizon = horizons.pop() if horizons else self.config.baseline.horizon
        self.modes = max([r.cfg.inference_modes for r in self.runners.values()] or [1])

        self.fallback = ConstantVelocityPredictor(replace(self.config.baseline,
                                                          horizon=self.horizon))

        # decoder precision of the fast path (``inference.decoder_precision``; auto: bf16 where
        # the CPU multiplies bf16 natively)
        self.precision = resolve_precision(inf.decoder_precision)

    @staticmethod
    def _fit_history(xy: np.ndarray, valid: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
        """Take the last ``h`` steps, or pad older steps as unobserved."""
        have = xy.shape[1]
        if have >= h:
            return xy[:, have - h:], valid[:, have - h:]
        pad = h - have
        return (np.concatenate([np.zeros((xy.shape[0], pad, 2)), xy], 1),
                np.concatenate([np.zeros((xy.shape[0], pad), bool), valid], 1))

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        h = histories.check()
        n, t_len, m_modes = len(h), self.horizon, self.modes
        if n == 0:
            return PredictedTrajectories.empty(t_len, h.dt)
        fb = self.fallback.predict(h)
        xy, sigma = fb.xy.copy(), fb.sigma.copy()
        mode_xy = np.repeat(xy[:, None], m_modes, 1)
        mode_sigma = np.repeat(sigma[:, None], m_modes, 1)
        mode_prob = np.zeros((n, m_modes))
        mode_prob[:, 0] = 1.0
        # Contiguous recent part only (an agent that vanished and came back has a gap).
        valid = np.cumprod(h.valid[:, ::-1], axis=1)[:, ::-1].astype(bool)
        n_valid = valid.sum(1)
        jobs, targets = [], []
        for cls_id, runner in self.runners.items():
            cfg = runner.cfg
            if abs(cfg.dt - h.dt) > 1e-6:
                raise InputError(f"AgentHistories.dt = {h.dt} but the {runner.agent_class} "
                                 f"model expects {cfg.dt}")
            tgt = np.flatnonzero((h.agent_class == cls_id) &
                                 (n_valid >= self.config.inference.min_history))
            if tgt.size == 0:
                continue
            nb_ids = [CLASS_BY_NAME[c] for c in cfg.neighbour_classes]
            is_nb = np.zeros(256, bool)  # class ids are uint8: a lookup instead of np.isin
            is_nb[nb_ids] = True
            cand = np.flatnonzero(is_nb[h.agent_class])
            hx, hv = self._fit_history(h.xy, valid, cfg.history)
            pos = np.full(n, -1, np.int64)
            pos[cand] = np.arange(cand.size)
            # each model decodes its own inference_modes (what its evaluation measured)
            call = (hx[tgt], hv[tgt], hx[cand], hv[cand], h.agent_class[cand], pos[tgt],
                    min(cfg.inference_modes, m_modes))
            jobs.append((runner, call))
            targets.append(tgt)
        if self.reference:
            results = [runner.run(*call, reference=True) for runner, call in jobs]
        else:
            with torch.inference_mode():
                results = _run_joint([(runner, runner.inputs(*call[:6]), call[6])
                                      for runner, call in jobs], self.precision)
        if not self.reference:  # (the reference path's run() blends)
            results = [runner.blend(r, call[0], call[1])
                       for (runner, call), r in zip(jobs, results)]
        for tgt, (mlxy, mlsig, mxy, msig, mprob) in zip(targets, results):
            k = mxy.shape[1]
            xy[tgt], sigma[tgt] = mlxy, mlsig
            mode_xy[tgt, :k], mode_sigma[tgt, :k] = mxy, msig
            mode_prob[tgt] = 0.0
            mode_prob[tgt, :k] = mprob
            if k < m_modes:  # a model with fewer modes: repeat its last one at probability 0
                mode_xy[tgt, k:] = mxy[:, -1:]
                mode_sigma[tgt, k:] = msig[:, -1:]
        return PredictedTrajectories(h.ids.copy(), h.agent_class.copy(), xy, sigma, h.dt,
                                     mode_xy, mode_sigma, mode_prob)
