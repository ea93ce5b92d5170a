# Fig. 10: sweep of the time-varying KL weight beta = min(10^(a t - b), c) on Distracted DMC
# walker-walk, MInCo, varying b, the offset (beta(0) = 10^-b; Table II: 5), the other two at Table II's
# walker-walk values. The paper does not list the values it swept: these bracket Table II's
# value by a factor of 10 (a, c) or by one (b).
name: tvd_sweep_b
description: "Fig. 10: MInCo on walker-walk, sweep of the TVD parameter b"
methods: [minco]
tasks: [dmc_distracted:walker-walk]
axes:
  kl.b: [4.0, 5.0, 6.0]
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
