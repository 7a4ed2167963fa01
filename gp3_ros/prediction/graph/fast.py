"""Fast inference for :class:`GraphTrajectron`: the same function, fewer and cheaper operations.

Inference on one core is dominated by the decoder LSTM (compute-bound matrix products) and by
per-operation overhead. This path rewrites the inference computation, not the weights: it
takes a snapshot of the model's weights at construction, rearranged, and the tests
(``test_predictor_model``, ``test_predictor_shipped``) check that it matches the reference path
of ``model.py`` to 1e-5.

- Decoder: the input ``[x ; z]`` is the same at every step and ``z`` is one-hot, so the LSTM's
  input projection (and the ``h0`` / ``c0`` layers) is ``W_x x + W_z[:, z] + b``: one matrix
  product per agent (not per agent, mode and step: the ``nn.LSTM`` call recomputed it at all 7
  steps, a third of the decoder's arithmetic) plus a gathered row per mode. The gate rows are
  reordered to (i, f, o, g): one sigmoid and one tanh over contiguous blocks.
- Decoder of both models in one batched pass (:func:`decode_joint`): their rows padded to the
  larger count and stacked on a leading model axis, so each step is one ``baddbmm`` over the
  stacked ``W_hh`` and one set of in-place element-wise cell operations for all rows, and the
  output head one ``baddbmm``.
- The output head computes only what the point estimate needs (component logits, velocity
  means, log stds; not the correlation, which the isotropic sigma does not use), with the
  output scalings folded into its weights at construction; the heaviest component is the
  ``argmax`` of the logits (that of ``log_softmax``); means and variances are integrated in
  place and the last velocity's share added after taking the heaviest component.
- The most likely trajectory and the modes go to the world frame in one ``bmm``
  (:meth:`FastInference.finish`); node and candidate states come from one call that writes
  into one output and skips the back-fill when every step is observed (:func:`_states`).
- Encoders: the node and edge LSTMs run as one block-diagonal ``nn.LSTM`` (one call; the zero
  blocks add exact zeros).
- Scene graph: the modulating filter is a lookup table over the 2^H edge patterns, built once
  from :func:`.scene_graph.modulating_filter` itself; node and candidate states come from one
  ``backward_states`` call; frame changes and neighbour sums are ``bmm`` instead of ``einsum``.
- Large temporaries are per-thread scratch buffers reused across calls (fresh ones cost page
  faults on every call).

Training, evaluation (samples, NLL) and ``component_estimate: mean`` use the reference code.
"""

from __future__ import annotations

import math
import threading

import torch

from gp3_ros.core.cpu import bf16_native
from gp3_ros.prediction.graph import native
from gp3_ros.prediction.graph.model import GraphInputs, backward_states, heading_frame
from gp3_ros.prediction.graph.scene_graph import modulating_filter

LUT_MAX_HISTORY = 12  # the filter lookup table has 2^H rows; longer histories use the loop
_BUFFERS = threading.local()  # per-thread scratch tensors, reused across calls


def _scratch(name: str, shape: tuple[int, ...], dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """A reused scratch tensor (contents undefined). Fresh large allocations cost page faults
    on every call (measured: a third of the decoder's element-wise time); internal temporaries
    only, never returned to the caller. Kept apart by inference mode: a tensor made under
    ``torch.inference_mode()`` cannot be written outside it."""
    cache = getattr(_BUFFERS, "cache", None)
    if cache is None:
        cache = _BUFFERS.cache = {}
    key = (name, torch.is_inference_mode_enabled())
    t = cache.get(key)
    n = math.prod(shape)
    if t is None or t.numel() < n or t.dtype != dtype:
        t = cache[key] = torch.empty(n, dtype=dtype)
    return t[:n].view(shape)


def _states(xy: torch.Tensor, valid: torch.Tensor, dt: float) -> torch.Tensor:
    """:func:`.model.backward_states` of (N, H, 2) histories with the same arithmetic in fewer
    operations: written into one output (no zero tensors and ``cat``); when every step is
    observed the back-fill and the validity factors (exact ones) are skipped."""
    n, h = xy.shape[0], xy.shape[1]
    out = torch.empty(n, h, 6)
    p, v, a = out[..., :2], out[..., 2:4], out[..., 4:]
    v[:, 0] = 0.0
    a[:, :2] = 0.0
    if bool(valid.all()):
        p.copy_(xy)
        torch.sub(xy[:, 1:], xy[:, :-1], out=v[:, 1:]).div_(dt)
        torch.sub(v[:, 2:], v[:, 1:-1], out=a[:, 2:]).div_(dt)
        return out
    return backward_states(xy, valid, dt)


class FastInference:
    """Precomputed weight views of one model and its fast inference path (no gradients)."""

    def __init__(self, model):
        cfg = model.cfg
        self.model = model
        self.cfg = cfg
        xd, hid, kk = model.x_dim, cfg.decoder_hidden, cfg.gmm_components
        with torch.no_grad():
            # gate rows reordered from PyTorch's (i, f, g, o) to (i, f, o, g): one sigmoid over
            # the first three blocks, one tanh over the last
            order = torch.cat([torch.arange(0, 2 * hid), torch.arange(3 * hid, 4 * hid),
                               torch.arange(2 * hid, 3 * hid)])
            w_ih = model.decoder.weight_ih_l0.detach()[order]
            w_hh = model.decoder.weight_hh_l0.detach()[order]
            b = (model.decoder.bias_ih_l0 + model.decoder.bias_hh_l0).detach()[order]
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
            if cfg.cv_component:  # component 0's velocity residual is fixed at 0
                for col in (kk, 2 * kk):
                    self.head_w_t[:, col] = 0.0
                    self.head_b[col] = 0.0
        self.hid = hid
        self.encoder = _merged_encoder(model)
        with torch.no_grad():  # the merged encoder's weights for the explicit recurrence of
            # encode_joint: gates reordered to (i, f, o, g), transposed, biases summed
            eh = self.encoder.hidden_size
            eo = torch.cat([torch.arange(0, 2 * eh), torch.arange(3 * eh, 4 * eh),
                            torch.arange(2 * eh, 3 * eh)])
            self.enc_w_ih_t = self.encoder.weight_ih_l0.detach()[eo].t().contiguous()
            self.enc_w_hh_t = self.encoder.weight_hh_l0.detach()[eo].t().contiguous()
            self.enc_b = (self.encoder.bias_ih_l0 + self.encoder.bias_hh_l0).detach()[eo]
        # neighbour class id -> edge type (n_types = "not a neighbour"), as class_to_type
        self.type_lut = model.class_to_type(torch.arange(256))  # class ids are uint8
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
            st_all = _states(torch.cat([node_xy, nb_xy]), torch.cat([node_valid, nb_valid]), dt)
            lib = native.library()
            if lib is not None and self.filter_lut is not None and h == cfg.history:
                # everything else in one native pass (frames, edges, filter, sums)
                types = self.type_lut.index_select(0, nb_class.reshape(-1).long())
                rot, node_in, edges, edge_any, v_now = native.scene_inputs(
                    lib, st_all, node_valid.contiguous(), nb_valid.contiguous(),
                    None if nb_mask is None else nb_mask.contiguous(), types,
                    self.filter_lut, self.scale, cfg.edge_radius, cfg.heading_normalise,
                    cfg.heading_min_speed, dt, m.n_types)
                return GraphInputs(node_xy[:, -1], rot, node_in, edges, edge_any, v_now)
            st, nb_st = st_all[:b], st_all[b:]
        else:
            st = backward_states(node_xy, node_valid, dt)
            nb_st = backward_states(nb_xy, nb_valid, dt)
        origin = node_xy[:, -1]
        v_last = st[:, -1, 2:4]
        rot = heading_frame(cfg, node_xy, node_valid, v_last)
        c, s = rot[:, 0, 0], rot[:, 1, 0]
        scale = self.scale
        o6 = torch.cat([origin, torch.zeros(b, 4)], -1)[:, None]  # (B, 1, 6)

        def to_local(state: torch.Tensor, weight: torch.Tensor | None) -> torch.Tensor:
            # (B, ..., 6) world -> local: positions relative to the origin (a sum of ``weight``
            # states by weight x origin), row vectors times ``rot`` (= rotation by its
            # transpose), scaled
            shape = state.shape
            x = state.reshape(b, -1, 6)
            x = x - (o6 if weight is None else weight.reshape(b, -1, 1) * o6)
            x = torch.bmm(x.reshape(b, -1, 2), rot)
            return x.reshape(shape) / scale

        node_local = to_local(st, None)
        node_in = torch.cat([node_local, node_valid.float()[..., None]], -1)
        types = self.type_lut.index_select(0, nb_class.reshape(-1).long()).reshape(nb_class.shape)
        if shared:
            d = nb_xy[None] - node_xy[:, None]
            valid_b = nb_valid[None] & node_valid[:, None]
            if nb_mask is not None:
                valid_b = valid_b & nb_mask[..., None]
        else:
            d = nb_xy - node_xy[:, None]
            valid_b = nb_valid & node_valid[:, None]
        d = d * d  # dx^2 + dy^2 as one add: bit-identical to the reference's sum(-1), faster
        edge = ((d[..., 0] + d[..., 1]) <= cfg.edge_radius * cfg.edge_radius) & valid_b
        w = self._filter(edge)  # (B, K, H)
        n_types = m.n_types
        onehot = torch.nn.functional.one_hot(types.clamp(0, n_types), n_types + 1)[..., :n_types]
        onehot = onehot.to(w.dtype)
        if shared:  # per step h: (B*E, K) weights @ (K, D) neighbour states
            wt = w.permute(2, 0, 1)[:, :, None, :] * onehot.t()[None, None]  # (H, B, E, K)
            sums_w = torch.bmm(wt.reshape(h, b * n_types, -1), nb_st.transpose(0, 1))
            sums_w = sums_w.reshape(h, b, n_types, -1).permute(1, 2, 0, 3)  # (B, E, H, D)
            wsum = wt.sum(-1).permute(1, 2, 0)  # (B, E, H)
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

    # ------------------------------------------------------------------------ encoder
    def encode(self, inp: GraphInputs) -> torch.Tensor:
        """Same result as :meth:`GraphTrajectron.encode`: :func:`encode_joint` of this model."""
        return encode_joint([(self, inp)])[0]

    def encode_reference(self, inp: GraphInputs) -> torch.Tensor:
        """:meth:`encode` through the merged ``nn.LSTM`` (oneDNN): what :func:`encode_joint`'s
        explicit recurrence is checked against."""
        m = self.model
        b, h = inp.node.shape[0], inp.node.shape[1]
        e = inp.edges.permute(0, 2, 1, 3).reshape(b, h, -1)
        _, (hn, _) = self.encoder(torch.cat([inp.node, e], -1))
        hn = hn[-1]
        nh = self.cfg.node_hidden
        return m.with_edge_influence(hn[:, :nh], hn[:, nh:].reshape(b, m.n_types, -1),
                                     inp.edge_any)

    # ------------------------------------------------------------------------ decoder
    def decoder_start(self, x: torch.Tensor, log_pz: torch.Tensor, modes: int):
        """The ``modes`` most likely z (``topk``) and the decoder's per-target constant
        ``a = x W_x + b`` (B, 6h): input gates, h0 and c0 of a row (target, mode) are ``a`` plus
        the mode's one-hot z's column of ``w_z`` (:func:`decode_joint` adds them into its
        buffers)."""
        k = min(modes, self.cfg.latent_values)
        top = log_pz.topk(k, -1)
        return top, torch.addmm(self.b_all, x, self.w_x)

    def top_modes(self, x: torch.Tensor, log_pz: torch.Tensor, v_now: torch.Tensor,
                  modes: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Same contract and result as :meth:`GraphTrajectron.top_modes`."""
        if self.cfg.component_estimate != "mode":
            return self.model.top_modes(x, log_pz, v_now, modes)
        top, a = self.decoder_start(x, log_pz, modes)
        b, k = x.shape[0], top.indices.shape[1]
        mu, sig = decode_joint([(self, a, top.indices, v_now, b, k)])[0]
        return mu, sig, top.values

    def finish(self, inp: GraphInputs, mu: torch.Tensor, sig: torch.Tensor,
               log_p: torch.Tensor) -> tuple:
        """:meth:`GraphTrajectron.combine_modes` and the world frame of the most likely
        trajectory and of the modes in one pass: ``(ml_xy, ml_sigma, mode_xy, mode_sigma,
        mode_prob)`` as float32 numpy arrays (one rotation ``bmm`` for both, p(z|x)
        renormalised once)."""
        b, k, t_len, _ = mu.shape
        lib = native.library()
        if lib is not None:  # the same in one native pass
            return native.finish(lib, mu.contiguous(), sig.contiguous(), log_p.contiguous(),
                                 inp.origin.contiguous(), inp.rot.contiguous(),
                                 self.cfg.latent_estimate == "expected")
        prob = torch.softmax(log_p, -1)
        if self.cfg.latent_estimate == "most_likely" or k == 1:
            mean, ml_sig = mu[:, 0], sig[:, 0]
        else:
            w = prob[..., None]  # (B, M, 1)
            mean = (w[..., None] * mu).sum(1)
            spread = ((mu - mean[:, None]) ** 2).sum(-1) / 2
            ml_sig = torch.sqrt((w * (sig ** 2 + spread)).sum(1))
        local = torch.cat([mean[:, None], mu], 1).reshape(b, (k + 1) * t_len, 2)
        world = torch.baddbmm(inp.origin[:, None], local, inp.rot.transpose(1, 2))
        world = world.reshape(b, k + 1, t_len, 2).numpy()
        return world[:, 0], ml_sig.numpy(), world[:, 1:], sig.numpy(), prob.numpy()

    def run(self, node_xy: torch.Tensor, node_valid: torch.Tensor, nb_xy: torch.Tensor,
            nb_valid: torch.Tensor, nb_class: torch.Tensor, nb_mask: torch.Tensor | None,
            modes: int) -> tuple[torch.Tensor, ...]:
        """Local-frame inputs to world-frame outputs: ``(ml_xy, ml_sigma, mode_xy, mode_sigma,
        mode_prob)`` as :meth:`ModelRunner.run` (float32 numpy arrays)."""
        m = self.model
        inp = self.prepare(node_xy, node_valid, nb_xy, nb_valid, nb_class, nb_mask)
        x = self.encode(inp)
        log_pz = torch.log_softmax(m.p_z(x), -1)
        mu, sig, lp = self.top_modes(x, log_pz, inp.v_now, modes)
        return self.finish(inp, mu, sig, lp)


def _merged_encoder(model) -> torch.nn.LSTM:
    """One LSTM equal to the node LSTM and the edge LSTM (shared by the ``n_types`` edge
    sequences) side by side: input ``[node ; edge_0 ; ... ]``, hidden ``[node ; edge_0 ; ...]``,
    block-diagonal weights, PyTorch's gate order (i, f, g, o) per block."""
    cfg = model.cfg
    nh, eh, e = cfg.node_hidden, cfg.edge_hidden, model.n_types
    ni, ei = model.node_lstm.input_size, model.edge_lstm.input_size
    hid, inp = nh + e * eh, ni + e * ei
    lstm = torch.nn.LSTM(inp, hid, batch_first=True)
    w_ih = torch.zeros(4 * hid, inp)
    w_hh = torch.zeros(4 * hid, hid)
    b_ih = torch.zeros(4 * hid)
    b_hh = torch.zeros(4 * hid)
    nl, el = model.node_lstm, model.edge_lstm
    with torch.no_grad():
        for q in range(4):
            r = q * hid
            w_ih[r:r + nh, :ni] = nl.weight_ih_l0[q * nh:(q + 1) * nh]
            w_hh[r:r + nh, :nh] = nl.weight_hh_l0[q * nh:(q + 1) * nh]
            b_ih[r:r + nh] = nl.bias_ih_l0[q * nh:(q + 1) * nh]
            b_hh[r:r + nh] = nl.bias_hh_l0[q * nh:(q + 1) * nh]
            for t in range(e):
                r0, c0, h0 = r + nh + t * eh, ni + t * ei, nh + t * eh
                w_ih[r0:r0 + eh, c0:c0 + ei] = el.weight_ih_l0[q * eh:(q + 1) * eh]
                w_hh[r0:r0 + eh, h0:h0 + eh] = el.weight_hh_l0[q * eh:(q + 1) * eh]
                b_ih[r0:r0 + eh] = el.bias_ih_l0[q * eh:(q + 1) * eh]
                b_hh[r0:r0 + eh] = el.bias_hh_l0[q * eh:(q + 1) * eh]
        lstm.weight_ih_l0.copy_(w_ih)
        lstm.weight_hh_l0.copy_(w_hh)
        lstm.bias_ih_l0.copy_(b_ih)
        lstm.bias_hh_l0.copy_(b_hh)
    for prm in lstm.parameters():
        prm.requires_grad_(False)
    return lstm.eval()


def encoder_key(fi: FastInference) -> tuple:
    """Models whose encoders can run as one stacked recurrence (:func:`encode_joint`) share
    this key: same merged encoder sizes and history length."""
    return (tuple(fi.enc_w_ih_t.shape), fi.cfg.history)


_STACKED_ENC: dict = {}  # id tuple of FastInference objects -> their stacked encoder weights


def _stacked_encoder(fis: list) -> tuple:
    key = tuple(id(f) for f in fis)
    hit = _STACKED_ENC.get(key)
    if hit is None or any(a is not b for a, b in zip(hit[0], fis)):
        hit = (list(fis), torch.stack([f.enc_w_ih_t for f in fis]),
               torch.stack([f.enc_w_hh_t for f in fis]),
               torch.stack([f.enc_b for f in fis])[:, None])
        if len(_STACKED_ENC) > 16:
            _STACKED_ENC.clear()
        _STACKED_ENC[key] = hit
    return hit


def encode_joint(items: list) -> list[torch.Tensor]:
    """The encoders (node and edge LSTMs as the merged block-diagonal LSTM, then the edge
    influence) of several models, ``items`` = ``(FastInference, GraphInputs)``; returns each
    model's x = [node encoding ; edge influence] (as :meth:`GraphTrajectron.encode`).

    Models with the same :func:`encoder_key` run as one explicit recurrence, rows padded to
    the largest batch and stacked on a leading model axis: the input projection of all steps
    as one ``baddbmm``, then per step one ``baddbmm`` with the recurrent weights and the
    native fused cell (:mod:`.native`). Measured 3-4 % faster per prediction than oneDNN's
    LSTM (one call per model) on the bench scene, the same function to float32 rounding
    (``test_predictor_fastpath``). Without the native library each model's merged ``nn.LSTM``
    runs instead (:meth:`FastInference.encode_reference`)."""
    lib = native.library()
    if lib is None:  # without the native cell oneDNN's LSTM is faster (one call per model)
        return [fi.encode_reference(inp) for fi, inp in items]
    out: list = [None] * len(items)
    groups: dict[tuple, list] = {}
    for j, (fi, inp) in enumerate(items):
        groups.setdefault(encoder_key(fi), []).append(j)
    for js in groups.values():
        fis = [items[j][0] for j in js]
        _, w_ih, w_hh, bias = _stacked_encoder(fis)
        g_n = len(js)
        n_in, g4 = w_ih.shape[1], w_ih.shape[2]
        hid = g4 // 4
        t_len = fis[0].cfg.history
        bs = [items[j][1].node.shape[0] for j in js]
        n = max(bs)
        x = _scratch("e_x", (g_n, n, t_len, n_in))
        for i, j in enumerate(js):
            inp = items[j][1]
            b, nd = bs[i], inp.node.shape[2]
            x[i, :b, :, :nd] = inp.node
            x[i, :b, :, nd:] = inp.edges.permute(0, 2, 1, 3).reshape(b, t_len, -1)
            x[i, b:] = 0.0
        proj = torch.baddbmm(bias, x.view(g_n, n * t_len, n_in), w_ih,
                             out=_scratch("e_proj", (g_n, n * t_len, g4)))
        proj = proj.view(g_n, n, t_len, g4)
        g = _scratch("e_gates", (g_n, n, g4))
        c = _scratch("e_c", (g_n, n, hid))
        h = _scratch("e_h", (g_n, n, hid))
        c.zero_()
        for step in range(t_len):
            if step == 0:  # h = 0: the gates are the input projection
                g.copy_(proj[:, :, 0])
            else:
                torch.baddbmm(proj[:, :, step], h, w_hh, out=g)
            native.lstm_cell(lib, g.view(g_n * n, g4), c.view(g_n * n, hid),
                             h.view(g_n * n, hid))
        for i, j in enumerate(js):
            fi, inp = items[j]
            m = fi.model
            b, nh = bs[i], fi.cfg.node_hidden
            hn = h[i, :b]
            out[j] = m.with_edge_influence(hn[:, :nh], hn[:, nh:].reshape(b, m.n_types, -1),
                                           inp.edge_any)
    return out


def joint_key(fi: FastInference) -> tuple:
    """Models whose decoders can run as one batched pass (:func:`decode_joint`) share this key:
    same decoder size, horizon, components, dt, log-std clamps and the ``mode`` estimate."""
    c = fi.cfg
    return (fi.hid, c.horizon, c.gmm_components, c.dt, c.log_sigma_min, c.log_sigma_max,
            c.component_estimate)


_STACKED: dict = {}  # id tuple of FastInference objects -> their stacked decoder weights


def _stacked(fis: list) -> tuple:
    """The decoders' recurrent and head weights stacked on a leading model axis (built once per
    set of models; the FastInference objects are kept alive by the cache entry)."""
    key = tuple(id(f) for f in fis)
    hit = _STACKED.get(key)
    if hit is None or any(a is not b for a, b in zip(hit[0], fis)):
        kk = fis[0].cfg.gmm_components
        ws, bs = [], []
        for f in fis:  # head with the output scalings folded in: [logit, v - v_now, log std]
            w, b = f.head_w_t.clone(), f.head_b.clone()
            w[:, kk:3 * kk] *= f.cfg.vel_scale
            b[kk:3 * kk] *= f.cfg.vel_scale
            b[3 * kk:] += f.log_sig0
            ws.append(w)
            bs.append(b)
        hit = (list(fis),
               torch.stack([f.w_hh_t for f in fis]),  # (G, h, 4h)
               torch.stack(ws),  # (G, h, 5K)
               torch.stack(bs)[:, None],  # (G, 1, 5K)
               torch.arange(1, fis[0].cfg.horizon + 1, dtype=torch.float32)[:, None])
        if len(_STACKED) > 16:
            _STACKED.clear()
        _STACKED[key] = hit
    return hit


def _torch_cell(g: torch.Tensor, c: torch.Tensor, hid: int, h_out: torch.Tensor) -> None:
    """The LSTM cell by PyTorch's in-place element-wise operations (gates (i, f, o, g) in
    ``g``, overwritten; ``c`` updated; h written to ``h_out``): the fallback of the native
    cell."""
    g[..., :3 * hid].sigmoid_()
    g[..., 3 * hid:].tanh_()
    c.mul_(g[..., hid:2 * hid]).addcmul_(g[..., :hid], g[..., 3 * hid:])
    tc = _scratch("j_tanh_c", tuple(c.shape))
    torch.tanh(c, out=tc)
    torch.mul(g[..., 2 * hid:3 * hid], tc, out=h_out)


_STACKED_BF16: dict = {}  # id of a stacked fp32 W_hh -> (it, its bfloat16 copy)


def _stacked_bf16(w_hh: torch.Tensor) -> torch.Tensor:
    """The bfloat16 copy of the stacked recurrent weights (made once per stack)."""
    hit = _STACKED_BF16.get(id(w_hh))
    if hit is None or hit[0] is not w_hh:
        if len(_STACKED_BF16) > 16:
            _STACKED_BF16.clear()
        hit = _STACKED_BF16[id(w_hh)] = (w_hh, w_hh.to(torch.bfloat16).contiguous())
    return hit[1]


def bf16_supported() -> bool:
    """True where bfloat16 matrix products run natively (AMX or AVX-512 bf16) in oneDNN: what
    ``decoder_precision: auto`` picks bf16 on. Elsewhere bf16 would be emulated (slower)."""
    return bf16_native()


def resolve_precision(name: str) -> str:
    """``auto`` -> ``bf16`` where :func:`bf16_supported`, else ``fp32``."""
    if name == "auto":
        return "bf16" if bf16_supported() else "fp32"
    return name


def _torch_start(fi: FastInference, a: torch.Tensor, idx: torch.Tensor, v_now: torch.Tensor,
                 k: int, gin: torch.Tensor, h: torch.Tensor, c: torch.Tensor,
                 v0: torch.Tensor) -> None:
    """The decoder start by PyTorch operations (the fallback of ``native.dec_start``): rows
    (target, mode) of ``gin`` / ``h`` / ``c`` / ``v0`` from ``a`` and the z columns."""
    hid = fi.hid
    b = a.shape[0]
    r = b * k
    zcols = fi.w_z.index_select(0, idx.reshape(-1)).reshape(b, k, 6 * hid)
    pre = (a[:, None] + zcols).reshape(r, 6 * hid)
    gin[:r] = pre[:, :4 * hid]
    torch.tanh(pre[:, 4 * hid:5 * hid], out=h[:r])
    c[:r] = pre[:, 5 * hid:]
    v0[:r] = v_now[:, None].expand(b, k, 2).reshape(r, 2)
    gin[r:] = 0.0
    h[r:] = 0.0
    c[r:] = 0.0
    v0[r:] = 0.0


def _torch_head_post(p: torch.Tensor, v0: torch.Tensor, kk: int, cfg, steps: torch.Tensor,
                     mu_out: torch.Tensor, sig_out: torch.Tensor) -> None:
    """The ``mode`` point estimate from the output head by PyTorch operations (the fallback
    of ``native.head_post``): ``p`` (rows, T, 5K) is modified."""
    rows, t_len = p.shape[0], p.shape[1]
    p = p.view(rows, t_len, 5, kk)
    comp = p[:, :, 0].argmax(-1)  # (rows, T) heaviest component per step
    # velocity residuals (scaled) and variances exp(2 log std), integrated over time in place;
    # the last velocity's share, (t + 1) v_now, is added after taking the heaviest component
    q = p[:, :, 1:]
    q[:, :, 2:].clamp_(cfg.log_sigma_min, cfg.log_sigma_max).mul_(2.0).exp_()
    for step in range(1, t_len):  # cumsum over time (faster than torch.cumsum here)
        q[:, step] += q[:, step - 1]
    sel = torch.gather(q, 3, comp[..., None, None].expand(rows, t_len, 4, 1))[..., 0]
    torch.addcmul(sel[..., :2], steps, v0[:, None], out=mu_out).mul_(cfg.dt)
    tr = (sel[..., 2] + sel[..., 3]) * (cfg.dt * cfg.dt)
    torch.sqrt((tr / 2).clamp(min=0), out=sig_out)


def decode_joint(items: list, precision: str = "fp32") -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Decoder start, recurrence, output head and integration of several models in one
    batched pass: ``items`` = ``(FastInference, a (B, 6h), top z indices (B, k), v_now (B, 2),
    B, k)`` (``a`` from :meth:`FastInference.decoder_start`) with the same :func:`joint_key`.
    The models' rows (target, mode) are padded to the largest ``n = B k`` and stacked on a
    leading model axis, so every step is one ``baddbmm`` over the stacked ``W_hh`` and one set
    of element-wise cell operations, and the head one ``baddbmm`` (padded rows start from zero
    gates and state and stay finite; they are dropped). Returns per item the local mu
    (B, k, T, 2) and sigma (B, k, T) of the ``mode`` point estimate (as
    :meth:`GraphTrajectron.point_estimate` of the integrated mixture).

    The decoder start (``a`` plus the z columns into the stacked buffers), the LSTM cell and
    the point estimate from the head are the native fused functions (:mod:`.native`) where
    they could be built, PyTorch's operations otherwise (the same function to float32
    rounding). ``precision="bf16"``: the recurrent product ``h W_hh`` in bfloat16 (h and
    ``W_hh`` rounded to bf16, the product rounded to bf16, then added to the float32 input
    gates; cell, head, mixture and integration in float32): a few 1e-3 relative error in the
    gates, measured not to change the benchmark ADE / FDE (docs/predictor.md "Speed"). (The
    head's product in bf16 as well was measured: 2 % faster, errors up to 2.7 cm from flipped
    component choices.)
    """
    fis = [it[0] for it in items]
    f0 = fis[0]
    cfg = f0.cfg
    hid, t_len, kk = f0.hid, cfg.horizon, cfg.gmm_components
    _, w_hh, head_w, head_b, steps = _stacked(fis)
    g_n = len(items)
    rows = [it[4] * it[5] for it in items]
    n = max(rows)
    gin = _scratch("j_gin", (g_n, n, 4 * hid))
    h = _scratch("j_h0", (g_n, n, hid))
    c = _scratch("j_c", (g_n, n, hid))
    v0 = _scratch("j_v0", (g_n, n, 2))
    lib = native.library()
    for i, (fi, a, idx, v_now, b, k) in enumerate(items):
        if lib is not None:
            native.dec_start(lib, a.contiguous(), fi.w_z, idx.contiguous(),
                             v_now.contiguous(), k, gin[i], h[i], c[i], v0[i])
        else:
            _torch_start(fi, a, idx, v_now, k, gin[i], h[i], c[i], v0[i])
    outs = _scratch("j_outputs", (g_n, n, t_len, hid))
    rows_all = g_n * n
    outs2 = outs.view(rows_all, t_len * hid)
    if precision == "bf16":  # recurrent product in bfloat16 (AMX / AVX-512 bf16)
        w_hh_b = _stacked_bf16(w_hh)
        h_b = _scratch("j_h_bf16", (g_n, n, hid), torch.bfloat16)
        h_b.copy_(h)
        g_b = _scratch("j_gates_bf16", (g_n, n, 4 * hid), torch.bfloat16)
        g = None if lib is not None else _scratch("j_gates", (g_n, n, 4 * hid))
        for step in range(t_len):
            torch.bmm(h_b, w_hh_b, out=g_b)
            if lib is not None:
                native.lstm_cell(lib, gin.view(rows_all, 4 * hid), c.view(rows_all, hid),
                                 outs2[:, step * hid:(step + 1) * hid],
                                 h_b.view(rows_all, hid), g_b.view(rows_all, 4 * hid))
            else:
                torch.add(gin, g_b, out=g)
                _torch_cell(g, c, hid, outs[:, :, step])
                h_b.copy_(outs[:, :, step])
    else:
        g = _scratch("j_gates", (g_n, n, 4 * hid))
        for step in range(t_len):
            torch.baddbmm(gin, h, w_hh, out=g)
            if lib is not None:
                native.lstm_cell(lib, g.view(rows_all, 4 * hid), c.view(rows_all, hid),
                                 outs2[:, step * hid:(step + 1) * hid])
            else:
                _torch_cell(g, c, hid, outs[:, :, step])
            h = outs[:, :, step]
    mu_all = torch.empty(g_n, n, t_len, 2)
    sig_all = torch.empty(g_n, n, t_len)
    v0f = v0.view(rows_all, 2)
    if lib is not None:  # the head's product; its bias is added in the native pass
        p = torch.bmm(outs.view(g_n, n * t_len, hid), head_w,
                      out=_scratch("j_head", (g_n, n * t_len, 5 * kk)))
        for i in range(g_n):
            native.head_post(lib, p[i].view(n, t_len, 5 * kk), v0[i], kk, cfg.log_sigma_min,
                             cfg.log_sigma_max, cfg.dt, mu_all[i], sig_all[i], head_b[i, 0])
    else:
        p = torch.baddbmm(head_b, outs.view(g_n, n * t_len, hid), head_w,
                          out=_scratch("j_head", (g_n, n * t_len, 5 * kk)))
        p = p.view(rows_all, t_len, 5 * kk)
        _torch_head_post(p, v0f, kk, cfg, steps, mu_all.view(rows_all, t_len, 2),
                         sig_all.view(rows_all, t_len))
    res = []
    for i, (_, _, _, _, b, k) in enumerate(items):
        r = rows[i]
        res.append((mu_all[i, :r].reshape(b, k, t_len, 2), sig_all[i, :r].reshape(b, k, t_len)))
    return res
