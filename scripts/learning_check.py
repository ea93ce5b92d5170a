"""Learning, shown: train with a reduced config and compare with a uniformly random policy.

Two checks (``--check``):

- ``toy`` (``make learning-check``, 7 to 24 minutes on 2 CPU cores, by CPU): the toy pixel task
  ``toy:reach`` with a reduced network and budget; ``--method NAME`` adds that method's own
  reductions from ``TOY_METHOD_OVERRIDES``.
- ``dmc`` (``make learning-check-dmc``, at most 45 minutes on 2 CPU cores): MInCo on Distracted
  DMC cartpole-balance with the natural clips of ``../shared/data/videos/train`` (protocol
  ``repo``), paper settings except what ``CHECKS["dmc"]`` states; training ends at 20,000
  environment steps or after 40 minutes (``schedule.wall_clock_budget_minutes``), whichever comes
  first, and the final evaluation follows.

Prints the evaluation curve, the random policy's mean return over 20 episodes and the trained
agent's final evaluation, and exits non-zero unless the agent's mean final return exceeds the
random policy's mean by at least ``max(10, 3 x the random returns' standard deviation)``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minco_cli.allocator import active_allocator, reexec_with_preferred_allocator
from minco_cli.commands.train import parse_assignments, train_with_progress
from minco_cli.envs import make_env
from minco_cli.runner.estimate import planned_gradient_steps
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.bench import random_batch_arrays
from minco_cli.trainer.bench_floor import counted_gflop, matmul_gflop_per_second
from minco_cli.trainer.config import RunConfig
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.run import resolve_device

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Check:
    """A task, a method and the overrides of a learning check."""

    task: str
    method: str
    overrides: dict[str, Any]
    final_evaluations: int = 1  # evaluations whose episodes make the final return


CHECKS: dict[str, Check] = {
    # Reduced config: short episodes, small batches, half-width convolutions with a larger model
    # learning rate, few gradient steps, and a larger action-entropy bonus (with the paper's 3e-4
    # the actor saturates into a corner before the small world model is any good, and never
    # explores again). Everything else is the preset.
    "toy": Check(
        task="toy:reach",
        method="dreamer",
        final_evaluations=2,
        overrides={
            "env.time_limit": 100,
            "network.cnn_depth": 16,
            "optim.model_lr": 1e-3,
            "behavior.action_entropy_scale": 0.01,
            "schedule.total_env_steps": 12_000,
            "schedule.prefill_env_steps": 2_000,
            "schedule.train_every_env_steps": 50,
            "schedule.train_steps": 5,
            "schedule.batch_size": 16,
            "schedule.sequence_length": 16,
            "schedule.eval_every_env_steps": 2_000,
            "schedule.eval_episodes": 5,
            "schedule.checkpoint_every_env_steps": 4_000,
            "replay.storage": "memory",
        },
    ),
    # MInCo's paper settings (network, learning rates, horizon, KL balancing, 1000-step episodes,
    # action repeat 2) except: the budget (20,000 environment steps after a 5,000-step prefill),
    # the batch (16 sequences of 32 steps instead of 50 x 50), the train ratio (30 gradient steps
    # every 500 environment steps: 60 per 1,000 instead of 100), the KL schedule compressed as in
    # `make learning-check-minco` (beta = min(10^(8e-4 t - 4), 0.1); the paper's schedules stay
    # near 1e-4 over so short a run), a larger action-entropy bonus (0.01 instead of 3e-4: with
    # 3e-4 the actor saturated, entropy -4, and scored below random after 16,000 steps), no probe
    # decoder (it only visualises), evaluation with 5 episodes every 10,000 steps, and the fast
    # renderer (the same scene; pixels within 2/255 of dm-control's).
    "dmc": Check(
        task="dmc_distracted:cartpole-balance",
        method="minco",
        overrides={
            "env.videos": str(REPO.parent / "shared" / "data" / "videos" / "train"),
            "env.options": {"protocol": "repo", "fast_render": True},
            "kl.a": 8e-4,
            "kl.b": 4.0,
            "kl.c": 0.1,
            "behavior.action_entropy_scale": 0.01,
            "loss.probe_decoder": False,
            "schedule.total_env_steps": 20_000,
            "schedule.prefill_env_steps": 5_000,
            "schedule.train_every_env_steps": 500,
            "schedule.train_steps": 30,
            "schedule.batch_size": 16,
            "schedule.sequence_length": 32,
            "schedule.eval_every_env_steps": 10_000,
            "schedule.eval_episodes": 5,
            "schedule.checkpoint_every_env_steps": 10_000,
            # the 45 minutes hold the random policy's 20 episodes (about 2.5 minutes) and the final
            # evaluation too; on a CPU too slow for 20,000 steps in that time, the clock ends training
            "schedule.wall_clock_budget_minutes": 40,
            "replay.storage": "memory",
        },
    ),
}


# What each method's toy check changes on top of CHECKS["toy"]: written here so that
# `learning_check.py --method NAME` is the whole command. Everything not listed is the check's (or,
# where the check is silent, the preset's).
TOY_METHOD_OVERRIDES: dict[str, dict[str, Any]] = {
    # The paper's schedule keeps beta near 1e-5 over so short a run: compress it; the probe only visualises.
    "minco": {"kl.a": 8e-4, "kl.b": 4.0, "kl.c": 0.1, "loss.probe_decoder": False, "schedule.total_env_steps": 20_000},
    # Two (TIA, Iso-Dream: three) latent branches learn more slowly than Dreamer's one at this budget.
    "tia": {"schedule.total_env_steps": 20_000},
    "iso-dream": {"schedule.total_env_steps": 20_000},
    # The reference's actor starts at std 5 with no entropy bonus: its evaluation mode is bang-bang
    # (every sample of tanh(N(m, 5)) lies near +-1), which parks the toy point in a corner; start from
    # the other presets' actor (std softplus(0), floor 0.1) instead. beta_y 1 instead of 0.25 (its
    # README: beta in (0, 1), smaller for noisier tasks; this task has no noise): at 0.25 the cheap
    # action-free y part took the point's position (KL_y 8 to 12 nats, KL_x under its 3 free nats),
    # so r_x, the only reward imagination scores, had nothing to predict it from.
    "denoised-mdp": {
        "behavior.actor_init_std": 0.0,
        "behavior.actor_min_std": 0.1,
        "loss.scales.kl_y": 1.0,
        "schedule.total_env_steps": 20_000,
    },
    # DreamerV3's 512-unit networks and small learning rates make 1,000 gradient steps too few and
    # each of them slow: the other presets' 200-unit networks and Dreamer's actor and value learning
    # rates. Model lr 3e-4 (at the check's 1e-3 the reward was poorly predicted: filtered correlation
    # 0.31 to 0.74) and an entropy bonus of 3e-3 (HRSSM's actor divides its advantages by the returns'
    # spread; with 0.01 the bonus outweighed them and the entropy never left its start). Gaussian state
    # and heads instead of the discrete latents and two-hot heads: twice as fast per round, and the
    # discrete variant has not been run this long. 40,000 steps: HRSSM's posterior takes in the
    # point's position slowly (state-readout y 0.25 at 20,000 steps; the check then scores 53.4).
    "hrssm": {
        "network.belief_size": 200,
        "network.hidden_size": 200,
        "optim.actor_lr": 8e-5,
        "optim.value_lr": 8e-5,
        "optim.model_lr": 3e-4,
        "behavior.action_entropy_scale": 3e-3,
        "dreamer_v3.discrete_classes": None,
        "dreamer_v3.two_hot_heads": False,
        "schedule.total_env_steps": 40_000,
    },
}


def random_policy_returns(config: RunConfig, episodes: int, seed: int) -> list[float]:
    """Returns of uniformly random actions on the run's evaluation environment."""
    env = make_env(config.env, seed=seed, mode="eval")
    rng = np.random.default_rng(seed)
    returns = []
    try:
        for episode in range(episodes):
            env.reset(seed=10_000 + episode)
            total, done = 0.0, False
            while not done:
                _, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_dim).astype(np.float32))
                total += reward
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return returns


def arithmetic_line(config: RunConfig) -> str:
    """The least time the run's gradient steps take here: one step's matrix work at the machine's rate.

    The step is counted on a random batch of the run's shape (``bench_floor.counted_gflop``); the
    rate is float32 matrix products at the run's thread count. Printed before training, so that on a
    slow machine it is plain at once that the clock, not the step budget, will end training.
    """
    env = make_env(config.env, seed=0, mode="eval")
    action_dim = env.action_dim
    env.close()
    device = resolve_device(config.device)
    if config.threads:
        torch.set_num_threads(config.threads)
    agent = Agent(config, action_dim, device)
    arrays = random_batch_arrays(config.schedule.sequence_length, config.schedule.batch_size, action_dim, config.env.image_size)
    gflop = counted_gflop(lambda: agent.train_step(agent.batch_to_device(arrays), agent_step=0))
    rate = matmul_gflop_per_second(device)
    steps = planned_gradient_steps(config.schedule.model_dump())
    minutes = steps * gflop / rate / 60
    line = (f"a gradient step is {gflop:.1f} GFLOP of matrix work; at this machine's {rate:.1f} GFLOP/s ({device}, float32, "
            f"{torch.get_num_threads()} threads) the {steps:,} gradient steps need at least {minutes:.0f} min")
    budget = config.schedule.wall_clock_budget_minutes
    if budget is not None and minutes > budget:
        line += f", more than the {budget:g}-minute clock: the clock, not the step budget, is likely to end training"
    return line


def main() -> int:
    reexec_with_preferred_allocator()  # tcmalloc where installed, as `minco` itself runs
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", choices=sorted(CHECKS), default="toy", help="which learning check")
    parser.add_argument("--method", default=None, help="method preset to train (default: the check's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-dir", type=Path, default=None, help="keep the run here (default: a temporary directory)")
    parser.add_argument("--set", dest="assignments", action="append", default=[], help="extra KEY=VALUE override, as `minco train --set`")
    args = parser.parse_args()
    check = CHECKS[args.check]
    method = args.method or check.method
    method_overrides = TOY_METHOD_OVERRIDES.get(method, {}) if args.check == "toy" else {}
    overrides = {**check.overrides, **method_overrides, **parse_assignments(args.assignments)}
    config = resolve_config(method, check.task, args.seed, overrides)
    if method_overrides:
        print(f"{method}'s own reductions of the {args.check} check: " + ", ".join(f"{key}={value}" for key, value in method_overrides.items()))
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="minco-learning-check-"))
    start = time.monotonic()
    random_returns = random_policy_returns(config, 20, args.seed)
    random_minutes = (time.monotonic() - start) / 60
    random_return = f"{np.mean(random_returns):.1f} +- {np.std(random_returns):.1f}"
    # printed now, not only at the end: the dmc check trains for up to 40 minutes after this
    print(f"random policy return: {random_return} (20 episodes, {random_minutes:.1f} min); training in {run_dir}", flush=True)
    print(arithmetic_line(config), flush=True)
    summary = train_with_progress(config, run_dir, log_every_s=60.0)
    assert summary is not None  # no stop_at_env_step: train returns only when the run is done
    minutes = (time.monotonic() - start) / 60
    evals = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if '"kind": "eval"' in line]
    final = [value for record in evals[-check.final_evaluations :] for value in record["eval_returns"]]
    threshold = float(np.mean(random_returns) + max(10.0, 3 * np.std(random_returns)))
    budget = config.schedule.wall_clock_budget_minutes
    stopped = f" (of {config.schedule.total_env_steps}: the {budget:g}-minute budget ended training)" if "stopped_by" in summary else ""
    print(f"{method} on {config.env.task}, {summary['env_steps']} env steps{stopped}, {minutes:.1f} min "
          f"({random_minutes:.1f} of them for the random policy's episodes), allocator {active_allocator()}")
    print("eval return by env step: " + ", ".join(f"{r['env_step']}: {r['eval_return']:.1f}" for r in evals))
    print(f"random policy return: {random_return} (20 episodes)")
    print(f"trained agent return:  {np.mean(final):.1f} +- {np.std(final):.1f} "
          f"(last {check.final_evaluations} evaluation(s), {len(final)} episodes)")
    learned = float(np.mean(final)) > threshold
    print(f"LEARNED: above {threshold:.1f}" if learned else f"NOT LEARNED: not above {threshold:.1f}")
    if args.run_dir is None:
        shutil.rmtree(run_dir, ignore_errors=True)
    return 0 if learned else 1


if __name__ == "__main__":
    sys.exit(main())
