# Provenance of models/policy/gp3-no-prediction.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: gp3-no-prediction.pt
sha256: f6b5d13045f4871c7716cb5d90315a6b3db087cfe691bf4795ae0641cc526885
kind: gp3_ros.policy
summary: 'GP3Net policy with O_f zeroed (the no-prediction ablation): the second warm start''s protocol (runs/gp3_nopred/imitation.pt)'
command: gp3 train --run-dir runs/gp3_nopred --prediction none --profile cpu-dagger --init runs/gp3/imitation.pt
  --warm-labels runs/warm_labels --ppo-updates 27   (imitation.pt after the DAgger rounds; --resume across sessions)
lineage:
- gp3 train --run-dir runs/gp3 --ppo-updates 60   (expert data + 4 DAgger rounds; its PPO phase stopped)
- gp3 train --run-dir runs/gp3b --init runs/gp3/imitation.pt --warm-labels runs/gp3/labels --profile cpu-continue
  --ppo-updates 40   (labels kept)
- 'gp3 train --run-dir runs/gp3_nopred --prediction none --profile cpu-dagger --init runs/gp3/imitation.pt --warm-labels
  runs/warm_labels --ppo-updates 27   (this file: its imitation.pt)'
data: 'DAgger labels of the route-follower expert in town01-town04, regular traffic, O_f zeroed: 104,012 labels
  (runs/warm_labels = runs/gp3 + runs/gp3b, plus 3 rounds of 12,000), not committed'
steps:
  prediction: none
  phase: dagger
  warm_passes_done: 3
  dagger_rounds_done: 3
  ppo_updates_done: 0
  env_steps: 36048
  labels: 104012
  wall_s: 6445.1
metrics:
  version: 0.2.1
  agent_sr_ds:
    training_towns_28_routes: 0.32 / 0.558
    default_town_5_routes: 0.60 / 0.672
    rilsa4_unseen_5_routes: 0.00 / 0.311
  commands:
    training_towns_28_routes: gp3 evaluate --suite leaderboard --towns town01 town02 town03 town04 --routes 7 --seeds
      1 --agent A --workers 2
    default_town_5_routes: gp3 drive --agent A --town town01 --routes 5 --seed 7 --json
    rilsa4_unseen_5_routes: gp3 evaluate --suite leaderboard --net <sumolib>/scenario/scenarios/RealWorld/RiLSA_example4/rilsa4.net.xml
      --routes 5 --seeds 1 --agent A --workers 1
curves: reports/training/gp3_nopred.jsonl
docs: docs/policy.md
