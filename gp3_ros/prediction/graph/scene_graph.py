"""The dynamic spatio-temporal scene graph: edges within a radius, the modulating filter, sums.

Edges are re-evaluated at every history step: agents ``i`` and ``j`` are connected at step ``h``
when both are observed at ``h`` and closer than the edge radius. A raw 0/1 edge sequence would
switch on and off abruptly when agents hover at the radius, so each edge is weighted by the
*modulating filter* (Trajectron's low-pass filter ``M``): an edge that appears ramps in over its
first steps (``addition`` weights, 0.25, 0.5, 0.75, 1.0 by default) and one that vanishes fades
out over the steps after it left (``removal`` weights, 1.0 then 0.0 by default: it lingers one
step, scaled by the weight it had reached). An edge present at the first history step is taken as established (weight
``addition[-1]``): the history window does not show how long it existed before.

Neighbour states are then summed per edge type (one type per neighbour class) with the filter
weights: the paper's ``sum_{j in N(i)} x_j``. Everything is batched tensors over (targets,
neighbours, steps): there is no Python loop over agents, only over the few history steps.
"""

from __future__ import annotations

import torch


def edges_within_radius(node_xy: torch.Tensor, node_valid: torch.Tensor, nb_xy: torch.Tensor,
                        nb_valid: torch.Tensor, radius: float) -> torch.Tensor:
    """(B, K, H) bool: neighbour k of node b within ``radius`` at step h (both observed)."""
    d2 = ((nb_xy - node_xy[:, None]) ** 2).sum(-1)
    return (d2 <= radius * radius) & nb_valid & node_valid[:, None]


def modulating_filter(edge: torch.Tensor, addition: list[float],
                      removal: list[float]) -> torch.Tensor:
    """Edge weights (..., H) in [0, 1] from the raw edge sequence ``edge`` (..., H) bool."""
    n_add, n_rem = len(addition), len(removal)
    add = torch.tensor(list(addition), dtype=torch.float32, device=edge.device)
    rem = torch.tensor(list(removal) + [0.0], dtype=torch.float32, device=edge.device)
    h_len = edge.shape[-1]
    out = torch.zeros(edge.shape, dtype=torch.float32, device=edge.device)
    age = torch.zeros(edge.shape[:-1], dtype=torch.long, device=edge.device)
    since = torch.full(edge.shape[:-1], n_rem + 1, dtype=torch.long, device=edge.device)
    last = torch.zeros(edge.shape[:-1], dtype=torch.float32, device=edge.device)
    for h in range(h_len):
        e = edge[..., h]
        if h == 0:
            age = torch.where(e, torch.full_like(age, n_add), age)
        else:
            age = torch.where(e, age + 1, torch.zeros_like(age))
        since = torch.where(e, torch.zeros_like(since),
                            torch.clamp(since + 1, max=n_rem + 1))
        w_in = add[torch.clamp(age, 1, n_add) - 1]
        last = torch.where(e, w_in, last)
        w_out = rem[torch.clamp(since - 1, 0, n_rem)] * last
        out[..., h] = torch.where(e, w_in, w_out)
    return out


def neighbour_sums(nb_state: torch.Tensor, weight: torch.Tensor, nb_type: torch.Tensor,
                   n_types: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per edge type, the filter-weighted sum of the neighbours' states and the weight total.

    ``nb_state`` (B, K, H, D), or (K, H, D) when all targets share the same candidates (a whole
    scene); ``weight`` (B, K, H); ``nb_type`` (B, K) long in [0, E] (E = "no type": ignored).
    Returns sums (B, E, H, D) and weight totals (B, E, H) (the latter lets a caller move a sum
    of positions into a target's frame: the frame change is affine).
    """
    onehot = torch.nn.functional.one_hot(nb_type.clamp(0, n_types), n_types + 1)[..., :n_types]
    wt = torch.einsum("bkh,bke->behk", weight, onehot.to(weight.dtype))
    if nb_state.dim() == 3:
        sums = torch.einsum("behk,khd->behd", wt, nb_state)
    else:
        sums = torch.einsum("behk,bkhd->behd", wt, nb_state)
    return sums, wt.sum(-1)
