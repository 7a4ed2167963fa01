"""How often a policy's acceleration density is undecided (alpha, beta < 1.05: a flat Beta whose
deterministic action is ~0, coasting) on labelled states, and how far its action is from the
expert's there (docs/policy.md, "Undecided acceleration").

usage: python -m studies.policy_flatness LABELS.npz N CHECKPOINT [CHECKPOINT ...]
"""

import sys

import lz4.frame
import numpy as np
import torch

from gp3_ros.policy import load_policy
from gp3_ros.training.dagger import BRAKING_ACC, BRAKING_SPEED, upgrade_follower_labels


def main(path: str, n: int, checkpoints: list[str]) -> None:
    torch.set_num_threads(1)
    z = np.load(path)
    lengths = z["bev_lengths"]
    ends = np.cumsum(lengths)
    data = z["bev_data"].tobytes()
    shape = tuple(z["bev_shape"])
    version = int(z["expert_version"]) if "expert_version" in z.files else 1
    actions = upgrade_follower_labels(z["actions"], z["measurements"], version)
    meas = z["measurements"].astype(np.float32)
    idx = np.random.default_rng(0).choice(len(lengths), min(n, len(lengths)), replace=False)
    bev = np.stack([np.frombuffer(lz4.frame.decompress(data[ends[i] - lengths[i]:ends[i]]),
                                  np.uint8).reshape(shape) for i in idx])
    speed = np.hypot(meas[idx, 3], meas[idx, 4])
    braking = (speed >= BRAKING_SPEED) & (actions[idx, 0] < BRAKING_ACC)
    for ck in checkpoints:
        model = load_policy(ck).model
        undecided, mode = [], []
        with torch.inference_mode():
            for s in range(0, len(idx), 64):
                d, _ = model(torch.from_numpy(bev[s:s + 64]), torch.from_numpy(meas[idx[s:s + 64]]))
                undecided.append(d.undecided()[:, 0].numpy())
                mode.append(d.mode()[:, 0].numpy())
        flat, acc = np.concatenate(undecided), np.concatenate(mode)
        err = np.abs(acc - actions[idx, 0])
        print(f"{ck}: undecided {flat.mean():.3f} (moving {flat[speed > 1].mean():.3f}, standing "
              f"{flat[speed < 0.1].mean():.3f}, braking {flat[braking].mean():.3f} of "
              f"{braking.sum()}); acc MAE {err.mean():.3f}, braking {err[braking].mean():.3f}")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3:])
