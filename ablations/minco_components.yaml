# Fig. 9: MInCo without each of its components, on the six Distracted DMC tasks. The toggles
# add, next to each minco job, minco-no-inv, minco-no-simsiam and minco-no-tvd (the latter with
# a constant beta equal to the task's Table II c). Settings equal recipes/distracted_dmc.yaml's,
# so the full-method runs are the same jobs (same hash) and are not trained twice; the same
# variants come from `minco ablate --drop inv,simsiam,tvd`.
name: minco_components
description: "Fig. 9: MInCo w/o INV, w/o SimSiam, w/o TVD on Distracted DMC"
methods: [minco]
toggles: [inv, simsiam, tvd]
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
