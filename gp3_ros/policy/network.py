"""The GP3Net AV network: state encoder (BEV CNN + O_m MLP -> FC 512 -> FC 256), Beta policy
head and value head, trained end to end (paper, "State Encoder" and "Policy Network" tables).

Input: ``bev`` uint8 (B, H, W, C), the network layout (scaled to [0, 1] here), and
``measurements`` float32 (B, 5) = [throttle, brake, steer, vx, vy] (velocities divided by
``speed_scale``; the previous action zeroed unless ``previous_action_input``). The CNN runs in
``channels_last`` (3x faster on these CPUs' oneDNN) and, in training updates, under bf16 autocast
where the CPU has it natively: the heads and the distribution stay fp32.

The layout and why: :mod:`gp3_ros.policy.layout`.
"""

from __future__ import annotations

import contextlib

import torch
from torch import nn

from gp3_ros.core.cpu import bf16_native
from gp3_ros.core.errors import InputError
from gp3_ros.policy.config import PolicyConfig
from gp3_ros.policy.distribution import BetaActions
from gp3_ros.policy.layout import network_layout  # noqa: F401  (re-exported: the one conversion)

N_MEASUREMENTS = 5
N_ACTIONS = 2


class StateEncoder(nn.Module):
    """O = [O_c; O_p; O_f] (CNN) and O_m (MLP), concatenated, FC -> FC = the 256-wide state."""

    def __init__(self, cfg: PolicyConfig, in_channels: int, height: int, width: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for out, k, s in zip(cfg.conv_channels, cfg.conv_kernels, cfg.conv_strides):
            layers += [nn.Conv2d(c, out, k, stride=s), nn.ReLU(inplace=True)]
            c = out
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            self.n_flatten = int(self.cnn(torch.zeros(1, in_channels, height, width)).shape[1])
        mlp: list[nn.Module] = []
        d = N_MEASUREMENTS
        for h in cfg.measurement_hidden:
            mlp += [nn.Linear(d, h), nn.ReLU(inplace=True)]
            d = h
        self.measurement_mlp = nn.Sequential(*mlp)
        self.fuse = nn.Sequential(nn.Linear(self.n_flatten + d, cfg.state_hidden),
                                  nn.ReLU(inplace=True),
                                  nn.Linear(cfg.state_hidden, cfg.state_dim), nn.ReLU(inplace=True))
        a = 1.0 if cfg.previous_action_input else 0.0  # 0: the previous action is not seen
        self.register_buffer("measurement_scale", torch.tensor(
            [a, a, a, 1.0 / cfg.speed_scale, 1.0 / cfg.speed_scale]), persistent=False)

    def forward(self, bev: torch.Tensor, measurements: torch.Tensor) -> torch.Tensor:
        x = self.cnn(bev)
        m = self.measurement_mlp(measurements.float() * self.measurement_scale)
        return self.fuse(torch.cat([x.float(), m], dim=1))


class GP3NetPolicy(nn.Module):
    """State encoder + Beta policy head (alpha, beta for [acc, steer]) + value head."""

    def __init__(self, cfg: PolicyConfig, in_channels: int, height: int, width: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.input_shape = (int(in_channels), int(height), int(width))
        self.encoder = StateEncoder(cfg, in_channels, height, width)
        self.policy_fc = nn.Sequential(nn.Linear(cfg.state_dim, cfg.policy_hidden),
                                       nn.ReLU(inplace=True))
        self.alpha_head = nn.Linear(cfg.policy_hidden, N_ACTIONS)
        self.beta_head = nn.Linear(cfg.policy_hidden, N_ACTIONS)
        self.value_head = nn.Sequential(nn.Linear(cfg.state_dim, cfg.value_hidden),
                                        nn.ReLU(inplace=True), nn.Linear(cfg.value_hidden, 1))
        if cfg.channels_last:
            self.encoder.cnn.to(memory_format=torch.channels_last)
        self._scratch: torch.Tensor | None = None  # the float input, reused across batches

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        return {**state, "_scratch": None}  # a copy (deepcopy, pickle) starts without it

    # ------------------------------------------------------------------ core
    def prepare(self, bev: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, C) -> float (B, C, H, W) in [0, 1], in the CNN's memory format.

        From (B, H, W, C) storage the permuted view already has channels_last strides, so the
        float copy is a straight elementwise pass. It goes into a buffer kept between calls: a
        fresh 800 MB tensor per 256-batch costs its page faults every minibatch. (Autograd
        refuses a backward through a buffer overwritten since: misuse fails loudly.)"""
        c, h, w = self.input_shape
        if bev.dim() != 4 or tuple(bev.shape[1:]) != (h, w, c) or bev.dtype != torch.uint8:
            raise InputError(f"policy input bev has shape {tuple(bev.shape)} {bev.dtype}, "
                             f"expected (B, {h}, {w}, {c}) uint8 (the network layout)")
        x = bev.permute(0, 3, 1, 2)
        if not self.cfg.channels_last:
            return x.float().mul_(1.0 / 255.0).contiguous()
        n = x.shape[0]
        s = self._scratch
        if s is None or s.shape[0] < n or s.device != x.device:
            s = torch.empty((n, h, w, c), dtype=torch.float32, device=x.device)
            self._scratch = s
        out = s[:n].permute(0, 3, 1, 2)
        out.copy_(x)
        return out.mul_(1.0 / 255.0)

    def _autocast(self, enabled: bool):
        # bf16 only where the hardware multiplies it natively (AMX / AVX-512 bf16 CPUs, CUDA GPUs
        # from Ampere on): emulated on a CPU it is 8x slower than fp32 (gp3_ros.core.cpu)
        dev = self.alpha_head.weight.device.type
        if not (enabled and self.cfg.bf16_autocast):
            return contextlib.nullcontext()
        if dev == "cpu" and bf16_native():
            return torch.autocast("cpu", dtype=torch.bfloat16)
        if dev == "cuda" and torch.cuda.is_bf16_supported():  # Ampere and later
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def forward(self, bev: torch.Tensor, measurements: torch.Tensor, autocast: bool = False
                ) -> tuple[BetaActions, torch.Tensor]:
        """(action distribution, value (B,)). ``autocast``: bf16 CNN (training batches)."""
        return self.heads(self.features(bev, measurements, autocast))

    def features(self, bev: torch.Tensor, measurements: torch.Tensor, autocast: bool = False
                 ) -> torch.Tensor:
        """The state encoder's output (B, state_dim): what the heads read. With a frozen
        encoder it is computed once, at collection, and the update trains only the heads."""
        x = self.prepare(bev)
        with self._autocast(autocast):
            feat = self.encoder.cnn(x)
        m = self.encoder.measurement_mlp(measurements.float() * self.encoder.measurement_scale)
        return self.encoder.fuse(torch.cat([feat.float(), m], dim=1))

    def heads(self, state: torch.Tensor) -> tuple[BetaActions, torch.Tensor]:
        """(action distribution, value (B,)) from the encoder's state vector."""
        h = self.policy_fc(state)
        c = self.cfg
        lo, hi = c.min_concentration + 1e-3, c.max_concentration
        alpha = (nn.functional.softplus(self.alpha_head(h)) + lo).clamp(max=hi)
        beta = (nn.functional.softplus(self.beta_head(h)) + lo).clamp(max=hi)
        value = self.value_head(state).squeeze(-1) * c.value_scale  # in reward units
        return BetaActions(alpha, beta), value

    @torch.no_grad()
    def act(self, bev: torch.Tensor, measurements: torch.Tensor, deterministic: bool = False
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(action (B, 2), log-prob (B,), value (B,)) for a batch of observations."""
        dist, value = self(bev, measurements)
        action = dist.mode() if deterministic else dist.sample()
        return action, dist.log_prob(action), value
