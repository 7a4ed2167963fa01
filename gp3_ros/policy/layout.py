"""The policy network's observation layout: uint8 (H, W, C), channels last.

The observation builder renders (C, H, W) (one 2-D image per channel: what OpenCV draws into),
but the CNN runs channels_last, and a uint8 (B, C, H, W) batch costs 7.8 ms a sample to convert to
float channels_last on an AVX2 CPU, about half a PPO step, against 0.5 ms from (B, H, W, C)
storage (docs/policy.md, "Throughput"). So each observation is converted once, where it is made,
and is stored, moved between processes and batched in this layout (the rollout buffer, the DAgger
label store, the vector env's transfer). Torch-free: the env imports it.
"""

from __future__ import annotations

import numpy as np

from gp3_ros.core.errors import InputError


def network_layout(bev: np.ndarray) -> np.ndarray:
    """One observation's BEV from the builder's (C, H, W) to the network's (H, W, C), uint8.

    The one layout conversion of the project (cv2.merge interleaves the channel planes: 0.3 ms
    for 21 x 192 x 192, against 1.2 ms for numpy's transposed copy)."""
    bev = np.asarray(bev)
    if bev.ndim != 3 or bev.dtype != np.uint8:
        raise InputError(f"bev has shape {bev.shape} {bev.dtype}, expected (C, H, W) uint8")
    hwc = bev.transpose(1, 2, 0)
    if hwc.flags.c_contiguous:  # stored channels-last already (a view): nothing to convert
        return hwc
    if bev.shape[0] > 512:  # cv2's channel limit (CV_CN_MAX)
        return np.ascontiguousarray(bev.transpose(1, 2, 0))
    # cv2: loaded on first use, so `gp3 --help` (which reaches this module) does not wait for it
    import cv2

    return cv2.merge(list(bev)).reshape(bev.shape[1], bev.shape[2], bev.shape[0])
