# Fig. 11: MInCo's components added to the baselines: (a) RePo vs RePo + SimSiam, (b) Dreamer
# vs Dreamer + TVD (Table II's a, b, c per task). Settings equal recipes/distracted_dmc.yaml's,
# so the plain repo and dreamer runs are shared with it.
name: component_transfer
description: "Fig. 11: RePo + SimSiam and Dreamer + TVD on Distracted DMC"
methods: [repo, repo-simsiam, dreamer, dreamer-tvd]
tasks:
  - dmc_distracted:cartpole-swingup
  - dmc_distracted:cheetah-run
  - dmc_distracted:hopper-stand
  - dmc_distracted:walker-run
  - dmc_distracted:walker-stand
  - dmc_distracted:walker-walk
seeds: 5
videos:
  train: data/kinetics400/driving_car/train
  # eval: data/kinetics400/driving_car/eval   # held-out clips: a departure from the paper,
  #   whose evaluation env sees a copy of the training video source
budget:
  total_env_steps: 1000000
overrides:
  env.action_repeat: 2
  env.time_limit: 1000
