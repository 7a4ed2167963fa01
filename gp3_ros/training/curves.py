"""Learning curves of training runs (``progress.jsonl``) as a PNG: several runs overlaid, e.g.
with vs without the prediction module (the paper's qualitative analysis)."""

from __future__ import annotations

import json
from pathlib import Path

from gp3_ros.core.errors import InputError

PANELS = [("episode_return", "episode return"), ("route_progress", "route progress"),
          ("end_collision_vehicle", "episodes ended by a vehicle collision"),
          ("end_collision_pedestrian", "... by a pedestrian collision"),
          ("end_collision_layout", "... by leaving the road"),
          ("end_red_light", "... by a red light"),
          ("approx_kl", "approximate KL"), ("entropy", "policy entropy"),
          # per step, not per episode: defined even when no episode ends in a rollout (a
          # rollout of 4 x 512 steps ends only a few of this town's 60-120 s routes)
          ("rollout_reward_mean", "mean reward per rollout step"),
          ("expert_action_mae", "|action - expert's action|"),
          ("value_loss", "value loss"), ("clip_fraction", "clip fraction"),
          # the flat (coasting) acceleration densities, and the distance from the warm start
          ("acc_undecided", "flat acceleration densities (share)"),
          ("ref_kl", "KL(pi || warm start)"),
          ("bc_nll", "imitation NLL of the expert's action"),
          ("explained_variance", "explained variance of the returns")]

#: the warm start's row: one point per pass over the labels (warm passes, then DAgger rounds)
WARM_PANELS = [("bc_nll", "imitation NLL of the expert's action"),
               ("bc_action_mae", "|mode - expert's action| (training batches)"),
               ("bc_value_loss", "value loss (imitation phase)"),
               ("route_progress", "route progress while collecting (DAgger rounds)")]


def ppo_steps(row: dict, warm_end: float) -> float:
    """PPO environment steps of a progress line (older lines: total steps - the warm start's),
    so that runs with different warm starts compare at equal PPO steps."""
    if "ppo_env_steps" in row:
        return float(row["ppo_env_steps"])
    return float(row["env_steps"]) - warm_end


def curve_points(rows: list[dict], key: str) -> tuple[list[float], list[float]]:
    """(x, y) of ``key``: PPO lines at their PPO steps."""
    dagger = [r for r in rows if r["phase"] == "dagger"]
    warm_end = float(dagger[-1]["env_steps"]) if dagger else 0.0
    pts = [(ppo_steps(r, warm_end), r[key]) for r in rows
           if r["phase"] == "ppo" and r.get(key) is not None]
    return [p[0] for p in pts], [p[1] for p in pts]


def warm_points(rows: list[dict], key: str) -> tuple[list[int], list[float]]:
    """(pass number, value) over the warm start's passes in order: warm passes, DAgger rounds."""
    passes = [r for r in rows if r["phase"] in ("warm", "dagger")]
    pts = [(k + 1, r[key]) for k, r in enumerate(passes) if r.get(key) is not None]
    return [p[0] for p in pts], [p[1] for p in pts]


def read_progress(run_dir: str | Path) -> list[dict]:
    """The curve lines of a run directory's ``progress.jsonl``, or of such a file itself (the
    kept curves of finished runs: ``reports/training/<run>.jsonl``)."""
    p = Path(run_dir)
    if p.suffix != ".jsonl":
        p = p / "progress.jsonl"
    if not p.is_file():
        raise InputError(f"{run_dir}: no progress.jsonl (not a gp3 train run directory or "
                         "a progress .jsonl file)")
    out = []
    for line in p.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by a kill
    return out


def plot_runs(runs: dict[str, str | Path], out: str | Path, smooth: int = 3) -> Path:
    """One figure: four rows of PPO panels (:data:`PANELS`, x = PPO environment steps, so a
    run and its ablation compare at equal PPO steps) and, where a run has a warm start in its
    progress, a row for it (:data:`WARM_PANELS`, x = pass over the labels)."""
    # matplotlib, numpy: loaded on first use, not when this module is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    import numpy as np

    progress = {label: read_progress(run_dir) for label, run_dir in runs.items()}
    warm = any(r["phase"] in ("warm", "dagger") for rows in progress.values() for r in rows)
    n_rows = 5 if warm else 4  # the warm start's row only where a run has one
    fig, axes = plt.subplots(n_rows, 4, figsize=(16, 3.5 * n_rows), constrained_layout=True)
    kilo = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v else "0")
    for i, (label, rows) in enumerate(progress.items()):
        color = f"C{i}"  # a run's colour in every panel, also where another run has no data
        for ax, (key, title) in zip(axes[:4].flat, PANELS):
            x, y = (np.array(v, float) for v in curve_points(rows, key))
            ax.set_title(title)
            ax.set_xlabel("PPO environment steps")
            ax.xaxis.set_major_formatter(kilo)  # 150k, not 150000 run into its neighbours
            if not len(y):
                continue
            if smooth > 1 and len(y) >= smooth:
                y = np.convolve(y, np.ones(smooth) / smooth, mode="valid")
                x = x[smooth - 1:]
            ax.plot(x, y, label=label, color=color)
        for ax, (key, title) in zip(axes[4] if warm else [], WARM_PANELS):
            x, y = warm_points(rows, key)
            ax.set_title(title)
            ax.set_xlabel("pass (warm passes, then DAgger rounds)")
            if y:
                ax.plot(x, y, marker="o", label=label, color=color)
    # one legend for the figure, below the panels: inside a panel it hid that panel's curves
    legend = {}  # label -> line, from whichever panel has the run's data
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(lab, h)
    if legend:
        fig.legend(list(legend.values()), list(legend), loc="outside lower center",
                   ncols=min(len(legend), 2))
    if warm:
        fig.suptitle("PPO (rows 1-4, at equal PPO steps) after the imitation warm start (row 5)")
    else:
        fig.suptitle("PPO at equal PPO steps, each from its warm start")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
