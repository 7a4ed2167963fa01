"""What this CPU computes natively: bf16 autocast is only worth it where it is not emulated.

On Intel CPUs with AMX or AVX-512 bf16 (the machines of the first sessions) oneDNN runs bf16
convolutions and matrix products natively, 3-8x faster than fp32. On a CPU without them (an
AVX2-only AMD EPYC measured 2026-12-20) bf16 is emulated: the policy CNN's forward + backward
took 70.7 ms a sample in bf16 against 8.7 ms in fp32. So every bf16 switch of the project is
"where native", decided here once.
"""

from __future__ import annotations

import functools
import platform
from pathlib import Path


@functools.lru_cache(maxsize=1)
def cpu_flags() -> str:
    """The CPU's feature flags (``/proc/cpuinfo``), or the platform's processor name."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.lru_cache(maxsize=1)
def bf16_native() -> bool:
    """True where bfloat16 matrix products run natively (AMX or AVX-512 bf16) in oneDNN."""
    if not ({"amx_bf16", "avx512_bf16"} & set(cpu_flags().split())):
        return False
    # torch, numpy: loaded on first use, not when this module is imported
    import torch

    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False
