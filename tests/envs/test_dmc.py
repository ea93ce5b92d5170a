"""Standard DMC: shapes, action repeat, truncation, determinism, rendering paths, errors."""

from __future__ import annotations

import numpy as np
import pytest

from minco_cli.envs import EnvSettings, UnknownTaskError, make_env
from minco_cli.envs.dmc import TASKS
from minco_cli.envs.options import EnvOptionError

SHORT = 20  # environment steps: keeps episodes short except in the truncation test


def _settings(task: str, **options: object) -> EnvSettings:
    return EnvSettings(task=task, time_limit=SHORT, options=dict(options))


@pytest.mark.parametrize("task", TASKS)
def test_paper_tasks_reset_step_render(task: str) -> None:
    env = make_env(_settings(f"dmc:{task}"), seed=0)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (3, 64, 64) and observation.dtype == np.uint8
    observation, reward, terminated, truncated, _ = env.step(np.ones(env.action_dim))
    assert observation.shape == (3, 64, 64) and observation.dtype == np.uint8
    assert isinstance(reward, float) and not terminated and not truncated
    assert observation.std() > 0  # a real picture, not a blank buffer
    env.close()


def test_action_repeat_sums_rewards() -> None:
    repeated = make_env(EnvSettings(task="dmc:walker-walk", action_repeat=2, time_limit=SHORT), seed=3)
    single = make_env(EnvSettings(task="dmc:walker-walk", action_repeat=1, time_limit=SHORT), seed=3)
    repeated.reset(seed=3)
    single.reset(seed=3)
    action = np.full(repeated.action_dim, 0.5)
    summed = single.step(action)[1] + single.step(action)[1]
    assert repeated.step(action)[1] == pytest.approx(summed)
    assert summed > 0


def test_truncates_at_1000_environment_steps() -> None:
    env = make_env(EnvSettings(task="dmc:cartpole-swingup", options={"fast_render": True}), seed=0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(env.action_dim))[3] for _ in range(500)]
    assert flags[-1] and not any(flags[:-1])


def test_same_seed_same_frames() -> None:
    def rollout() -> list[np.ndarray]:
        env = make_env(_settings("dmc:cheetah-run"), seed=7)
        frames = [env.reset(seed=7)[0]]
        rng = np.random.default_rng(0)
        frames += [env.step(rng.uniform(-1, 1, env.action_dim))[0] for _ in range(3)]
        return frames

    first, second = rollout(), rollout()
    assert all(np.array_equal(a, b) for a, b in zip(first, second))
    env = make_env(_settings("dmc:cheetah-run"), seed=8)
    assert not np.array_equal(env.reset(seed=8)[0], first[0])


def test_faithful_render_equals_dm_control_default() -> None:
    env = make_env(_settings("dmc:walker-run"), seed=0).env
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.ones(env.action_dim))
        expected = env.physics.render(64, 64, camera_id=0).transpose(2, 0, 1)
        assert np.array_equal(env.render(), expected)


def test_fast_render_is_close_to_default() -> None:
    default = make_env(_settings("dmc:walker-walk"), seed=0)
    fast = make_env(_settings("dmc:walker-walk", fast_render=True), seed=0)
    difference = np.abs(default.reset(seed=0)[0].astype(int) - fast.reset(seed=0)[0]).mean()
    assert 0 < difference < 4


def test_any_dm_control_task_by_name() -> None:
    env = make_env(_settings("dmc:finger-spin"), seed=0)
    assert env.reset(seed=0)[0].shape == (3, 64, 64)


def test_repo_appearance_recolours_floor_and_dense_hopper_reward() -> None:
    stock = make_env(_settings("dmc:cartpole-swingup"), seed=0).reset(seed=0)[0]
    repo = make_env(_settings("dmc:cartpole-swingup", appearance="repo"), seed=0).reset(seed=0)[0]
    floor_rows = slice(56, 64)
    assert repo[2, floor_rows].mean() > stock[2, floor_rows].mean() + 40  # the blue checker
    sparse = make_env(_settings("dmc:hopper-stand"), seed=1).env
    dense = make_env(_settings("dmc:hopper-stand", hopper_dense_reward=True), seed=1).env
    sparse.reset(seed=1)
    dense.reset(seed=1)
    # Lying down: dm-control's sparse standing term is 0, the authors' margin makes it positive.
    for _ in range(60):
        sparse_reward, _, _ = sparse.step(np.zeros(sparse.action_dim))
        dense_reward, _, _ = dense.step(np.zeros(dense.action_dim))
    assert dense_reward > sparse_reward


def test_unknown_task_lists_close_matches() -> None:
    with pytest.raises(UnknownTaskError, match="dmc:walker-walk"):
        make_env(EnvSettings(task="dmc:walker-wlak"), seed=0)


def test_bad_option_names_the_option() -> None:
    with pytest.raises(EnvOptionError, match="fast_rendr"):
        make_env(_settings("dmc:walker-walk", fast_rendr=True), seed=0)
    with pytest.raises(EnvOptionError, match="exclude each other"):
        make_env(_settings("dmc:walker-walk", fast_render=True, dm_control_render=True), seed=0)
