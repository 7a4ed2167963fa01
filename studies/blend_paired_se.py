"""Paired difference per test window, a nested blend minus constant velocity, with its standard
error, for a nested-protocol report (``python -m studies.predictor --nested-gate --out`` or ``gp3
fit-blend --report``; docs/predictor.md). Two standard errors: windows treated as independent
(``*_se``), and clustered by agent (``*_se_agent``: the windows of one agent overlap, so they are
not independent; the clustered error sums each agent's residuals before squaring). The blend's test
ADE recomputed here equals the report's.

usage: python -m studies.blend_paired_se REPORT.json ETH_UCY_ROOT MODELS_DIR [MODELS_DIR ...]
       [--blend learned_blend | per_step_blend | per_step_axes_blend]
(one MODELS_DIR of <split>.pt per ensemble member, as the report's --models-dir)
"""

import argparse
import json

import numpy as np
import torch

from gp3_ros.prediction.checkpoint import load_checkpoint
from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy
from gp3_ros.prediction.graph.blend_fit import BLEND_KINDS, ensemble_inputs_of, learned_blend_xy


def clustered_var(x: np.ndarray, cluster: np.ndarray) -> float:
    """Variance of the mean of ``x`` with observations correlated within ``cluster``."""
    _, inv = np.unique(cluster, return_inverse=True)
    sums = np.bincount(inv, weights=x - x.mean())
    g = len(sums)
    return float((sums ** 2).sum() / len(x) ** 2 * g / max(g - 1, 1))


def main(report_path: str, root: str, dirs: list[str], blend: str) -> None:
    torch.set_num_threads(1)
    report = json.loads(open(report_path).read())
    out, diffs, variances = {"blend": blend}, [], []
    for split in ETH_UCY_SPLITS:
        params = report["splits"][split].get(blend)
        if params is None:
            raise SystemExit(f"{report_path}: split {split} has no {blend!r} (the report's "
                             f"blends: {', '.join(BLEND_KINDS)} where it was fitted)")

        def windows(cfg):
            return load_eth_ucy(root, split, "test", cfg.history, cfg.horizon, cfg.edge_radius,
                                cfg.max_neighbours)

        ws = windows(load_checkpoint(f"{dirs[0]}/{split}.pt")[1])  # loaded once, for ids too
        d, _ = ensemble_inputs_of([f"{m}/{split}.pt" for m in dirs], lambda cfg: ws)
        cluster = ws.scene.astype(np.int64) * (1 << 32) + ws.agent
        err = np.linalg.norm(learned_blend_xy(d, params) - d["fut"], axis=-1)
        cv = np.linalg.norm(d["cv"] - d["fut"], axis=-1)
        da, df = err.mean(1) - cv.mean(1), err[:, -1] - cv[:, -1]
        diffs.append((da.mean(), df.mean()))
        variances.append((da.var(ddof=1) / len(da), df.var(ddof=1) / len(df),
                          clustered_var(da, cluster), clustered_var(df, cluster)))
        se = np.sqrt(variances[-1])
        out[split] = {"n_windows": len(da), "n_agents": int(len(np.unique(cluster))),
                      "ade_diff": float(da.mean()), "ade_se": float(se[0]),
                      "ade_se_agent": float(se[2]), "fde_diff": float(df.mean()),
                      "fde_se": float(se[1]), "fde_se_agent": float(se[3]),
                      "ade": float(err.mean()),
                      "report_ade": report["splits"][split]["test"][blend]["ade"]}
    dm, vs = np.mean(diffs, axis=0), np.sum(variances, axis=0)
    n = len(ETH_UCY_SPLITS)
    out["mean_of_splits"] = {"ade_diff": float(dm[0]), "ade_se": float(np.sqrt(vs[0]) / n),
                             "ade_se_agent": float(np.sqrt(vs[2]) / n),
                             "fde_diff": float(dm[1]), "fde_se": float(np.sqrt(vs[1]) / n),
                             "fde_se_agent": float(np.sqrt(vs[3]) / n)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report")
    ap.add_argument("root")
    ap.add_argument("models_dirs", nargs="+")
    ap.add_argument("--blend", default="learned_blend", choices=BLEND_KINDS)
    a = ap.parse_args()
    main(a.report, a.root, a.models_dirs, a.blend)
