# The paper's main benchmark (Section V, Table I, Fig. 6): Distracted DMC, 6 tasks x MInCo,
# Dreamer and RePo x 5 seeds x 1M environment steps (action repeat 2). Every other setting is the
# trainer's default, i.e. the paper's (Appendix C); Table II's a, b, c come with each task.
# The paper's distractors are Kinetics-400 `driving_car` clips, which users download themselves
# (see docs): put the training and evaluation clips at the paths below, relative to the
# repository root, or point `videos` elsewhere. `minco ablate` uses this recipe's minco as its base.
name: distracted_dmc
description: Distracted DMC, the paper's 6 tasks x minco, dreamer, repo x 5 seeds x 1M env steps
methods: [minco, dreamer, repo]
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
