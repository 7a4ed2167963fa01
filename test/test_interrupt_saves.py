"""A training run stopped by SIGTERM (or Ctrl-C) keeps its state and resumes from it."""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest


def _write_eth_ucy_like(root, split="zara1"):
    """A tiny leave-one-out split in the ETH/UCY text format: pedestrians walking straight."""
    rng = np.random.default_rng(0)
    for part in ("train", "val", "test"):
        d = root / split / part
        d.mkdir(parents=True)
        rows = []
        for ped in range(12):
            start, v = rng.uniform(-5, 5, 2), rng.uniform(-1.5, 1.5, 2)
            first = int(rng.integers(0, 20))
            for k in range(40):
                x, y = start + v * 0.4 * k
                rows.append(f"{(first + k) * 10}\t{ped}\t{x:.3f}\t{y:.3f}")
        (d / f"{part}.txt").write_text("\n".join(rows) + "\n")


@pytest.mark.slow
def test_sigterm_saves_training_state_and_resume_continues(tmp_path):
    _write_eth_ucy_like(tmp_path / "eth_ucy")
    out = tmp_path / "model.pt"
    cfg = tmp_path / "predictor.yaml"  # validate every 5 steps: a log line says it trains
    cfg.write_text("pedestrian:\n  train:\n    val_every: 5\n")
    cmd = [sys.executable, "-m", "gp3_ros.cli.main", "train-predictor", "--class", "pedestrian",
           "--eth-ucy", str(tmp_path / "eth_ucy"), "--split", "zara1", "--out", str(out),
           "--config", str(cfg), "--steps", "1000000", "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        seen = []
        for line in proc.stderr:  # wait until the loop has taken steps (its first validation)
            seen.append(line)
            if line.startswith("step 5: val"):
                break
        assert seen and seen[-1].startswith("step 5: val"), "".join(seen)
        proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=120)[1]
    finally:
        proc.kill()
    assert proc.returncode == 130, rest
    state = out.with_name(out.name + ".train.pt")
    assert state.is_file() and "interrupted at step" in rest
    step = int(rest.split("interrupted at step")[1].split(":")[0])
    assert step > 0
    resumed = subprocess.run(cmd[:-3] + ["--steps", str(step + 5), "--resume", "--no-progress"],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming at step {step}" in resumed.stderr
    assert out.is_file()
