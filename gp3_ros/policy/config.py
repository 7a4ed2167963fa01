"""The GP3Net policy network's sizes and settings (``config/policy.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gp3_ros.core.config import load_config, param
from gp3_ros.core.errors import ConfigError


@dataclass
class PolicyConfig:
    # State encoder: the paper's table (Roach's XtMaCNN layout): 6 convs, the O_m MLP, two FCs.
    conv_channels: list = param([8, 16, 32, 64, 128, 256], "output channels of the 6 BEV convs "
                                "(paper: 8, 16, 32, 64, 128, 256)")
    conv_kernels: list = param([5, 5, 5, 3, 3, 3], "kernel sizes of the 6 convs (paper)")
    conv_strides: list = param([2, 2, 2, 2, 2, 1], "strides of the 6 convs (the paper gives none: "
                               "Roach's)")
    measurement_hidden: list = param([256, 256], "the O_m MLP (paper: FC 256, FC 256)")
    state_hidden: int = param(512, "FC after concatenating the BEV and O_m codes (paper: 512)",
                              lo=8, hi=8192)
    state_dim: int = param(256, "the state vector (paper: 256)", lo=8, hi=8192)
    # Heads
    policy_hidden: int = param(256, "policy head FC (paper: 256 -> 256)", lo=8, hi=8192)
    value_hidden: int = param(256, "value head FC (the paper gives none; same as the policy)",
                              lo=8, hi=8192)
    value_scale: float = param(50.0, "the value head predicts returns divided by this (the "
                               "losses compare in those units): returns reach ~100 here, and "
                               "unscaled their gradient swamps the policy's on the shared "
                               "encoder", lo=1e-3, hi=1e6)
    min_concentration: float = param(1.0, "alpha, beta = softplus(x) + this. 1.0 keeps each Beta "
                                     "unimodal (Roach); 0 allows U-shaped Betas", lo=0.0, hi=10.0)
    max_concentration: float = param(500.0, "alpha and beta are clamped below this (a "
                                     "numerical guard for imitation by likelihood)", lo=2.0,
                                     hi=1e6)
    # O_m = [throttle, brake, steer, vx, vy]
    previous_action_input: bool = param(False, "feed O_m's throttle, brake and steer (the "
                                        "previous action) to the network (paper: yes). Off: "
                                        "they enter as zeros, because imitation with them learns "
                                        "to repeat its last action (the copycat / inertia "
                                        "problem; docs/deviations.md)")
    speed_scale: float = param(10.0, "vx and vy are divided by this before the O_m MLP (m/s)",
                               lo=0.1, hi=100.0)
    # Compute
    channels_last: bool = param(True, "run the CNN in channels_last memory format (3x faster "
                                "on this CPU, docs/policy.md)")
    bf16_autocast: bool = param(True, "CPU bf16 autocast for the CNN in training updates, "
                                "where the CPU runs bf16 natively (AMX / AVX-512 bf16; "
                                "emulated bf16 is 8x slower, so elsewhere fp32); the "
                                "distribution math and optimizer state stay fp32")

    def validate(self) -> None:
        n = len(self.conv_channels)
        if n < 1 or len(self.conv_kernels) != n or len(self.conv_strides) != n:
            raise ConfigError(f"conv_channels / conv_kernels / conv_strides must have the same "
                              f"length >= 1 (got {n}, {len(self.conv_kernels)}, "
                              f"{len(self.conv_strides)})")
        for name in ("conv_channels", "conv_kernels", "conv_strides", "measurement_hidden"):
            vals = getattr(self, name)
            if not vals or any((not isinstance(v, int)) or v < 1 for v in vals):
                raise ConfigError(f"{name} = {vals!r} must be positive integers")
        if self.max_concentration <= self.min_concentration:
            raise ConfigError(f"max_concentration = {self.max_concentration} must exceed "
                              f"min_concentration = {self.min_concentration}")


def load_policy_config(path: str | Path | None = None) -> PolicyConfig:
    return load_config(PolicyConfig, path, "policy.yaml")
