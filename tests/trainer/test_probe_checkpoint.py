"""``scripts/probe_checkpoint.py``: each probe runs on a tiny run's checkpoint, reads what it says
it reads, trains only what it says it trains, and leaves the run on disk as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from script_modules import load_script

from minco_cli.trainer.run import train

probes = load_script("probe_checkpoint")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from conftest import TINY  # the trainer tests' tiny config
    from minco_cli.trainer.presets import resolve_config

    directory = tmp_path_factory.mktemp("probed") / "run"
    train(resolve_config("minco", "toy:reach", 0, {**TINY, "replay.storage": "memory"}), directory)
    return directory


def test_the_action_probe_rates_constant_actions_and_the_actor_from_early_and_late_states(run_dir):
    before = (run_dir / "checkpoint" / "state.pt").read_bytes()
    probe = probes.Probe(run_dir, {})
    result = probes.probe_actions(probe, early_below=5, late_from=10, sequences=4)
    assert set(result) == {"early", "late"}
    for returns in result.values():
        assert set(returns) == {"constant -1.0", "constant +0.0", "constant +1.0", "actor"}
        assert all(math.isfinite(value) for value in returns.values())
    assert (run_dir / "checkpoint" / "state.pt").read_bytes() == before


def test_the_reward_fit_probe_trains_a_fresh_world_model_with_the_changes(run_dir, capsys):
    probe = probes.Probe(run_dir, {"loss.scales.reward": 10.0})
    assert probe.config.loss.scales["reward"] == 10.0
    initial = [p.detach().clone() for p in probe.agent.world_model.parameters()]
    curve = probes.probe_reward_fit(probe, steps=4, every=2, readout=probes.readout_episodes(probe.config, episodes=4))
    assert [step for step, _ in curve] == [2, 4]
    readouts = [line for line in capsys.readouterr().out.splitlines() if "state read-out" in line]
    assert [line.split(":")[0] for line in readouts] == ["step 0", "step 2", "step 4"]  # untrained, then as it trains
    assert all("distance to target" in line for line in readouts)
    assert all(-1.0 <= correlation <= 1.0 for _, correlation in curve)
    assert any(not torch.equal(a, b) for a, b in zip(initial, probe.agent.world_model.parameters()))


def test_the_reward_fit_probe_can_continue_the_checkpoints_world_model_with_a_new_part(run_dir, capsys):
    probe = probes.Probe(run_dir, {"loss.embedding_prediction": True, "loss.scales.embedding_prediction": 1.0})
    saved = torch.load(run_dir / "checkpoint" / "state.pt", weights_only=False)
    fresh_head = [p.detach().clone() for p in probe.agent.world_model.embedding_predictor.parameters()]
    probe.load_world_model(allow_new_parts=True)
    assert "fresh parts (not in the checkpoint): ['embedding_predictor']" in capsys.readouterr().out
    for name, value in probe.agent.world_model.state_dict().items():
        if not name.startswith("embedding_predictor."):
            assert torch.equal(value, saved["agent"][f"world_model.{name}"]), name
    assert all(torch.equal(a, b) for a, b in zip(fresh_head, probe.agent.world_model.embedding_predictor.parameters()))
    assert probe.agent_step == saved["loop"]["agent_step"] > 0
    probes.probe_reward_fit(probe, steps=2, every=2, agent_step=probe.agent_step)
    assert "embedding_prediction" in capsys.readouterr().out  # the step's terms are printed
    # a change that drops a part of the checkpoint's model is refused, not silently half-loaded
    without_inverse_dynamics = probes.Probe(run_dir, {"loss.inverse_dynamics": "off"})
    with pytest.raises(SystemExit, match="drops parts of the checkpoint's world model"):
        without_inverse_dynamics.load_world_model(allow_new_parts=True)
    # and so is one that resizes a part, with the parameter and both shapes named
    wider_inverse_dynamics = probes.Probe(run_dir, {"network.inverse_hidden": 24})
    for load in (lambda: wider_inverse_dynamics.load_world_model(allow_new_parts=True), wider_inverse_dynamics.load_agent):
        with pytest.raises(SystemExit, match=r"resizes parts of the checkpoint's model.*inverse.* -> \(24,"):
            load()


def test_the_actor_probe_leaves_the_checkpointed_world_model_frozen(run_dir):
    probe = probes.Probe(run_dir, {})
    saved = torch.load(run_dir / "checkpoint" / "state.pt", weights_only=False)["agent"]
    actor_before = [p.detach().clone() for p in probe.agent.behavior.actor.parameters()]
    returns = probes.probe_actor(probe, steps=3, every=1, episodes=1)
    assert len(returns) == 1 and math.isfinite(returns[0])
    for name, value in probe.agent.world_model.state_dict().items():
        assert torch.equal(value, saved[f"world_model.{name}"]), name
    assert any(not torch.equal(a, b) for a, b in zip(actor_before, probe.agent.behavior.actor.parameters()))


def test_a_run_whose_replay_is_not_in_its_checkpoint_is_refused_by_name(tmp_path):
    from conftest import TINY
    from minco_cli.trainer.presets import resolve_config

    run_dir = tmp_path / "memmap"
    train(resolve_config("minco", "toy:reach", 0, {**TINY, "replay.storage": "memmap"}), run_dir)
    with pytest.raises(SystemExit, match="the probes need replay.storage: memory"):
        probes.Probe(run_dir, {})


def test_the_reward_action_probe_reads_the_model_and_fits_the_stored_rewards(run_dir):
    before = (run_dir / "checkpoint" / "state.pt").read_bytes()
    probe = probes.Probe(run_dir, {})
    result = probes.probe_reward_action(probe, sequences=4)
    assert set(result) == {"model", "data"}
    assert all(math.isfinite(value) for fit in result.values() for value in fit.values())
    assert (run_dir / "checkpoint" / "state.pt").read_bytes() == before


def test_the_data_fit_recovers_a_known_control_cost(run_dir):
    probe = probes.Probe(run_dir, {})
    size, rng = probe.replay.size, np.random.default_rng(0)
    actions = rng.uniform(-1, 1, probe.replay.actions[:size].shape).astype(np.float32)
    probe.replay.actions[:size] = actions
    # r_t+1 = 0.5 + 0.3 a - 0.2 a^2 (mean over dimensions): the fit must return 0.3 and -0.2
    probe.replay.rewards[:size] = 0.5 + 0.3 * actions.mean(-1) - 0.2 * (actions**2).mean(-1)
    fit = probes.reward_action_fit(probe)
    assert fit["slope"] == pytest.approx(0.3, abs=1e-4) and fit["curvature"] == pytest.approx(-0.2, abs=1e-4)


def test_the_open_loop_probe_imagines_with_the_actions_the_replay_took_next(run_dir, monkeypatch):
    before = (run_dir / "checkpoint" / "state.pt").read_bytes()
    fed: list[torch.Tensor] = []

    class Recorded(probes.ReplayedActions):
        def sample(self, latent):
            action = super().sample(latent)
            fed.append(action)
            return action

    monkeypatch.setattr(probes, "ReplayedActions", Recorded)
    probe = probes.Probe(run_dir, {})
    probe.load_agent()
    length, steps = probe.config.schedule.sequence_length, probe.config.behavior.horizon - 1
    batch = probe.batch(probe.replay.valid_starts(length)[:4], length)
    result = probes.open_loop(probe, batch, probes.filtered(probe, batch))
    step = result.start_step
    assert step == min(8, length - 2 - steps)
    # the first rollout gets the replay's actions after the start frame, one per imagined step
    assert torch.equal(torch.stack(fed[:steps]), batch.actions[step + 1 : step + 1 + steps])
    assert not torch.equal(torch.stack(fed[steps:]), batch.actions[step + 1 : step + 1 + steps])
    assert {len(result.posterior), len(result.own), len(result.random)} == {steps}
    assert result.stored_sum == pytest.approx(float(batch.rewards[step + 1 : step + 1 + steps].sum(0).mean()), rel=1e-5)
    assert all(math.isfinite(value) and value >= 0 for value in (result.own_sum_error, result.random_sum_error))
    assert (run_dir / "checkpoint" / "state.pt").read_bytes() == before


def test_open_loop_refuses_sequences_shorter_than_the_horizon_needs(run_dir):
    probe = probes.Probe(run_dir, {"behavior.horizon": 6})
    batch = probe.batch(probe.replay.valid_starts(6)[:2], 6)
    with pytest.raises(SystemExit, match="open-loop needs sequences of 7 steps"):
        probes.open_loop(probe, batch, probes.filtered(probe, batch))


def test_action_effect_measures_the_simulator_and_grows_with_the_action_repeat():
    from minco_cli.trainer.presets import resolve_config

    def effect(repeat: int):
        config = resolve_config("minco", "dmc:cartpole-balance", 0, {"env.action_repeat": repeat, "behavior.horizon": 6})
        return probes.action_effect(config, starts=6)

    short, long = effect(1), effect(8)
    assert short.steps == long.steps == 5
    # cartpole's reward lies in [0, 1] per control step
    assert 0.0 <= short.stored_sum <= 5 and 0.0 <= long.stored_sum <= 40
    # eight control steps per action move the cart further than one: the sums depend more on the actions
    assert 0.0 < short.random_difference < long.random_difference


def test_action_effect_refuses_a_task_without_a_simulator_state(run_dir):
    config = probes.changed_run_config(run_dir, {})
    with pytest.raises(SystemExit, match="dm-control task"):
        probes.action_effect(config, starts=2)


def test_fixed_policies_on_cartpole_balance_keep_the_pole_up_longest_by_doing_nothing():
    from minco_cli.trainer.presets import resolve_config

    config = resolve_config("minco", "dmc:cartpole-balance", 0, {"env.time_limit": 300})
    returns = probes.fixed_policy_returns(config, episodes=2)
    assert set(returns) == set(probes.FIXED_POLICIES)
    assert all(len(values) == 2 and all(0.0 <= value <= 300 for value in values) for values in returns.values())
    # a full push drives the cart off centre and drops the pole; no push keeps it balanced longest
    assert min(returns["zero"]) > max(returns["constant +1"])


def test_the_true_state_is_read_under_the_wrappers():
    from minco_cli.envs import make_env
    from minco_cli.trainer.presets import resolve_config

    toy = make_env(resolve_config("minco", "toy:reach", 0).env, seed=0)
    toy.reset(seed=1)
    names, state = probes.true_state(toy)
    assert names == ["x", "y", "distance to target"]
    assert state[2] == pytest.approx(np.linalg.norm(state[:2] - toy.env.target))
    cartpole = make_env(resolve_config("minco", "dmc:cartpole-balance", 0).env, seed=0)
    cartpole.reset(seed=1)
    names, state = probes.true_state(cartpole)
    # cart position, the pole's cosine and sine, and the two velocities
    assert names == ["position[0]", "position[1]", "position[2]", "velocity[0]", "velocity[1]"]
    assert state[1] ** 2 + state[2] ** 2 == pytest.approx(1.0)
    cartpole.close()


def test_the_ridge_readout_scores_a_linear_target_near_one_and_noise_near_zero():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(400, 6))
    targets = np.c_[features @ np.arange(1.0, 7.0) + 3.0, rng.normal(size=400)]
    scores = probes.ridge_readout(features, targets, ["linear", "noise"])
    assert scores["linear"] > 0.999
    assert abs(scores["noise"]) < 0.1


def test_the_ridge_readout_chooses_a_penalty_that_does_not_overfit_wide_features():
    # 300 rows of 250 features, one of which carries a noisy signal: a small fixed penalty fits the
    # noise columns and scores below zero on the held-out rows; the validated penalty does not
    rng = np.random.default_rng(1)
    features = rng.normal(size=(300, 250))
    targets = np.c_[features[:, 0] + 0.5 * rng.normal(size=300), rng.normal(size=300)]
    fixed = probes.ridge_scores(features[:225], targets[:225], features[225:], targets[225:], penalties=(0.1,))[0]
    assert fixed[0] < 0.0 and fixed[1] < -1.0
    scores = probes.ridge_readout(features, targets, ["signal", "noise"])
    assert scores["signal"] > 0.4
    assert scores["noise"] > -0.1


def test_the_state_readout_scores_each_state_variable_on_held_out_steps(run_dir):
    before = (run_dir / "checkpoint" / "state.pt").read_bytes()
    probe = probes.Probe(run_dir, {})
    probe.load_agent()
    episodes = probes.readout_episodes(probe.config, episodes=4)
    assert episodes.frames.shape[:2] == episodes.actions.shape[:2] == episodes.states.shape[:2]
    assert episodes.frames.shape[0] == 4 and not episodes.actions[:, 0].any()  # no action before the first frame
    scores = probes.state_readout(probe.agent, episodes)
    assert list(scores) == ["latent", "embedding"]
    for by_variable in scores.values():
        assert list(by_variable) == ["x", "y", "distance to target"]
        assert all(math.isfinite(score) and score <= 1.0 for score in by_variable.values())
    assert (run_dir / "checkpoint" / "state.pt").read_bytes() == before


def test_readout_magnitudes_are_a_second_set_of_variables():
    episodes = probes.ReadoutEpisodes(np.zeros((2, 3, 4, 4, 3), np.uint8), np.zeros((2, 3, 1)), np.array([[[-1.0, 2.0]] * 3] * 2), ["x", "v"])
    with_magnitudes = episodes.with_magnitudes()
    assert with_magnitudes.names == ["x", "v", "|x|", "|v|"]
    assert with_magnitudes.states[0, 0].tolist() == [-1.0, 2.0, 1.0, 2.0]
    assert with_magnitudes.frames is episodes.frames and episodes.names == ["x", "v"]


def test_the_principal_component_readout_finds_a_target_only_in_a_low_variance_direction():
    # 20 features: 4 loud ones (variance 100) and 16 quiet ones (variance 1); the target is the
    # last quiet feature, so the top 4 components cannot read it and all 20 can
    rng = np.random.default_rng(2)
    features = rng.normal(size=(800, 20)) * np.r_[np.full(4, 10.0), np.ones(16)]
    targets = features[:, -1:] + 0.1 * rng.normal(size=(800, 1))
    result = probes.principal_component_readout(features, targets, ["quiet"], counts=(4, 20))
    loud_share, loud_scores = result[4]
    all_share, all_scores = result[20]
    assert 0.9 < loud_share < 0.97 and all_share == pytest.approx(1.0)
    assert abs(loud_scores["quiet"]) < 0.05
    assert all_scores["quiet"] > 0.95


def test_the_components_option_takes_comma_separated_positive_counts():
    assert probes.parse_counts("16,64, 256") == (16, 64, 256)
    assert probes.parse_counts("") == ()
    for bad in ("16,x", "0,4"):
        with pytest.raises(SystemExit, match="--components"):
            probes.parse_counts(bad)


def test_the_frame_fit_teaches_a_fresh_encoder_the_toy_position_from_one_frame():
    from conftest import TINY
    from minco_cli.trainer.presets import resolve_config

    # the paper's encoder width: the tiny one needs more than 40 steps to learn the position
    config = resolve_config("minco", "toy:reach", 0, {**TINY, "network.cnn_depth": 32, "network.embedding_size": 1024})
    episodes = probes.readout_episodes(config, episodes=8)
    curve = probes.frame_fit(config, episodes, steps=40, every=20, batch_size=64)
    assert [step for step, _ in curve] == [0, 20, 40]
    untrained, trained = curve[0][1], curve[-1][1]
    assert list(trained) == ["x", "y", "distance to target"]
    # held-out episodes: the head learns the point's position, not the fitted frames by heart
    assert trained["x"] > 0.5 and trained["distance to target"] > 0.5
    assert trained["x"] > untrained["x"] + 0.5
