"""A stand-in for the trainer: sleeps instead of training, writes what a real run writes.

Used by ``minco bench runner`` (to time the runner, not the trainer) and by the runner's tests.
Its duration is ``env.options.standin_seconds`` (default 0.1 s); ``env.options`` also keeps
otherwise equal stand-in jobs apart, since it is part of the hashed config.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from minco_cli.atomic import atomic_write_json
from minco_cli.trainer.config import RunConfig


def sleep_job(config: RunConfig, run_dir: Path) -> dict[str, Any]:
    """Sleep ``standin_seconds``, reporting progress, then write metrics and ``summary.json``."""
    started = time.time()
    seconds = float(config.env.options.get("standin_seconds", 0.1))
    total = config.schedule.total_env_steps
    atomic_write_json(run_dir / "config.json", config.to_dict())
    steps = 4
    for index in range(1, steps + 1):
        time.sleep(seconds / steps)
        atomic_write_json(run_dir / "progress.json", {"env_step": total * index // steps, "total_env_steps": total,
                                               "last_eval_return": None, "wall_time": time.time() - started})
    wall = time.time() - started
    with (run_dir / "metrics.jsonl").open("a") as metrics:
        metrics.write(json.dumps({"kind": "eval", "env_step": total, "agent_step": total, "wall_time": wall,
                                  "eval_return": 0.0, "eval_returns": [0.0]}) + "\n")
    summary = {"status": "done", "env_steps": total, "final_eval_return": 0.0, "wall_time": wall,
               "started": started, "ended": time.time()}
    atomic_write_json(run_dir / "summary.json", summary)
    return summary
