# Standard DMC (Table III, robustness): the same 6 tasks with their clean backgrounds,
# MInCo, Dreamer and RePo x 5 seeds x 1M environment steps, action repeat 2.
# The authors ran standard DMC on their local copy of the suite too (recoloured floor and
# skybox, denser hopper-stand reward): `appearance: repo` reproduces it; drop the option for
# dm-control's stock look and rewards.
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
  env.options.appearance: repo
