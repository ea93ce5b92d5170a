# Quickstart: MInCo on the toy reaching task in front of natural video (toy:reach-distracted, the
# shared clips behind the point and the target, a new frame every step), beside a uniformly random
# policy (the `random` preset: no training) as the reference row and line. 2 methods x 1 task x 2
# seeds = 4 jobs; with 2 workers on 2 CPU cores they finish in minutes (see the description), and
# MInCo's return leaves the random policy's within them. The toy task is this project's, not the
# paper's: a Distracted DMC task takes far longer than minutes to learn on a CPU (see the README's
# Development section). `minco run` (no argument) runs this recipe.
name: quickstart
description: MInCo vs a random policy on the toy reaching task in front of natural video, reduced budget and network (20 to 27 min on 2 cores of a first-generation Zen)
methods: [minco, random]
tasks: [toy:reach-distracted]
seeds: [0, 1]
# Relative video paths are resolved against the repository root (relative_to: repo), so this
# points at shared/ beside the checkout. Training and held-out evaluation clips are disjoint.
videos:
  train: ../shared/data/videos/train
  eval: ../shared/data/videos/eval
  relative_to: repo
# Reduced budget and sizes: everything that sets how long a job takes is in this block.
budget:
  total_env_steps: 14000
  prefill_env_steps: 2000
  train_every_env_steps: 50
  train_steps: 5
  batch_size: 16
  sequence_length: 16
  eval_every_env_steps: 2000
  eval_episodes: 5
  checkpoint_every_env_steps: 4000
# What else differs from the MInCo preset (the entropy bonus and KL schedule as in `make learning-check-minco`):
overrides:
  env.time_limit: 100                  # 50 agent steps per episode
  # quarter-width convolutions, half-width MLPs and GRU: a gradient step costs about two thirds of
  # one with half-width convolutions and the paper's MLPs, and learning takes 14,000 steps instead of 12,000
  network.cnn_depth: 8
  network.hidden_size: 100
  network.belief_size: 100
  behavior.action_entropy_scale: 0.01  # the paper's 3e-4 lets the actor saturate before the model is any good
  # the paper's KL schedule keeps beta near 1e-4 over so short a run: compressed, beta = min(10^(8e-4 t - 4), 0.1)
  kl.a: 8.0e-4
  kl.b: 4.0
  kl.c: 0.1
  loss.probe_decoder: false            # it only visualises
resources:
  workers: 2                 # the 2 cores are split between the workers (1 torch thread each)
logging:
  wandb: off
