"""Paired difference per test window, nested learned blend minus constant velocity, with its
standard error, for a nested-protocol report of ``studies --nested-gate`` (docs/predictor.md,
"Issue 12, sixth session"). Windows are treated as independent; windows of one agent overlap,
so the true error is larger. The blend's test ADE recomputed here equals the report's.

usage: python scripts/blend_paired_se.py REPORT.json ETH_UCY_ROOT MODELS_DIR [MODELS_DIR ...]
(one MODELS_DIR of <split>.pt per ensemble member, as the report's --models-dir)
"""

import json
import sys

import numpy as np
import torch

from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy
from gp3_ros.prediction.graph.studies import ensemble_inputs_of, learned_blend_weight


def main(report_path: str, root: str, dirs: list[str]) -> None:
    torch.set_num_threads(1)
    report = json.loads(open(report_path).read())
    out, diffs, variances = {}, [], []
    for split in ETH_UCY_SPLITS:
        d, _ = ensemble_inputs_of([f"{m}/{split}.pt" for m in dirs], lambda cfg: load_eth_ucy(
            root, split, "test", cfg.history, cfg.horizon, cfg.edge_radius, cfg.max_neighbours))
        w = learned_blend_weight(d, report["splits"][split]["learned_blend"])[:, None, None]
        err = np.linalg.norm(w * d["xy"] + (1 - w) * d["cv"] - d["fut"], axis=-1)
        cv = np.linalg.norm(d["cv"] - d["fut"], axis=-1)
        da, df = err.mean(1) - cv.mean(1), err[:, -1] - cv[:, -1]
        diffs.append((da.mean(), df.mean()))
        variances.append((da.var(ddof=1) / len(da), df.var(ddof=1) / len(df)))
        out[split] = {"n_windows": len(da), "ade_diff": float(da.mean()),
                      "ade_se": float(np.sqrt(variances[-1][0])), "fde_diff": float(df.mean()),
                      "fde_se": float(np.sqrt(variances[-1][1])), "ade": float(err.mean()),
                      "report_ade": report["splits"][split]["test"]["learned_blend"]["ade"]}
    dm, vs = np.mean(diffs, axis=0), np.sum(variances, axis=0)
    n = len(ETH_UCY_SPLITS)
    out["mean_of_splits"] = {"ade_diff": float(dm[0]), "ade_se": float(np.sqrt(vs[0]) / n),
                             "fde_diff": float(dm[1]), "fde_se": float(np.sqrt(vs[1]) / n)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
