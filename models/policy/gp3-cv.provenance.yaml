# Provenance of models/policy/gp3-cv.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: gp3-cv.pt
sha256: 9bc2a8c7c6194a2098ac8ba30f9df417dfd7a999f93162cd5de21cc2ea14db11
kind: gp3_ros.policy
summary: 'GP3Net policy with constant-velocity O_f: the third session''s round-1 model, 3 DAgger rounds with CV
  O_f, then the braking round (runs/gp3cv_b)'
command: gp3 train --run-dir runs/gp3cv_b --prediction cv --profile cpu-brake --init runs/gp3cv/imitation.pt --warm-labels
  runs/gp3cv/labels --ppo-updates 0
lineage:
- gp3 train --run-dir runs/gp3 --ppo-updates 60   (expert data + 4 DAgger rounds; its PPO phase stopped)
- gp3 train --run-dir runs/gp3b --init runs/gp3/imitation.pt --warm-labels runs/gp3/labels --profile cpu-continue
  --ppo-updates 40   (labels kept)
- gp3 train --run-dir runs/gp3c --profile cpu-dagger --init runs/gp3/imitation.pt --warm-labels runs/warm_labels
  --ppo-updates 0   (the second warm start)
- gp3 train --run-dir runs/gp3d --profile cpu-refine --init runs/gp3c/imitation.pt --warm-labels DIR --ppo-updates
  0   (rounds 0-2, --resume between)
- 'gp3 train --run-dir runs/gp3cv --prediction cv --profile cpu-refine --init runs/gp3d/imitation_r1.pt --ppo-updates
  0   (imitation_r1.pt: runs/gp3d round 1)'
- gp3 train --run-dir runs/gp3cv_b --prediction cv --profile cpu-brake --init runs/gp3cv/imitation.pt --warm-labels
  runs/gp3cv/labels --ppo-updates 0   (this file)
data: 'DAgger labels of the route-follower expert in town01-town04, regular traffic, CV O_f: 48,006 labels of its
  own (runs/gp3cv/labels), not committed'
steps:
  prediction: cv
  phase: dagger
  warm_passes_done: 1
  dagger_rounds_done: 1
  ppo_updates_done: 0
  env_steps: 12008
  labels: 48006
  wall_s: 755.6
metrics:
  version: 0.2.1
  agent_sr_ds:
    training_towns_28_routes: 0.79 / 0.849
    default_town_5_routes: 0.60 / 0.625
    rilsa4_unseen_5_routes: 0.40 / 0.592
  commands:
    training_towns_28_routes: gp3 evaluate --suite leaderboard --towns town01 town02 town03 town04 --routes 7 --seeds
      1 --agent A --workers 2
    default_town_5_routes: gp3 drive --agent A --town town01 --routes 5 --seed 7 --json
    rilsa4_unseen_5_routes: gp3 evaluate --suite leaderboard --net <sumolib>/scenario/scenarios/RealWorld/RiLSA_example4/rilsa4.net.xml
      --routes 5 --seeds 1 --agent A --workers 1
curves: not kept (runs/gp3cv, runs/gp3cv_b)
docs: docs/policy.md
