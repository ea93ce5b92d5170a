# Realistic ManiSkill (Fig. 7): RePo's three tasks, MInCo, Dreamer and RePo x 5 seeds.
# As in RePo, no action repeat and 100-step episodes that do not end on success. Table II's
# ManiSkill row (a=8e-6, b=4, c=0.0025) comes with the tasks. The paper does not state the
# ManiSkill budget; 500k environment steps is RePo's default. The background here is the suite's
# default (`composite`: video frames behind robot and cube); RePo's own 3D household scans need
# `env.options: {protocol: repo, scene: <.glb files>}` (licensed data, not shipped).
name: realistic_maniskill
description: Realistic ManiSkill PushCube, LiftCube, TurnFaucet x minco, dreamer, repo x 5 seeds
methods: [minco, dreamer, repo]
tasks:
  - maniskill:PushCube
  - maniskill:LiftCube
  - maniskill:TurnFaucet
seeds: 5
videos:
  train: ../shared/data/videos/train
  eval: ../shared/data/videos/eval
budget:
  total_env_steps: 500000
overrides:
  env.action_repeat: 1
  env.time_limit: 100
