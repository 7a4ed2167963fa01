"""Regenerate the predictor's fixed validation slices (test/data/*.npz).

    .venv/bin/python test/data/make_predictor_fixtures.py --eth-ucy ../shared/datasets/eth_ucy \
        --sumo .cache/collect/sumo_v1

- ``eth_test_slice.npz``: every n-th window of the ETH/UCY ``eth`` split's test scene
  (biwi_eth), held out from the shipped pedestrian model (= the eth-split model).
- ``sumo_vehicle_test_slice.npz``: every n-th vehicle window of the ``gp3 collect`` test split
  (the held-out town), held out from the shipped vehicle model.
Neighbours are cut to the nearest 8 to keep the files small (a few hundred KB).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gp3_ros.prediction import datasets as D

HERE = Path(__file__).resolve().parent


def thin(ws: D.WindowSet, n: int, k: int = 8) -> D.WindowSet:
    idx = np.linspace(0, len(ws) - 1, min(n, len(ws))).round().astype(int)
    s = ws.subset(np.unique(idx))
    s.nb_xy, s.nb_valid, s.nb_class = s.nb_xy[:, :k], s.nb_valid[:, :k], s.nb_class[:, :k]
    return s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--eth-ucy", type=Path, required=True)
    ap.add_argument("--sumo", type=Path, default=None)
    ap.add_argument("--n", type=int, default=300)
    a = ap.parse_args()
    ws = D.load_eth_ucy(a.eth_ucy, "eth", "test", 8, 7, 3.0, 16)
    thin(ws, a.n).save(HERE / "eth_test_slice.npz")
    if a.sumo is not None:
        vs = D.load_collect(a.sumo, "test", "vehicle", 8, 7, 45.0, 32, ["vehicle"])
        thin(vs, a.n).save(HERE / "sumo_vehicle_test_slice.npz")


if __name__ == "__main__":
    main()
