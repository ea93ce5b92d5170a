"""Learning, shown: train on the toy pixel task with a reduced config and compare with a random policy.

Run by ``make learning-check`` (about 10 minutes on 2 CPU cores). Prints the random policy's
mean return and the trained agent's final evaluation returns, and exits non-zero when the agent
is not clearly better: its mean final return must exceed the random policy's mean by at least
``max(10, 3 x the random returns' standard deviation)``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from minco_cli.commands.train import parse_assignments
from minco_cli.envs import EnvSettings, make_env
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.run import train

# Reduced config: short episodes, small batches, half-width convolutions with a larger model
# learning rate, few gradient steps, and a larger action-entropy bonus (with the paper's 3e-4 the
# actor saturates into a corner before the small world model is any good, and never explores
# again). Everything else is the preset.
OVERRIDES: dict[str, object] = {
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
}


def random_policy_returns(episodes: int, seed: int) -> list[float]:
    """Returns of uniformly random actions on the same task and episode length."""
    env = make_env(EnvSettings(task="toy:reach", time_limit=int(OVERRIDES["env.time_limit"])), seed=seed)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    returns = []
    for episode in range(episodes):
        env.reset(seed=10_000 + episode)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_dim))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return returns


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--method", default="dreamer", help="method preset to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-dir", type=Path, default=None, help="keep the run here (default: a temporary directory)")
    parser.add_argument("--set", dest="assignments", action="append", default=[], help="extra KEY=VALUE override, as `minco train --set`")
    args = parser.parse_args()
    overrides = {**OVERRIDES, **parse_assignments(args.assignments)}
    config = resolve_config(args.method, "toy:reach", args.seed, overrides)
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="minco-learning-check-"))
    start = time.monotonic()
    train(config, run_dir)
    minutes = (time.monotonic() - start) / 60
    evals = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if '"kind": "eval"' in line]
    random_returns = random_policy_returns(20, args.seed)
    final = [value for record in evals[-2:] for value in record["eval_returns"]]
    threshold = float(np.mean(random_returns) + max(10.0, 3 * np.std(random_returns)))
    print(f"method {args.method}, {config.schedule.total_env_steps} env steps, {minutes:.1f} min")
    print("eval return by env step: " + ", ".join(f"{r['env_step']}: {r['eval_return']:.1f}" for r in evals))
    print(f"random policy return: {np.mean(random_returns):.1f} +- {np.std(random_returns):.1f} (20 episodes)")
    print(f"trained agent return:  {np.mean(final):.1f} +- {np.std(final):.1f} (last 2 evaluations, {len(final)} episodes)")
    learned = float(np.mean(final)) > threshold
    print(f"LEARNED: above {threshold:.1f}" if learned else f"NOT LEARNED: not above {threshold:.1f}")
    if args.run_dir is None:
        shutil.rmtree(run_dir, ignore_errors=True)
    return 0 if learned else 1


if __name__ == "__main__":
    sys.exit(main())
