"""The network: a Trajectron-style CVAE over a dynamic spatio-temporal graph (GP3Net's module).

Per target agent ``i`` (batched over targets and, through them, over scenes):

- Frame: inputs are expressed relative to the agent's current position and, by default, rotated
  so that its current heading is +x (``heading_normalise``); outputs are rotated back.
- Node state ``x_t = [p, v, a]``: positions, velocities and accelerations from BACKWARD
  differences of the observed positions only (central differences leak the future), plus an
  "observed" flag for agents with a short history (their early steps are back-filled).
- Node history encoder: LSTM(``node_hidden``) over the 8 states.
- Edge encoder (paper Eq. edge_encoder): per edge type (neighbour class), LSTM(``edge_hidden``)
  over ``[x_i ; sum_j M_ij x_j]`` where ``M`` is the modulating filter of the scene graph
  (:mod:`.scene_graph`). Edge influence: with one edge type a learned gate, with several an
  additive attention over the edge encodings with the node encoding as the query.
- ``x = [node encoding ; edge influence]``; ``p(z|x)`` and, in training only, ``q(z|x,y)`` with the
  future encoder (bi-LSTM(``future_hidden``) over the future [p, v]) are categorical over
  ``latent_values`` values through one FC layer of ``pz_hidden``.
- Decoder: LSTM(``decoder_hidden``) fed ``[x ; z]`` at each of the ``horizon`` steps, whose
  outputs are the parameters of a GMM of ``gmm_components`` 2-D Gaussians (weights, means, stds,
  correlation) over the future VELOCITY at that step. Means are residuals of the last observed
  velocity (so the untrained model already is constant velocity); with ``cv_component`` the
  residual of component 0 is fixed at 0 (a constant-velocity component whose weight and spread
  are learned, initially the heaviest: a learned blend with the constant-velocity prior).
- Positions by single-integrator integration ``p_{t+1} = p_t + v_t dt``, done per component with
  the covariance carried along (``Sigma_{t+1} = Sigma_t + dt^2 Sigma_v``): the position
  distribution at each step is again a GMM, used for the loss, the NLL and the uncertainty.

Feeding ``[x ; z]`` (not the previous sample) to the decoder is a deliberate simplification of
Trajectron: every mode decodes in one batched pass and the integrated mixture is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from gp3_ros.prediction.graph.config import CLASS_BY_NAME, ModelConfig
from gp3_ros.prediction.graph.scene_graph import (edges_within_radius, modulating_filter,
                                                  neighbour_sums)

STATE_DIM = 6  # p, v, a (2-D each)
CV_COMPONENT_LOGIT0 = 3.0  # initial logit of the constant-velocity component (``cv_component``)
LOG2PI = math.log(2.0 * math.pi)


@dataclass
class GraphInputs:
    """Model inputs of B targets, in each target's local frame."""

    origin: torch.Tensor  # (B, 2) world position of the target now
    rot: torch.Tensor  # (B, 2, 2) local -> world rotation (columns: heading, left)
    node: torch.Tensor  # (B, H, 7) scaled node states + observed flag
    edges: torch.Tensor  # (B, E, H, 12) scaled [x_i ; sum_j M x_j] per edge type
    edge_any: torch.Tensor  # (B, E) 1 where the type has any edge weight in the window
    v_now: torch.Tensor  # (B, 2) last observed velocity, local frame (m/s)


@dataclass
class VelocityGMM:
    """Per (target, latent sample, step, component) Gaussian over velocity, local frame."""

    log_pi: torch.Tensor  # (B, S, T, K)
    mu: torch.Tensor  # (B, S, T, K, 2) m/s
    log_sigma: torch.Tensor  # (B, S, T, K, 2)
    corr: torch.Tensor  # (B, S, T, K)


@dataclass
class PositionGMM:
    """The integrated distribution: per step a GMM over position, local frame (m)."""

    log_pi: torch.Tensor  # (B, S, T, K)
    mu: torch.Tensor  # (B, S, T, K, 2)
    cov: torch.Tensor  # (B, S, T, K, 3): var_x, var_y, cov_xy


def backward_states(xy: torch.Tensor, valid: torch.Tensor, dt: float) -> torch.Tensor:
    """(…, H, 6) [p, v, a] by backward differences; invalid leading steps back-filled.

    ``valid`` must be the contiguous recent part (as TrackHistory gives). Velocity needs two
    observed points, acceleration three; where they are missing the value is 0.
    """
    h = xy.shape[-2]
    vf = valid.to(xy.dtype)
    n_valid = valid.sum(-1).clamp(min=1)
    first = (h - n_valid).clamp(0, h - 1)
    first_xy = torch.gather(xy, -2, first[..., None, None].expand(*first.shape, 1, 2))
    xy = torch.where(valid[..., None], xy, first_xy)
    v = torch.zeros_like(xy)
    ok1 = (vf[..., 1:] * vf[..., :-1])[..., None]
    v[..., 1:, :] = (xy[..., 1:, :] - xy[..., :-1, :]) / dt * ok1
    a = torch.zeros_like(xy)
    ok2 = vf[..., 2:] * vf[..., 1:-1] * vf[..., :-2]
    a[..., 2:, :] = (v[..., 2:, :] - v[..., 1:-1, :]) / dt * ok2[..., None]
    return torch.cat([xy, v, a], -1)


def heading_frame(cfg: ModelConfig, node_xy: torch.Tensor, node_valid: torch.Tensor,
                  v_last: torch.Tensor) -> torch.Tensor:
    """(B, 2, 2) rotation local -> world of each target's frame.

    With ``heading_normalise`` +x is the agent's heading: its last velocity, or its displacement
    over the observed history when slow, or the world's x axis when it stands still.
    """
    b = node_xy.shape[0]
    origin = node_xy[:, -1]
    if cfg.heading_normalise:
        n_valid = node_valid.sum(-1).clamp(min=1)
        first = (node_xy.shape[1] - n_valid).clamp(min=0)
        disp = origin - node_xy[torch.arange(b), first]
        speed = v_last.norm(dim=-1, keepdim=True)
        dnorm = disp.norm(dim=-1, keepdim=True)
        use_v = speed >= cfg.heading_min_speed
        use_d = ~use_v & (dnorm >= cfg.heading_min_speed * cfg.dt)
        x_axis = torch.zeros_like(disp)
        x_axis[:, 0] = 1.0
        hvec = torch.where(use_v, v_last, torch.where(use_d, disp, x_axis))
        hvec = hvec / hvec.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    else:
        hvec = torch.zeros_like(origin)
        hvec[:, 0] = 1.0
    c, s = hvec[:, 0], hvec[:, 1]
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def gaussian2d_logpdf(d: torch.Tensor, var_x: torch.Tensor, var_y: torch.Tensor,
                      cov_xy: torch.Tensor) -> torch.Tensor:
    """log N(d; 0, [[var_x, cov], [cov, var_y]]) for offsets ``d`` (..., 2)."""
    det = (var_x * var_y - cov_xy ** 2).clamp(min=1e-12)
    maha = (var_y * d[..., 0] ** 2 - 2 * cov_xy * d[..., 0] * d[..., 1]
            + var_x * d[..., 1] ** 2) / det
    return -LOG2PI - 0.5 * torch.log(det) - 0.5 * maha


class GraphTrajectron(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.n_types = len(cfg.neighbour_classes)
        self.type_of_class = {CLASS_BY_NAME[c]: i for i, c in enumerate(cfg.neighbour_classes)}
        self.node_lstm = nn.LSTM(STATE_DIM + 1, cfg.node_hidden, batch_first=True)
        self.edge_lstm = nn.LSTM(2 * STATE_DIM, cfg.edge_hidden, batch_first=True)
        self.att_q = nn.Linear(cfg.node_hidden, cfg.attention_hidden)
        self.att_k = nn.Linear(cfg.edge_hidden, cfg.attention_hidden, bias=False)
        self.att_v = nn.Linear(cfg.attention_hidden, 1)
        x_dim = cfg.node_hidden + cfg.edge_hidden
        self.x_dim = x_dim
        self.future_lstm = nn.LSTM(4, cfg.future_hidden, batch_first=True, bidirectional=True)
        z = cfg.latent_values
        self.p_z = nn.Sequential(nn.Linear(x_dim, cfg.pz_hidden), nn.ReLU(),
                                 nn.Linear(cfg.pz_hidden, z))
        self.q_z = nn.Sequential(nn.Linear(x_dim + 2 * cfg.future_hidden, cfg.pz_hidden),
                                 nn.ReLU(), nn.Linear(cfg.pz_hidden, z))
        self.dec_h0 = nn.Linear(x_dim + z, cfg.decoder_hidden)
        self.dec_c0 = nn.Linear(x_dim + z, cfg.decoder_hidden)
        self.decoder = nn.LSTM(x_dim + z, cfg.decoder_hidden, batch_first=True)
        self.head = nn.Linear(cfg.decoder_hidden, cfg.gmm_components * 6)
        with torch.no_grad():  # start near constant velocity with moderate spread
            self.head.weight.mul_(0.1)
            self.head.bias.zero_()
            if cfg.cv_component:  # the constant-velocity component starts as the heaviest
                self.head.bias[0] = CV_COMPONENT_LOGIT0
        # (K, 1): 0 for the constant-velocity component (its residual is not used), else 1
        mask = torch.ones(cfg.gmm_components, 1)
        if cfg.cv_component:
            mask[0] = 0.0
        self.register_buffer("mu_mask", mask, persistent=False)
        # the checkpoint's fitted blend with constant velocity (:mod:`.cv_blend`), or None: set
        # by ``load_checkpoint``, applied to the most likely trajectory by every inference path
        self.cv_blend = None

    # ------------------------------------------------------------------------ inputs
    def class_to_type(self, cls: torch.Tensor) -> torch.Tensor:
        """Neighbour class (uint8/long) -> edge type index, ``n_types`` for "not a neighbour"."""
        out = torch.full(cls.shape, self.n_types, dtype=torch.long, device=cls.device)
        for c, t in self.type_of_class.items():
            out[cls.long() == c] = t
        return out

    def prepare(self, node_xy: torch.Tensor, node_valid: torch.Tensor, nb_xy: torch.Tensor,
                nb_valid: torch.Tensor, nb_class: torch.Tensor,
                nb_mask: torch.Tensor | None = None) -> GraphInputs:
        """Build the local-frame inputs from world-frame histories.

        ``node_xy`` (B, H, 2), ``node_valid`` (B, H) (contiguous recent part, last step True).
        Neighbours per target: ``nb_xy`` (B, K, H, 2), ``nb_valid`` (B, K, H), ``nb_class``
        (B, K); or shared by all targets (a whole scene, as in inference): ``nb_xy`` (K, H, 2),
        ``nb_valid`` (K, H), ``nb_class`` (K,) and ``nb_mask`` (B, K) False where candidate k
        is not a neighbour of target b (itself).
        """
        cfg = self.cfg
        dt = cfg.dt
        node_xy = node_xy.float()
        nb_xy = nb_xy.float()
        b = node_xy.shape[0]
        origin = node_xy[:, -1]
        st = backward_states(node_xy, node_valid, dt)  # world frame (B, H, 6)
        v_last = st[:, -1, 2:4]
        rot = heading_frame(cfg, node_xy, node_valid, v_last)  # local -> world
        rt = rot.transpose(1, 2)  # world -> local
        scale = torch.tensor([cfg.pos_scale] * 2 + [cfg.vel_scale] * 2 + [cfg.acc_scale] * 2,
                             device=node_xy.device)

        def to_local(state: torch.Tensor, weight: torch.Tensor | None) -> torch.Tensor:
            # state (B, ..., 6) world -> local; positions relative to the target now (a sum of
            # ``weight`` states is shifted by weight x origin: the transform is affine).
            shape = state.shape
            x = state.reshape(shape[0], -1, 3, 2)
            o = origin[:, None]
            if weight is not None:
                o = weight.reshape(shape[0], -1, 1) * o
            x = torch.cat([x[:, :, :1] - o[:, :, None], x[:, :, 1:]], 2)
            x = torch.einsum("bij,bnkj->bnki", rt, x)
            return x.reshape(shape) / scale

        node_local = to_local(st, None)
        node_in = torch.cat([node_local, node_valid.float()[..., None]], -1)
        shared = nb_xy.dim() == 3
        nb_st = backward_states(nb_xy, nb_valid, dt)  # (B, K, H, 6) or shared (K, H, 6)
        if shared:
            valid_b = nb_valid[None].expand(b, -1, -1)
            if nb_mask is not None:
                valid_b = valid_b & nb_mask[..., None]
            edge = edges_within_radius(node_xy, node_valid, nb_xy[None], valid_b,
                                       cfg.edge_radius)
            types = self.class_to_type(nb_class)[None].expand(b, -1)
        else:
            edge = edges_within_radius(node_xy, node_valid, nb_xy, nb_valid, cfg.edge_radius)
            types = self.class_to_type(nb_class)
        w = modulating_filter(edge, cfg.edge_addition_filter, cfg.edge_removal_filter)
        sums_w, wsum = neighbour_sums(nb_st, w, types, self.n_types)  # world frame
        sums = to_local(sums_w, wsum)  # per edge type, in the target's frame, scaled
        edge_any = (wsum.sum(-1) > 0).float()
        node_rep = node_local[:, None].expand(-1, self.n_types, -1, -1)
        edges = torch.cat([node_rep, sums], -1)
        v_now = torch.einsum("bij,bj->bi", rt, v_last)
        return GraphInputs(origin, rot, node_in, edges, edge_any, v_now)

    def local_future(self, inp: GraphInputs, fut_xy: torch.Tensor) -> torch.Tensor:
        """Future world positions (B, T, 2) -> local frame (B, T, 2)."""
        return torch.einsum("bji,btj->bti", inp.rot, fut_xy.float() - inp.origin[:, None])

    def to_world(self, inp: GraphInputs, local_xy: torch.Tensor) -> torch.Tensor:
        """Local positions (B, ..., 2) -> world."""
        b = local_xy.shape[0]
        flat = local_xy.reshape(b, -1, 2)
        w = torch.einsum("bij,bnj->bni", inp.rot, flat) + inp.origin[:, None]
        return w.reshape(local_xy.shape)

    # ------------------------------------------------------------------------ encoders
    def encode(self, inp: GraphInputs) -> torch.Tensor:
        """x = [node history encoding ; edge influence] (B, node_hidden + edge_hidden)."""
        b = inp.node.shape[0]
        _, (h_node, _) = self.node_lstm(inp.node)
        h_node = h_node[-1]
        e = inp.edges.reshape(b * self.n_types, inp.edges.shape[2], inp.edges.shape[3])
        _, (h_edge, _) = self.edge_lstm(e)
        h_edge = h_edge[-1].reshape(b, self.n_types, -1)
        return self.with_edge_influence(h_node, h_edge, inp.edge_any)

    def with_edge_influence(self, h_node: torch.Tensor, h_edge: torch.Tensor,
                            edge_any: torch.Tensor) -> torch.Tensor:
        """``[h_node ; influence]``: the edge encodings (B, E, D) of edge types with any edge,
        gated (one type) or attended over with the node encoding as the query (several)."""
        h_edge = h_edge * edge_any[..., None]
        score = self.att_v(torch.tanh(self.att_q(h_node)[:, None] + self.att_k(h_edge)))[..., 0]
        if self.n_types == 1:
            att = torch.sigmoid(score) * edge_any
        else:
            score = score.masked_fill(edge_any <= 0, -1e9)
            att = torch.softmax(score, -1) * edge_any
        influence = (att[..., None] * h_edge).sum(1)
        return torch.cat([h_node, influence], -1)

    def encode_future(self, inp: GraphInputs, fut_local: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        prev = torch.cat([torch.zeros_like(fut_local[:, :1]), fut_local[:, :-1]], 1)
        v = (fut_local - prev) / cfg.dt
        y = torch.cat([fut_local / cfg.pos_scale, v / cfg.vel_scale], -1)
        _, (h, _) = self.future_lstm(y)
        return torch.cat([h[0], h[1]], -1)

    # ------------------------------------------------------------------------ decoder
    def decode(self, x: torch.Tensor, z: torch.Tensor, v_now: torch.Tensor) -> VelocityGMM:
        """GMM over velocities for latent codes ``z`` (B, S, Z) (one-hot or relaxed)."""
        cfg = self.cfg
        b, s, _ = z.shape
        inp = torch.cat([x[:, None].expand(-1, s, -1), z], -1).reshape(b * s, -1)
        h0 = torch.tanh(self.dec_h0(inp))[None]
        c0 = self.dec_c0(inp)[None]
        seq = inp[:, None].expand(-1, cfg.horizon, -1)
        out, _ = self.decoder(seq, (h0.contiguous(), c0.contiguous()))
        p = self.head(out).reshape(b, s, cfg.horizon, cfg.gmm_components, 6)
        log_pi = torch.log_softmax(p[..., 0], -1)
        res = p[..., 1:3] * self.mu_mask if cfg.cv_component else p[..., 1:3]
        mu = v_now[:, None, None, None] + cfg.vel_scale * res
        log_sigma = (p[..., 3:5] + math.log(cfg.vel_scale * 0.3)).clamp(cfg.log_sigma_min,
                                                                        cfg.log_sigma_max)
        corr = 0.95 * torch.tanh(p[..., 5])
        return VelocityGMM(log_pi, mu, log_sigma, corr)

    def integrate(self, g: VelocityGMM) -> PositionGMM:
        """Single integrator per component: positions and covariances (local frame)."""
        dt = self.cfg.dt
        mu = torch.cumsum(g.mu, dim=2) * dt
        sig = torch.exp(g.log_sigma)
        var = sig ** 2
        cov_xy = g.corr * sig[..., 0] * sig[..., 1]
        cov = torch.cumsum(torch.cat([var, cov_xy[..., None]], -1), dim=2) * dt * dt
        return PositionGMM(g.log_pi, mu, cov)

    @staticmethod
    def log_prob(pg: PositionGMM, y: torch.Tensor) -> torch.Tensor:
        """(B, S, T) log p(y_t | x, z_s) of local future positions ``y`` (B, T, 2)."""
        d = y[:, None, :, None, :] - pg.mu
        lp = gaussian2d_logpdf(d, pg.cov[..., 0], pg.cov[..., 1], pg.cov[..., 2])
        return torch.logsumexp(pg.log_pi + lp, -1)

    # ------------------------------------------------------------------------ outputs
    def point_estimate(self, pg: PositionGMM) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, S, T, 2) positions and (B, S, T) isotropic std of each latent sample.

        ``mode``: per step the heaviest component (its integrated mean and covariance);
        ``mean``: the mixture mean and the mixture's total covariance.
        The isotropic std is sqrt of the mean eigenvalue of the covariance (trace / 2).
        """
        if self.cfg.component_estimate == "mode":
            k = pg.log_pi.argmax(-1, keepdim=True)  # (B, S, T, 1)
            mu = torch.gather(pg.mu, 3, k[..., None].expand(*k.shape, 2))[..., 0, :]
            cov = torch.gather(pg.cov, 3, k[..., None].expand(*k.shape, 3))[..., 0, :]
            tr = cov[..., 0] + cov[..., 1]
        else:
            pi = pg.log_pi.exp()[..., None]
            mu = (pi * pg.mu).sum(3)
            spread = ((pg.mu - mu[..., None, :]) ** 2).sum(-1)
            tr = (pi[..., 0] * (pg.cov[..., 0] + pg.cov[..., 1] + spread)).sum(3)
        return mu, torch.sqrt((tr / 2).clamp(min=0))

    def combine_modes(self, mu: torch.Tensor, sig: torch.Tensor,
                      log_p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Most likely trajectory (B, T, 2) and sigma (B, T) from the modes of the top z values.

        ``mu`` (B, M, T, 2), ``sig`` (B, M, T), ``log_p`` (B, M) sorted best first.
        ``most_likely``: mode 0. ``expected``: the renormalised p(z|x)-weighted average, with the
        mixture's total variance (per-mode variance plus the spread of the modes).
        """
        if self.cfg.latent_estimate == "most_likely" or mu.shape[1] == 1:
            return mu[:, 0], sig[:, 0]
        w = torch.softmax(log_p, -1)[..., None]  # (B, M, 1)
        mean = (w[..., None] * mu).sum(1)
        spread = ((mu - mean[:, None]) ** 2).sum(-1) / 2  # per-axis mean of the spread
        var = (w * (sig ** 2 + spread)).sum(1)
        return mean, torch.sqrt(var)

    def top_modes(self, x: torch.Tensor, log_pz: torch.Tensor, v_now: torch.Tensor,
                  modes: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Decode the ``modes`` most likely z: local mu (B, M, T, 2), sigma (B, M, T), log p."""
        k = min(modes, self.cfg.latent_values)
        top = log_pz.topk(k, -1)
        pg = self.integrate(self.decode(x, self.latent_onehot(top.indices), v_now))
        mu, sig = self.point_estimate(pg)
        return mu, sig, top.values

    def sample(self, g: VelocityGMM, generator: torch.Generator | None = None) -> torch.Tensor:
        """Sample velocities per step (component, then Gaussian) and integrate: (B, S, T, 2)."""
        b, s, t, k = g.log_pi.shape
        comp = torch.multinomial(g.log_pi.exp().reshape(-1, k), 1, generator=generator)
        comp = comp.reshape(b, s, t, 1)
        mu = torch.gather(g.mu, 3, comp[..., None].expand(b, s, t, 1, 2))[..., 0, :]
        ls = torch.gather(g.log_sigma, 3, comp[..., None].expand(b, s, t, 1, 2))[..., 0, :]
        rho = torch.gather(g.corr, 3, comp)[..., 0]
        e = torch.randn(b, s, t, 2, generator=generator)
        sig = ls.exp()
        vx = mu[..., 0] + sig[..., 0] * e[..., 0]
        vy = mu[..., 1] + sig[..., 1] * (rho * e[..., 0] + torch.sqrt(1 - rho ** 2) * e[..., 1])
        return torch.cumsum(torch.stack([vx, vy], -1), dim=2) * self.cfg.dt

    def latent_onehot(self, idx: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.one_hot(idx, self.cfg.latent_values).float()

    def all_latents(self, b: int) -> torch.Tensor:
        z = torch.eye(self.cfg.latent_values)
        return z[None].expand(b, -1, -1)

    # ------------------------------------------------------------------------ training loss
    def loss(self, inp: GraphInputs, fut_xy: torch.Tensor, kl_weight: float, kl_free: float,
             log_prob_max: float, temperature: float,
             l2_weight: float = 0.0) -> tuple[torch.Tensor, dict[str, float]]:
        """Negative ELBO: -E_q[log p(y|x,z)] + beta * max(KL(q||p), free nats).

        ``z`` is one straight-through Gumbel-softmax sample of q(z|x,y) per target, so that q
        gets gradients from the reconstruction; per-step log-likelihoods are clamped above at
        ``log_prob_max`` against variance collapse.
        """
        y = self.local_future(inp, fut_xy)
        x = self.encode(inp)
        hy = self.encode_future(inp, y)
        logits_q = self.q_z(torch.cat([x, hy], -1))
        logits_p = self.p_z(x)
        z = torch.nn.functional.gumbel_softmax(logits_q, tau=temperature, hard=True)
        g = self.decode(x, z[:, None], inp.v_now)
        pg = self.integrate(g)
        lp = self.log_prob(pg, y)[:, 0]  # (B, T)
        lp = lp.clamp(max=log_prob_max)
        recon = lp.sum(-1).mean()
        log_q = torch.log_softmax(logits_q, -1)
        log_p = torch.log_softmax(logits_p, -1)
        kl = (log_q.exp() * (log_q - log_p)).sum(-1).mean()
        kl_term = torch.clamp(kl, min=kl_free)
        loss = -recon + kl_weight * kl_term
        l2 = torch.zeros(())
        if l2_weight > 0:
            mean = (pg.log_pi.exp()[..., None] * pg.mu).sum(3)[:, 0]  # (B, T, 2)
            l2 = (mean - y).norm(dim=-1).sum(-1).mean()
            loss = loss + l2_weight * l2
        return loss, {"loss": loss.item(), "nll": -recon.item(), "kl": kl.item(),
                      "l2": l2.item()}
