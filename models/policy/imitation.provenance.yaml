# Provenance of models/policy/imitation.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: imitation.pt
sha256: 66c28ecc4a60267a61a6b990b58a60dd337156f6d64c82105ce2a715f0e86aa2
kind: gp3_ros.policy
summary: 'GP3Net policy with graph-predicted O_f: the braking round (runs/gp3e), 0 PPO updates; gp3.pt and imitation.pt
  are the same file (PPO fine-tuning lowered it in every variant tried)'
command: gp3 train --run-dir runs/gp3e --profile cpu-brake --init runs/gp3d/imitation.pt --warm-labels runs/warm_labels3
  --ppo-updates 0
lineage:
- gp3 train --run-dir runs/gp3 --ppo-updates 60   (expert data + 4 DAgger rounds; its PPO phase stopped)
- gp3 train --run-dir runs/gp3b --init runs/gp3/imitation.pt --warm-labels runs/gp3/labels --profile cpu-continue
  --ppo-updates 40   (labels kept)
- gp3 train --run-dir runs/gp3c --profile cpu-dagger --init runs/gp3/imitation.pt --warm-labels runs/warm_labels
  --ppo-updates 0   (the second warm start)
- gp3 train --run-dir runs/gp3d --profile cpu-refine --init runs/gp3c/imitation.pt --warm-labels DIR --ppo-updates
  0   (rounds 0-2, --resume between)
- 'gp3 train --run-dir runs/gp3e --profile cpu-brake --init runs/gp3d/imitation.pt --warm-labels runs/warm_labels3
  --ppo-updates 0   (the braking round: this file)'
data: 'DAgger labels of the privileged route-follower expert in town01-town04, regular traffic, graph O_f: 152,020
  labels (runs/warm_labels3 = the 12 label files of runs/gp3, gp3b, gp3c, gp3d, plus one round of 12,000 in runs/gp3e);
  not committed (about 2 GB)'
steps:
  prediction: graph
  phase: dagger
  warm_passes_done: 1
  dagger_rounds_done: 1
  ppo_updates_done: 0
  env_steps: 12012
  labels: 152020
  wall_s: 1866.5
metrics:
  version: 0.2.1
  agent_sr_ds:
    training_towns_28_routes: 0.89 / 0.910
    default_town_5_routes: 1.00 / 1.000
    rilsa4_unseen_5_routes: 1.00 / 1.000
  commands:
    training_towns_28_routes: gp3 evaluate --suite leaderboard --towns town01 town02 town03 town04 --routes 7 --seeds
      1 --agent A --workers 2
    default_town_5_routes: gp3 drive --agent A --town town01 --routes 5 --seed 7 --json
    rilsa4_unseen_5_routes: gp3 evaluate --suite leaderboard --net <sumolib>/scenario/scenarios/RealWorld/RiLSA_example4/rilsa4.net.xml
      --routes 5 --seeds 1 --agent A --workers 1
curves: 'reports/training/gp3e.jsonl (its parents: reports/training/gp3d.jsonl, reports/training/gp3c.jsonl)'
docs: docs/policy.md
