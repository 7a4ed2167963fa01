"""Two independent Beta distributions over [acc, steer] in [-1, 1] (the paper's action head).

The network outputs alpha and beta for each action dimension; a sample ``u ~ Beta(alpha, beta)``
in [0, 1] maps linearly to ``a = 2u - 1``. Log-probabilities include the Jacobian of that map
(``-log 2`` per dimension) so that they are densities over the env's action space. The
deterministic action is the Beta mode ``(alpha-1)/(alpha+beta-2)`` where both alpha and beta
exceed 1 (a unimodal density), else the mean ``alpha/(alpha+beta)``.
"""

from __future__ import annotations

import math

import torch

#: samples and likelihood targets are kept this far inside (0, 1): log Beta is infinite at the ends
EPS = 1e-4
_LOG2 = math.log(2.0)


class BetaActions:
    """A batch of independent Betas, shape (B, A); all math in float32."""

    def __init__(self, alpha: torch.Tensor, beta: torch.Tensor) -> None:
        self.alpha = alpha.float()
        self.beta = beta.float()
        self.dist = torch.distributions.Beta(self.alpha, self.beta)

    @staticmethod
    def to_unit(action: torch.Tensor) -> torch.Tensor:
        return ((action + 1.0) * 0.5).clamp(EPS, 1.0 - EPS)

    def sample(self) -> torch.Tensor:
        """Actions in [-1, 1], shape (B, A)."""
        u = self.dist.sample().clamp(EPS, 1.0 - EPS)
        return 2.0 * u - 1.0

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        """Joint log-density of actions in [-1, 1] (summed over A), shape (B,)."""
        return (self.dist.log_prob(self.to_unit(action)) - _LOG2).sum(-1)

    def entropy(self) -> torch.Tensor:
        """Joint differential entropy over [-1, 1]^A, shape (B,)."""
        return (self.dist.entropy() + _LOG2).sum(-1)

    def mode(self) -> torch.Tensor:
        """The deterministic action in [-1, 1], shape (B, A) (see module doc)."""
        a, b = self.alpha, self.beta
        mean = a / (a + b)
        unimodal = (a > 1.0) & (b > 1.0)
        mode = torch.where(unimodal, (a - 1.0) / (a + b - 2.0).clamp_min(1e-6), mean)
        return 2.0 * mode - 1.0

    def undecided(self, margin: float = 0.05) -> torch.Tensor:
        """(B, A) bool: alpha and beta both within ``margin`` of 1, a nearly flat density whose
        deterministic action is about 0 (no throttle, no brake). Imitation fits this where
        similar states carry opposite labels (full brake vs full throttle); traced on the
        default town, the student coasted into a crossing pedestrian in this state."""
        return (self.alpha < 1.0 + margin) & (self.beta < 1.0 + margin)

    def mean(self) -> torch.Tensor:
        return 2.0 * self.alpha / (self.alpha + self.beta) - 1.0

    def kl(self, other: "BetaActions") -> torch.Tensor:
        """KL(self || other) summed over A, shape (B,)."""
        return torch.distributions.kl_divergence(self.dist, other.dist).sum(-1)
