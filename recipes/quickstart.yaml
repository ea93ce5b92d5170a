# Quickstart: MInCo vs Dreamer on distracted cartpole swing-up, with the shared natural clips, beside
# a uniformly random policy (the `random` preset: no training) as the reference row and line.
# 3 methods x 1 task x 2 seeds = 6 jobs; with 2 workers on 2 CPU cores they finish in about
# 15 minutes (the random jobs only step and render). The budget is far from the paper's (1M steps):
# it shows the pipeline end to end, not the paper's returns. `minco run` (no argument) runs this recipe.
name: quickstart
description: MInCo vs Dreamer vs a random policy on Distracted DMC cartpole-swingup, reduced budget (about 15 min on 2 CPU cores)
methods: [minco, dreamer, random]
tasks: [dmc_distracted:cartpole-swingup]
seeds: [0, 1]
# Relative video paths are resolved against the repository root (relative_to: repo), so this
# points at shared/ beside the checkout. Training and held-out evaluation clips are disjoint.
videos:
  train: ../shared/data/videos/train
  eval: ../shared/data/videos/eval
  relative_to: repo
# Reduced budget and sizes: everything that sets how long a job takes is in this block.
budget:
  total_env_steps: 6000
  prefill_env_steps: 1000
  train_every_env_steps: 200
  train_steps: 5
  batch_size: 16
  sequence_length: 16
  eval_every_env_steps: 2000
  eval_episodes: 1
  checkpoint_every_env_steps: 1000
overrides:
  env.time_limit: 500        # 250 agent steps per episode (the paper: 1000 environment steps)
resources:
  workers: 2                 # the 2 cores are split between the workers (1 torch thread each)
logging:
  wandb: off
