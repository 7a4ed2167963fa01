"""Host -> device transfers of the trainer: pinned memory and non-blocking copies on CUDA.

On the CPU a numpy array becomes a tensor without a copy. On CUDA a copy from pageable memory
is staged by the driver and blocks; from page-locked (pinned) memory it is a DMA that runs
beside the host's work. So the rollout buffer is allocated pinned on a CUDA run, and each
minibatch (a gather, hence a fresh array) is pinned before its non-blocking copy; the caching
host allocator keeps the pinned block alive until the copy has finished.
"""

from __future__ import annotations

import numpy as np
import torch


def to_device(array: np.ndarray, device: torch.device) -> torch.Tensor:
    """``array`` as a tensor on ``device`` (no copy on the CPU; pinned, non-blocking on CUDA)."""
    t = torch.from_numpy(np.ascontiguousarray(array))
    if device.type != "cuda":
        return t
    if not t.is_pinned():
        t = t.pin_memory()
    return t.to(device, non_blocking=True)


def host_array(shape: tuple, dtype, device: torch.device) -> np.ndarray:
    """A zeroed host array for data bound for ``device``: pinned when that is a CUDA device."""
    if device.type != "cuda":
        return np.zeros(shape, dtype)
    t = torch.zeros(shape, dtype=torch.from_numpy(np.zeros(0, dtype)).dtype).pin_memory()
    return t.numpy()
