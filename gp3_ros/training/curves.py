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
          ("value_loss", "value loss"), ("clip_fraction", "clip fraction")]


def read_progress(run_dir: str | Path) -> list[dict]:
    p = Path(run_dir) / "progress.jsonl"
    if not p.is_file():
        raise InputError(f"{run_dir}: no progress.jsonl (not a gp3 train run directory)")
    out = []
    for line in p.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by a kill
    return out


def plot_runs(runs: dict[str, str | Path], out: str | Path, smooth: int = 3) -> Path:
    """One figure, a panel per figure of :data:`PANELS`, x = environment steps (PPO phase;
    the DAgger rounds are marked where the warm start ends)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(3, 4, figsize=(16, 10.5), constrained_layout=True)
    for label, run_dir in runs.items():
        rows = read_progress(run_dir)
        ppo = [r for r in rows if r["phase"] == "ppo"]
        dagger = [r for r in rows if r["phase"] == "dagger"]
        for ax, (key, title) in zip(axes.flat, PANELS):
            pts = [(r["env_steps"], r[key]) for r in ppo if key in r and r[key] is not None]
            if not pts:
                continue
            x, y = np.array(pts, float).T
            if smooth > 1 and len(y) >= smooth:
                y = np.convolve(y, np.ones(smooth) / smooth, mode="valid")
                x = x[smooth - 1:]
            line, = ax.plot(x, y, label=label)
            if dagger:
                ax.axvline(dagger[-1]["env_steps"], color=line.get_color(), ls=":", lw=1)
            ax.set_title(title)
            ax.set_xlabel("environment steps")
    axes.flat[0].legend()
    fig.suptitle("PPO after the DAgger warm start (dotted: end of the warm start)")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
