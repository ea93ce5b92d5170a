import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.replay import SequenceReplay
from minco_cli.trainer.run import train
from minco_cli.trainer.world_model import Batch

sys.path.insert(0, str(Path(__file__).parent))

from trainer_helpers import run_records  # noqa: E402

# A run small enough to finish in seconds on the toy task. Quarter-width convolutions (depth 8,
# 256 features, so no projection layer) keep the paper's layer structure at a sixteenth of the cost.
TINY = {
    "env.time_limit": 40,
    "schedule.total_env_steps": 160,
    "schedule.prefill_env_steps": 40,
    "schedule.train_every_env_steps": 20,
    "schedule.train_steps": 2,
    "schedule.batch_size": 3,
    "schedule.sequence_length": 6,
    "schedule.eval_every_env_steps": 40,
    "schedule.checkpoint_every_env_steps": 40,
    "network.cnn_depth": 8,
    "network.embedding_size": 256,
    "network.belief_size": 16,
    "network.state_size": 4,
    "network.hidden_size": 16,
    "network.predictor_hidden": 8,
    "network.inverse_hidden": 16,
    "behavior.horizon": 4,
    "behavior.action_samples": 8,
    "threads": 1,
}


@pytest.fixture
def tiny_overrides():
    return dict(TINY)


@pytest.fixture
def tiny_config():
    def make(method="minco", **overrides):
        return resolve_config(method, "toy:reach", 0, {**TINY, **overrides})

    return make


@pytest.fixture
def make_batch():
    return random_batch


def random_batch(steps=5, batch=3, action_dim=2, seed=0):
    rng = np.random.default_rng(seed)
    return Batch(
        frames=torch.as_tensor(rng.integers(0, 256, (steps, batch, 3, 64, 64), dtype=np.uint8)),
        actions=torch.as_tensor(rng.uniform(-1, 1, (steps, batch, action_dim)).astype(np.float32)),
        rewards=torch.as_tensor(rng.uniform(0, 1, (steps, batch)).astype(np.float32)),
        is_last=torch.zeros(steps, batch),
    )


# the replay row at which a tiny run is killed: in the middle of its third episode, after the
# checkpoint at env step 80, with metrics lines and replay rows already written past it
_KILL_AT_ROW = 21 + 21 + 21 + 12  # prefill + 2 training episodes + 12 rows


@pytest.fixture
def killed_and_resumed(monkeypatch):
    """``killed_and_resumed(config, run_dir)``: train ``config`` into ``run_dir``, killed as a SIGKILL
    would leave it (see ``_KILL_AT_ROW``), then resumed to the end; returns the run's records."""

    def run(config, run_dir):
        original_add = SequenceReplay.add
        calls = {"n": 0}

        def crashing_add(self, *args, **kwargs):
            calls["n"] += 1
            if calls["n"] == _KILL_AT_ROW:
                raise KeyboardInterrupt("simulated kill")
            return original_add(self, *args, **kwargs)

        monkeypatch.setattr(SequenceReplay, "add", crashing_add)
        with pytest.raises(KeyboardInterrupt):
            train(config, run_dir)
        monkeypatch.setattr(SequenceReplay, "add", original_add)
        assert len(run_records(run_dir)) > 0 and not (run_dir / "summary.json").exists()
        train(config, run_dir)
        return run_records(run_dir)

    return run
