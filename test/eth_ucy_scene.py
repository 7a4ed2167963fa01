"""A synthetic crowd in the ETH/UCY file format (``frame ped x y``, frames 10 apart = 0.4 s),
for tests that need real-looking scenes without the dataset: CI's clean clone has no
``../shared/datasets``. Pedestrians enter at staggered frames, walk at 0.8-1.6 m/s with slowly
turning headings and a little noise, and cross one another in a 16 m square, so most frames hold
several agents within a few metres of each other."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_crowd_scene(path: Path, seed: int = 0, agents: int = 60, frames: int = 240) -> Path:
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(agents):
        start = int(rng.integers(0, frames - 30))
        length = int(rng.integers(22, 45))
        p = rng.uniform(-8.0, 8.0, 2)
        heading = rng.uniform(-np.pi, np.pi)
        speed = rng.uniform(0.8, 1.6)
        for t in range(start, min(start + length, frames)):
            heading += rng.normal(0.0, 0.08)
            p = p + 0.4 * speed * np.array([np.cos(heading), np.sin(heading)])
            x, y = p + rng.normal(0.0, 0.03, 2)
            rows.append((10 * t, a, x, y))
    rows.sort()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{f}\t{a}.0\t{x:.3f}\t{y:.3f}\n" for f, a, x, y in rows))
    return path
