"""The run API end to end on the toy task: outputs, determinism, crash and resume."""

import json
import threading
from types import SimpleNamespace

import pytest
import torch

from minco_cli.runner.expand import config_hash
from minco_cli.trainer import losses
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.config import ConfigError, config_from_dict, reads_setting
from minco_cli.trainer.errors import TrainingError
from minco_cli.trainer.replay import SequenceReplay
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer import run as run_module
from minco_cli.trainer.run import train
from trainer_helpers import finite_train_lines, run_records



def test_tiny_run_writes_config_metrics_checkpoint_and_summary(tiny_config, tmp_path):
    config = tiny_config("minco", **{"diagnostics.grad_cosine_every": 1})
    summary = train(config, tmp_path)
    assert summary["status"] == "done" and summary["env_steps"] == 160
    assert json.loads((tmp_path / "config.json").read_text()) == config.to_dict()
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert (tmp_path / "checkpoint" / "state.pt").exists()
    lines = run_records(tmp_path)
    evals = [r for r in lines if r["kind"] == "eval"]
    assert [r["env_step"] for r in evals] == [0, 40, 80, 120, 160]
    train_lines = [r for r in lines if r["kind"] == "train"]
    assert {"loss/simsiam", "loss/kl", "loss/inverse_dynamics", "loss/probe", "loss/actor", "kl_weight", "action_std", "action_mean_magnitude"} <= set(train_lines[0])
    assert train_lines[0]["action_std"] > config.behavior.actor_min_std
    assert train_lines[0]["kl_weight"] == pytest.approx(10**-config.kl.b)
    assert all(len(r["grad_cosine"]) == config.schedule.train_steps for r in train_lines)
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert progress["env_step"] == 160 and progress["total_env_steps"] == 160


def test_finished_run_is_not_trained_again(tiny_config, tmp_path):
    config = tiny_config("repo")
    first = train(config, tmp_path)
    size = (tmp_path / "metrics.jsonl").stat().st_size
    assert train(config, tmp_path) == first
    assert (tmp_path / "metrics.jsonl").stat().st_size == size


@pytest.mark.parametrize("method", ["minco", "dreamer", "repo"])
def test_same_seed_same_run_and_resume_after_crash_matches_uninterrupted(tiny_config, tmp_path, killed_and_resumed, method):
    config = tiny_config(method)
    train(config, tmp_path / "straight")
    reference = run_records(tmp_path / "straight")

    assert killed_and_resumed(config, tmp_path / "crashed") == reference


def test_stop_at_env_step_leaves_a_resumable_run(tiny_config, tmp_path):
    config = tiny_config("minco")
    assert train(config, tmp_path / "a", stop_at_env_step=40) is None
    assert not (tmp_path / "a" / "summary.json").exists()
    train(config, tmp_path / "a")
    train(config, tmp_path / "b")
    assert run_records(tmp_path / "a") == run_records(tmp_path / "b")


def test_non_finite_loss_names_the_loss_and_step_and_run_stays_resumable(tiny_config, tmp_path, monkeypatch):
    config = tiny_config("minco")
    monkeypatch.setattr(losses, "reward_loss", lambda *args: losses.torch.tensor(float("nan")))
    with pytest.raises(TrainingError, match=r"loss/reward is nan at agent step 0"):
        train(config, tmp_path)
    monkeypatch.undo()
    assert train(config, tmp_path)["status"] == "done"


def test_a_directory_of_another_config_is_refused(tiny_config, tmp_path):
    train(tiny_config("repo"), tmp_path, stop_at_env_step=40)
    with pytest.raises(ConfigError, match="different config.*kl.target_kl"):
        train(tiny_config("repo", **{"kl.target_kl": 1.0}), tmp_path)


def test_a_run_resumes_under_another_thread_count_and_records_it(tiny_config, tmp_path):
    threads_before = torch.get_num_threads()  # train() sets torch's process-wide thread count
    try:
        train(tiny_config("repo", threads=2), tmp_path, stop_at_env_step=40)
        assert train(tiny_config("repo", threads=1), tmp_path)["status"] == "done"
    finally:
        torch.set_num_threads(threads_before)
    assert json.loads((tmp_path / "config.json").read_text())["threads"] == 1


def test_prefetched_batches_train_the_same_run_which_resumes_under_either_setting(tiny_config, tmp_path, killed_and_resumed, monkeypatch):
    sampling_threads: set[str] = set()
    original_sample = SequenceReplay.sample

    def recording_sample(self, *args, **kwargs):
        sampling_threads.add(threading.current_thread().name)
        return original_sample(self, *args, **kwargs)

    monkeypatch.setattr(SequenceReplay, "sample", recording_sample)
    train(tiny_config("minco", **{"replay.prefetch": "off"}), tmp_path / "off")
    assert sampling_threads == {threading.current_thread().name}
    reference = run_records(tmp_path / "off")

    sampling_threads.clear()
    on = tiny_config("minco", **{"replay.prefetch": "on"})
    assert killed_and_resumed(on, tmp_path / "on") == reference
    assert any(name.startswith("minco-prefetch") for name in sampling_threads)

    train(tiny_config("minco", **{"replay.prefetch": "off"}), tmp_path / "switched", stop_at_env_step=40)
    train(on, tmp_path / "switched")
    assert run_records(tmp_path / "switched") == reference
    assert json.loads((tmp_path / "switched" / "config.json").read_text())["replay"]["prefetch"] == "on"
    assert "prefetch" not in tiny_config("minco").to_dict()["replay"]  # auto, the default, stays out of config.json
    assert config_hash(on.to_dict()) == config_hash(tiny_config("minco").to_dict())  # so a job is not trained again


def test_a_warmup_step_trains_model_and_value_but_not_the_actor(tiny_config, make_batch):
    config = tiny_config("minco")
    agent = Agent(config, 2, torch.device("cpu"))
    before = {name: value.clone() for name, value in agent.state_dict().items()}
    metrics = agent.train_step(agent.batch_to_device(vars(make_batch(steps=config.schedule.sequence_length))), 0, train_actor=False)
    changed = {name for name, value in agent.state_dict().items() if not torch.equal(value, before[name])}
    assert "loss/value" in metrics and "loss/model" in metrics and "loss/actor" not in metrics
    assert any(name.startswith("behavior.actor.") for name in before)
    assert not {name for name in changed if name.startswith("behavior.actor.")}
    assert {name for name in changed if name.startswith("behavior.value.")}
    assert {name for name in changed if name.startswith("world_model.encoder.")}


def test_model_warmup_is_one_train_line_before_the_policy_phase_and_resumes_exactly(tiny_config, tmp_path, killed_and_resumed):
    config = tiny_config("minco", **{"schedule.model_warmup_steps": 3})
    train(config, tmp_path / "straight")
    reference = run_records(tmp_path / "straight")
    train_lines = [record for record in reference if record["kind"] == "train"]
    assert train_lines[0]["phase"] == "warmup" and train_lines[0]["env_step"] == 0
    assert "loss/value" in train_lines[0] and "loss/actor" not in train_lines[0]
    assert not any("phase" in record for record in train_lines[1:])
    assert json.loads((tmp_path / "straight" / "config.json").read_text())["schedule"]["model_warmup_steps"] == 3
    assert killed_and_resumed(config, tmp_path / "crashed") == reference


def test_model_warmup_at_its_default_is_left_out_of_config_json(tiny_config):
    assert "model_warmup_steps" not in tiny_config("minco").to_dict()["schedule"]
    assert config_from_dict(tiny_config("minco").to_dict()).schedule.model_warmup_steps == 0


def test_the_random_preset_acts_uniformly_takes_no_gradient_step_and_resumes_exactly(tiny_config, tmp_path, killed_and_resumed):
    config = tiny_config("random")
    assert config.behavior.policy == "uniform_random" and config.to_dict()["behavior"]["policy"] == "uniform_random"
    summary = train(config, tmp_path / "straight")
    records = run_records(tmp_path / "straight")
    assert summary["status"] == "done" and not [record for record in records if record["kind"] == "train"]
    evals = [record for record in records if record["kind"] == "eval"]
    assert [record["env_step"] for record in evals] == [0, 40, 80, 120, 160]
    assert len({round(record["eval_return"], 6) for record in evals}) > 1
    state = torch.load(tmp_path / "straight" / "checkpoint" / "state.pt", weights_only=False)["agent"]
    torch.manual_seed(config.seed)  # as the run seeds itself before building its agent
    fresh = Agent(config, 2, torch.device("cpu")).state_dict()
    assert all(torch.equal(value, fresh[name]) for name, value in state.items())
    assert killed_and_resumed(config, tmp_path / "crashed") == records


# Settings of every other part of the trainer: the model, its losses, the optimisers, the
# imagination, the training cadence and the numeric precision.
UNREAD_BY_RANDOM = {
    "network.cnn_depth": 16,
    "network.hidden_size": 24,
    "kl.a": 8e-4,
    "kl.schedule": "constant",
    "loss.representation": "reconstruction",
    "behavior.horizon": 6,
    "behavior.action_entropy_scale": 0.01,
    "optim.model_lr": 1e-3,
    "schedule.train_every_env_steps": 40,
    "schedule.batch_size": 5,
    "schedule.model_warmup_steps": 3,
    "precision": "bf16",
}


def test_a_random_run_is_the_same_whatever_the_settings_it_does_not_read(tiny_config, tmp_path):
    assert not any(reads_setting("uniform_random", key) for key in UNREAD_BY_RANDOM)
    train(tiny_config("random"), tmp_path / "defaults")
    train(tiny_config("random", **UNREAD_BY_RANDOM), tmp_path / "changed")
    assert run_records(tmp_path / "changed") == run_records(tmp_path / "defaults")
    # and one it reads changes them
    train(tiny_config("random", **{"schedule.eval_episodes": 2}), tmp_path / "read")
    assert run_records(tmp_path / "read") != run_records(tmp_path / "defaults")


def test_a_minco_run_trains_on_state_frames(tiny_overrides, tmp_path):
    overrides = {**tiny_overrides, "network.encoder": "state_code", "env.options": {"state_frames": True}, "loss.probe_decoder": False}
    config = resolve_config("minco", "dmc:cartpole-balance", 0, overrides)
    train(config, tmp_path / "run")
    lines = finite_train_lines(tmp_path / "run", {"loss/reward", "loss/simsiam", "loss/inverse_dynamics"})
    assert json.loads((tmp_path / "run" / "config.json").read_text())["network"]["encoder"] == "state_code"
    assert len(lines) >= 2


@pytest.fixture
def minute_per_gradient_step(monkeypatch):
    """The run loop's clock moves one minute on each gradient step and at no other time, so a
    wall-clock budget ends a run at the same step on any machine; returns the steps counted."""
    clock = {"seconds": 0.0, "steps": 0}
    monkeypatch.setattr(run_module, "time", SimpleNamespace(monotonic=lambda: clock["seconds"]))
    original = Agent.train_step

    def timed(self, *args, **kwargs):
        clock["seconds"] += 60.0
        clock["steps"] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Agent, "train_step", timed)
    return clock


@pytest.mark.parametrize("prefetch", ["off", "on"])
def test_a_wall_clock_budget_ends_training_evaluates_once_more_and_counts_time_over_resumes(tiny_config, tmp_path, minute_per_gradient_step, prefetch):
    config = tiny_config("minco", **{"schedule.wall_clock_budget_minutes": 4.5, "replay.prefetch": prefetch})
    summary = train(config, tmp_path / "straight")
    # rounds of 2 steps at env steps 0 and 20; at 40 the first step passes 4.5 minutes and ends the round
    assert minute_per_gradient_step["steps"] == 5
    assert summary["stopped_by"] == "wall_clock_budget" and summary["env_steps"] == 42
    records = run_records(tmp_path / "straight")
    assert [r["env_step"] for r in records if r["kind"] == "eval"] == [0, 40, 42]
    assert records[-1]["kind"] == "eval"
    assert [r["env_step"] for r in records if r["kind"] == "train"] == [0, 20, 40]
    # the episode the clock ended after one agent step says so; the ones the environment ended do not
    episodes = [r for r in records if r["kind"] == "episode"]
    assert episodes[-1]["length"] == 1 and episodes[-1]["cut_by_budget"] is True
    assert not any("cut_by_budget" in r for r in episodes[:-1])
    assert train(config, tmp_path / "straight") == summary

    # stopped at the checkpoint of env step 40 (4 minutes spent), the resumed session has half a minute left
    assert train(config, tmp_path / "resumed", stop_at_env_step=40) is None
    assert minute_per_gradient_step["steps"] == 5 + 4
    assert train(config, tmp_path / "resumed")["env_steps"] == 42
    assert minute_per_gradient_step["steps"] == 5 + 5
    assert run_records(tmp_path / "resumed") == records


def test_without_a_wall_clock_budget_the_setting_stays_out_of_config_json(tiny_config):
    assert "wall_clock_budget_minutes" not in tiny_config("minco").to_dict()["schedule"]
    assert tiny_config("minco", **{"schedule.wall_clock_budget_minutes": 45}).to_dict()["schedule"]["wall_clock_budget_minutes"] == 45
