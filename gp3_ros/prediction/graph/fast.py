"""Fast inference for :class:`GraphTrajectron`: the same function, fewer and cheaper operations.

Inference on one core is dominated by the decoder LSTM and by per-operation overhead, so this
path rewrites the inference computation (not the weights: it reads them from the model, and
``test_predictor_model`` checks that it matches the reference path of ``model.py`` to 1e-5):

- Decoder input ``[x ; z]`` is the same at every step and ``z`` is one-hot, so the input
  projection of the LSTM (and of the ``h0``/``c0`` layers) is ``W_x x + W_z[:, z] + b``: one
  matrix product per agent (not per agent, mode and step) plus a gathered column per mode.
  The recurrence is then one ``addmm`` of ``h W_hh^T`` per step, with all four gates through a
  single sigmoid (``tanh(u) = 2 sigmoid(2u) - 1``: the cell-gate rows are pre-scaled by 2).
- The output head only computes what the point estimate needs (component logits, velocity
  means and log stds; not the correlation, which the isotropic sigma does not use) and the
  heaviest component is taken on the logits (``argmax`` of ``log_softmax`` is that of the
  logits).
- The modulating filter of the scene graph is a lookup table over the 2^H edge patterns, built
  once from :func:`.scene_graph.modulating_filter` itself; node and candidate states come from one
  ``backward_states`` call; frame changes are written out instead of ``einsum``.

Training, evaluation (samples, NLL) and ``component_estimate: mean`` use the reference code.
"""

from __future__ import annotations

import math

import torch

from gp3_ros.prediction.graph.model import GraphInputs, backward_states
from gp3_ros.prediction.graph.scene_graph import modulating_filter

LUT_MAX_HISTORY = 12  # the filter lookup table has 2^H rows; longer histories use the loop


class FastInference:
    """Precomputed weight views of one model and its fast inference path (no gradients)."""

    def __init__(self, model):
        cfg = model.cfg
        self.model = model
        self.cfg = cfg
        xd, hid, kk = model.x_dim, cfg.decoder_hidden, cfg.gmm_components
        with torch.no_grad():
            w_ih = model.decoder.weight_ih_l0.detach().clone()
            w_hh = model.decoder.weight_hh_l0.detach().clone()
            b = (model.decoder.bias_ih_l0 + model.decoder.bias_hh_l0).detach().clone()
            # cell-gate rows (PyTorch order i, f, g, o) x2: tanh(u) = 2 sigmoid(2u) - 1
            g_rows = slice(2 * hid, 3 * hid)
            w_ih[g_rows] *= 2.0
            w_hh[g_rows] *= 2.0
            b[g_rows] *= 2.0
            wh0, wc0 = model.dec_h0.weight.detach(), model.dec_c0.weight.detach()
            w_all = torch.cat([w_ih, wh0, wc0], 0)  # (4h + 2h, xd + Z)
            self.w_x = w_all[:, :xd].t().contiguous()  # (xd, 6h)
            self.w_z = w_all[:, xd:].t().contiguous()  # (Z, 6h): the one-hot z's columns
            self.b_all = torch.cat([b, model.dec_h0.bias.detach(), model.dec_c0.bias.detach()])
            self.w_hh_t = w_hh.t().contiguous()  # (h, 4h)
            # head rows regrouped as [logit (K), mu_x, mu_y, log_sigma_x, log_sigma_y]
            hw = model.head.weight.detach().reshape(kk, 6, hid)
            hb = model.head.bias.detach().reshape(kk, 6)
            self.head_w_t = hw[:, :5].permute(1, 0, 2).reshape(5 * kk, hid).t().contiguous()
            self.head_b = hb[:, :5].t().reshape(5 * kk).contiguous()
        self.hid = hid
        self.scale = torch.tensor([cfg.pos_scale] * 2 + [cfg.vel_scale] * 2
                                  + [cfg.acc_scale] * 2)
        self.log_sig0 = math.log(cfg.vel_scale * 0.3)
        self.filter_lut = None
        if cfg.history <= LUT_MAX_HISTORY:
            h = cfg.history
            codes = torch.arange(2 ** h)
            bits = ((codes[:, None] >> torch.arange(h)) & 1).bool()  # (2^H, H)
            self.filter_lut = modulating_filter(bits, cfg.edge_addition_filter,
                                                cfg.edge_removal_filter)
            self.pow2 = (1 << torch.arange(h))

    # ------------------------------------------------------------------------ inputs
    def _filter(self, edge: torch.Tensor) -> torch.Tensor:
        if self.filter_lut is None or edge.shape[-1] != self.cfg.history:
            return modulating_filter(edge, self.cfg.edge_addition_filter,
                                     self.cfg.edge_removal_filter)
        code = (edge.long() * self.pow2).sum(-1)
        return self.filter_lut.index_select(0, code.reshape(-1)).reshape(edge.shape)

    def prepare(self, node_xy: torch.Tensor, node_valid: torch.Tensor, nb_xy: torch.Tensor,
                nb_valid: torch.Tensor, nb_class: torch.Tensor,
                nb_mask: torch.Tensor | None = None) -> GraphInputs:
        """Same contract and result as :meth:`GraphTrajectron.prepare`."""
        cfg, m = self.cfg, self.model
        dt = cfg.dt
        node_xy = node_xy.float()
        nb_xy = nb_xy.float()
        b, h = node_xy.shape[0], node_xy.shape[1]
        shared = nb_xy.dim() == 3
        if shared:  # one backward_states call for targets and candidates
            st_all = backward_states(torch.cat([node_xy, nb_xy]),
                                     torch.cat([node_valid, nb_valid]), dt)
            st, nb_st = st_all[:b], st_all[b:]
        else:
            st = backward_states(node_xy, node_valid, dt)
            nb_st = backward_states(nb_xy, nb_valid, dt)
        origin = node_xy[:, -1]
        v_last = st[:, -1, 2:4]
        if cfg.heading_normalise:
            n_valid = node_valid.sum(-1).clamp(min=1)
            first = (h - n_valid).clamp(min=0)
            disp = origin - node_xy[torch.arange(b), first]
            speed = v_last.norm(dim=-1, keepdim=True)
            dnorm = disp.norm(dim=-1, keepdim=True)
            use_v = speed >= cfg.heading_min_speed
            use_d = ~use_v & (dnorm >= cfg.heading_min_speed * dt)
            x_axis = torch.zeros_like(disp)
            x_axis[:, 0] = 1.0
            hvec = torch.where(use_v, v_last, torch.where(use_d, disp, x_axis))
            hvec = hvec / hvec.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        else:
            hvec = torch.zeros_like(origin)
            hvec[:, 0] = 1.0
        c, s = hvec[:, 0], hvec[:, 1]
        rot = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)
        scale = self.scale

        def to_local(state: torch.Tensor, weight: torch.Tensor | None) -> torch.Tensor:
            # (B, ..., 6) world -> local (rotation by the transpose of ``rot``), scaled
            shape = state.shape
            x = state.reshape(b, -1, 3, 2)
            o = origin[:, None]
            if weight is not None:
                o = weight.reshape(b, -1, 1) * o
            x = torch.cat([x[:, :, :1] - o[:, :, None], x[:, :, 1:]], 2)
            cb, sb = c[:, None, None], s[:, None, None]
            px, py = x[..., 0], x[..., 1]
            x = torch.stack([cb * px + sb * py, cb * py - sb * px], -1)
            return x.reshape(shape) / scale

        node_local = to_local(st, None)
        node_in = torch.cat([node_local, node_valid.float()[..., None]], -1)
        if shared:
            d2 = ((nb_xy[None] - node_xy[:, None]) ** 2).sum(-1)
            valid_b = nb_valid[None] & node_valid[:, None]
            if nb_mask is not None:
                valid_b = valid_b & nb_mask[..., None]
            types = m.class_to_type(nb_class)
        else:
            d2 = ((nb_xy - node_xy[:, None]) ** 2).sum(-1)
            valid_b = nb_valid & node_valid[:, None]
            types = m.class_to_type(nb_class)
        edge = (d2 <= cfg.edge_radius * cfg.edge_radius) & valid_b
        w = self._filter(edge)  # (B, K, H)
        n_types = m.n_types
        onehot = torch.nn.functional.one_hot(types.clamp(0, n_types), n_types + 1)[..., :n_types]
        onehot = onehot.to(w.dtype)
        if shared:
            wt = torch.einsum("bkh,ke->behk", w, onehot)
            sums_w = torch.einsum("behk,khd->behd", wt, nb_st)
        else:
            wt = torch.einsum("bkh,bke->behk", w, onehot)
            sums_w = torch.einsum("behk,bkhd->behd", wt, nb_st)
        wsum = wt.sum(-1)
        sums = to_local(sums_w, wsum)
        edge_any = (wsum.sum(-1) > 0).float()
        node_rep = node_local[:, None].expand(-1, n_types, -1, -1)
        edges = torch.cat([node_rep, sums], -1)
        v_now = torch.stack([c * v_last[:, 0] + s * v_last[:, 1],
                             c * v_last[:, 1] - s * v_last[:, 0]], -1)
        return GraphInputs(origin, rot, node_in, edges, edge_any, v_now)

    # ------------------------------------------------------------------------ decoder
    def top_modes(self, x: torch.Tensor, log_pz: torch.Tensor, v_now: torch.Tensor,
                  modes: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Same contract and result as :meth:`GraphTrajectron.top_modes`."""
        cfg = self.cfg
        if cfg.component_estimate != "mode":
            return self.model.top_modes(x, log_pz, v_now, modes)
        k = min(modes, cfg.latent_values)
        top = log_pz.topk(k, -1)
        b, hid, t_len, kk = x.shape[0], self.hid, cfg.horizon, cfg.gmm_components
        bm = b * k
        a = torch.addmm(self.b_all, x, self.w_x)  # (B, 6h)
        zcols = self.w_z.index_select(0, top.indices.reshape(-1)).reshape(b, k, 6 * hid)
        pre = (a[:, None] + zcols).reshape(bm, 6 * hid)
        gin = pre[:, :4 * hid]
        h = torch.tanh(pre[:, 4 * hid:5 * hid])
        c = pre[:, 5 * hid:]
        outs = torch.empty(t_len, bm, hid)  # time-major: each step's output is contiguous
        for step in range(t_len):
            g = torch.addmm(gin, h, self.w_hh_t).sigmoid_()
            i, f, gg, o = g[:, :hid], g[:, hid:2 * hid], g[:, 2 * hid:3 * hid], g[:, 3 * hid:]
            c = torch.addcmul(f * c, i, gg.mul_(2.0).sub_(1.0))
            h = torch.mul(o, torch.tanh(c), out=outs[step])
        p = torch.addmm(self.head_b, outs.reshape(t_len * bm, hid), self.head_w_t)
        p = p.reshape(t_len, bm, 5, kk)
        comp = p[:, :, 0].argmax(-1)  # (T, BM) heaviest component per step
        v0 = v_now[:, None].expand(b, k, 2).reshape(bm, 2)
        mu_v = v0[None, :, :, None] + cfg.vel_scale * p[:, :, 1:3]  # (T, BM, 2, K)
        sig = torch.exp((p[:, :, 3:5] + self.log_sig0).clamp(cfg.log_sigma_min,
                                                              cfg.log_sigma_max))
        # integrate per component (positions, variances), then take the heaviest one
        both = torch.cumsum(torch.cat([mu_v, sig * sig], 2), dim=0)  # (T, BM, 4, K)
        sel = torch.gather(both, 3, comp[:, :, None, None].expand(t_len, bm, 4, 1))[..., 0]
        sel = sel.permute(1, 0, 2).reshape(b, k, t_len, 4)
        mu = sel[..., :2] * cfg.dt
        tr = (sel[..., 2] + sel[..., 3]) * (cfg.dt * cfg.dt)
        return mu, torch.sqrt((tr / 2).clamp(min=0)), top.values

    def run(self, node_xy: torch.Tensor, node_valid: torch.Tensor, nb_xy: torch.Tensor,
            nb_valid: torch.Tensor, nb_class: torch.Tensor, nb_mask: torch.Tensor | None,
            modes: int) -> tuple[torch.Tensor, ...]:
        """Local-frame inputs to world-frame outputs: ``(ml_xy, ml_sigma, mode_xy, mode_sigma,
        mode_prob)`` as :meth:`ModelRunner.run` (torch tensors)."""
        m = self.model
        inp = self.prepare(node_xy, node_valid, nb_xy, nb_valid, nb_class, nb_mask)
        x = m.encode(inp)
        log_pz = torch.log_softmax(m.p_z(x), -1)
        mu, sig, lp = self.top_modes(x, log_pz, inp.v_now, modes)
        ml, ml_sig = m.combine_modes(mu, sig, lp)
        return (m.to_world(inp, ml), ml_sig, m.to_world(inp, mu), sig, torch.softmax(lp, -1))
