# Standard DMC (Table III, robustness): the same 6 tasks with their clean backgrounds,
# MInCo, Dreamer and RePo x 5 seeds x 1M environment steps, action repeat 2.
name: standard_dmc
description: Standard DMC, 6 tasks x minco, dreamer, repo x 5 seeds x 1M env steps
methods: [minco, dreamer, repo]
tasks:
  - dmc:cartpole-swingup
  - dmc:cheetah-run
  - dmc:hopper-stand
  - dmc:walker-run
  - dmc:walker-stand
  - dmc:walker-walk
seeds: 5
budget:
  total_env_steps: 1000000
overrides:
  env.action_repeat: 2
  env.time_limit: 1000
