"""Probes of a checkpointed run, for finding out why an agent does not learn (how the account of
the DMC check's failures in ``docs/learning-check-dmc.md`` was measured). Each reads ``RUN_DIR/checkpoint/state.pt``
(its replay must be in it: ``replay.storage: memory``) and changes nothing on disk.

- ``actions``: the world model's imagined lambda-returns from replay states early in an episode
  (by default the 9th frame of sequences that start an episode) and late in one, for constant actions and for the run's actor: does the model rate what the
  actor does above doing nothing?
- ``reward-fit``: a fresh agent of the run's config (``--set`` changes it) trains its world model
  on the checkpoint's replay, the last stored episode held out, and prints the held-out correlation
  of predicted and true rewards (and on it the slope and curvature of ``reward-action`` and the
  summed errors of ``open-loop``): how fast does the latent learn the reward? With
  ``--readout-episodes N`` it also prints ``state-readout``'s scores of the fresh model as it trains
  (from step 0, the untrained weights): how fast does the latent learn the state? With
  ``--from-checkpoint`` the world model starts from the checkpoint's instead (parts the ``--set``
  changes add start fresh) and trains at the checkpoint's agent step: what does a change do to a
  model that has trained? (Its "held-out" episode is then one the checkpoint has trained on, so the
  reward correlation is no longer held out; the state read-out's episodes still are.)
- ``reward-action``: the model's predicted reward one imagined step after a constant action, from
  replay states, against a least-squares fit of the stored rewards on the action (with the previous
  reward standing in for the state): does the reward head know what an action costs?
- ``open-loop``: from replay states, the checkpoint's model imagines the horizon's steps with the
  actions the replay took next and with uniformly random ones, and compares each imagined
  step's reward with the stored one: does the model's imagination depend on the actions?
- ``actor``: a fresh actor and value of the run's config trained on the checkpoint's frozen world
  model, then evaluated on the real environment: where does behaviour learning go on that model?
- ``action-effect`` (DMC tasks; reads only the run's config): the same comparison as ``open-loop``
  made on the simulator itself, from states a uniformly random policy reaches: the figures a
  perfect model would print there, i.e. how much the horizon's rewards depend on the actions at all;
  and the returns of fixed policies (zero, a small and a full constant push, uniformly random).
- ``state-readout`` (toy and DMC tasks): a ridge regression from the checkpoint's filtered latent,
  and one from the encoder's embedding of the frame alone, to the simulator's true state (the toy
  point's x, y and distance to the target; a DMC task's state observation), on episodes of
  uniformly random actions, scored on held-out steps: does the latent encode the state the policy
  needs, or only what the reward needs, and does the encoder see what the latent lacks? With
  ``--magnitudes`` it also reads each variable's magnitude: has the latent kept a value's size and dropped its sign?
  With ``--components 16,64,256`` it also reads the state from the embedding's top k principal
  components: does a variable lie in the embedding's high-variance directions, which a loss on the
  embedding (a cosine, a squared error) weighs most, or in its low-variance ones?
- ``frame-fit`` (toy and DMC tasks; reads only the run's config): a fresh encoder of the run's
  architecture trained by plain regression on the true state of ``state-readout``'s episodes, scored
  on held-out episodes: how fast could the encoder learn the state from one frame with a direct
  teacher, the ceiling the world model's losses teach it against?
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minco_cli.envs import make_env
from minco_cli.envs.dmc import DMCEnv
from minco_cli.envs.registry import parse_task_id
from minco_cli.runner.overrides import parse_assignments
from minco_cli.trainer import losses as L
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.branches import BranchState, Policy
from minco_cli.trainer.config import RunConfig, config_from_dict, set_dotted
from minco_cli.trainer.networks import Encoder
from minco_cli.trainer.replay import SequenceReplay
from minco_cli.trainer.rssm import Rollout
from minco_cli.trainer.run import load_run_config
from minco_cli.trainer.world_model import Batch, preprocess


class ConstantPolicy:
    """Every imagined action is ``value`` in every dimension."""

    def __init__(self, value: float, action_dim: int) -> None:
        self.value, self.action_dim = value, action_dim

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        return torch.full((*latent.shape[:-1], self.action_dim), self.value, device=latent.device)


class ReplayedActions:
    """The k-th imagined action is ``actions[k]`` (steps x sequences x action dims)."""

    def __init__(self, actions: torch.Tensor) -> None:
        self.actions, self.taken = actions, 0

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        action = self.actions[self.taken]
        self.taken += 1
        return action


def changed_run_config(run_dir: Path, changes: dict[str, Any]) -> RunConfig:
    """The run's config with ``changes`` (dotted keys) applied."""
    tree = load_run_config(run_dir).settings_tree()
    for key, value in changes.items():
        set_dotted(tree, key, value)
    return config_from_dict(tree)


def refuse_reshaped_parts(module: torch.nn.Module, state: dict[str, torch.Tensor]) -> None:
    """Exit with the parameters whose shape in ``module`` (built from the changed config) differs
    from the checkpoint's ``state``: a ``--set`` that resizes a part cannot load the checkpoint."""
    own = module.state_dict()
    reshaped = [f"{key} {tuple(state[key].shape)} -> {tuple(own[key].shape)}" for key in state if key in own and own[key].shape != state[key].shape]
    if reshaped:
        listed = "; ".join(reshaped[:3]) + (f"; and {len(reshaped) - 3} more" if len(reshaped) > 3 else "")
        raise SystemExit(f"the changed config resizes parts of the checkpoint's model (checkpoint -> config): {listed}; drop the --set that resizes them")


class Probe:
    """A run's config (with changes), a fresh agent of it and the checkpoint's replay."""

    def __init__(self, run_dir: Path, changes: dict[str, Any]) -> None:
        self.config: RunConfig = changed_run_config(run_dir, changes)
        self.checkpoint = torch.load(run_dir / "checkpoint" / "state.pt", map_location="cpu", weights_only=False)
        replay_state = self.checkpoint["replay"]
        if "arrays" not in replay_state:
            raise SystemExit(f"{run_dir}: its checkpoint holds no replay rows (replay.storage: memmap); the probes need replay.storage: memory")
        if replay_state["position"] != replay_state["size"]:
            raise SystemExit(f"{run_dir}: its replay has evicted rows (replay.capacity); the probes need the whole run's replay")
        arrays = replay_state["arrays"]
        self.action_dim = arrays["actions"].shape[-1]
        # within_episode: the probes' sequences never cross an episode, so each starts where it says
        self.replay = SequenceReplay(len(arrays["frames"]) + 1, arrays["frames"].shape[1:], self.action_dim, "memory", sampling="within_episode")
        self.replay.load_state_dict(replay_state)
        torch.manual_seed(self.config.seed)
        self.agent = Agent(self.config, self.action_dim, torch.device("cpu"))
        self.episode_ids = self.replay.episode_ids[: self.replay.size]
        starts = np.flatnonzero(np.r_[True, self.episode_ids[1:] != self.episode_ids[:-1]])
        rows = np.arange(len(self.episode_ids))
        self.position = rows - starts[np.searchsorted(starts, rows, "right") - 1]  # each row's step in its episode

    def load_world_model(self, allow_new_parts: bool = False) -> None:
        """The checkpoint's world model; with ``allow_new_parts`` parts the changed config adds keep their fresh weights."""
        prefix = "world_model."
        state = {key[len(prefix) :]: value for key, value in self.checkpoint["agent"].items() if key.startswith(prefix)}
        refuse_reshaped_parts(self.agent.world_model, state)
        if not allow_new_parts:
            self.agent.world_model.load_state_dict(state)
            return
        result = self.agent.world_model.load_state_dict(state, strict=False)
        if result.unexpected_keys:
            raise SystemExit(f"the changed config drops parts of the checkpoint's world model: {result.unexpected_keys}")
        if result.missing_keys:
            print(f"fresh parts (not in the checkpoint): {sorted({key.split('.')[0] for key in result.missing_keys})}")

    @property
    def agent_step(self) -> int:
        return int(self.checkpoint["loop"]["agent_step"])

    def load_agent(self) -> None:
        refuse_reshaped_parts(self.agent, self.checkpoint["agent"])
        self.agent.load_state_dict(self.checkpoint["agent"])

    def sequence_starts(self, length: int, keep: np.ndarray) -> np.ndarray:
        """Rows where a sequence of ``length`` stays in one episode and ``keep`` holds at its start."""
        starts = self.replay.valid_starts(length)
        return starts[keep[starts]]

    def batch(self, starts: np.ndarray, length: int) -> Batch:
        return self.agent.batch_to_device(self.replay.sequences(starts, length))


def random_sequences(probe: Probe, sequences: int) -> Batch:
    """``sequences`` replay sequences of the run's length, drawn with a fixed seed."""
    length = probe.config.schedule.sequence_length
    return probe.batch(np.random.default_rng(0).choice(probe.replay.valid_starts(length), sequences), length)


def correlation(predicted: torch.Tensor, stored: torch.Tensor) -> float:
    """Pearson correlation of two reward tensors of the same shape."""
    return float(np.corrcoef(predicted.flatten().numpy(), stored.flatten().numpy())[0, 1])


def filtered(probe: Probe, batch: Batch) -> dict[str, Rollout]:
    """The world model's filtered latents of the batch's sequences (no gradient)."""
    with torch.no_grad():
        return probe.agent.world_model.losses(batch, 0).rollouts


def start_states(probe: Probe, rollouts: dict[str, Rollout], step: int) -> dict[str, BranchState]:
    """The imagined branches' filtered states of frame ``step + 1`` (at most the sequences' last but one)."""
    model = probe.agent.world_model
    step = min(step, len(next(iter(rollouts.values())).belief) - 1)
    return {name: BranchState(r.belief[step], r.state[step]) for name, r in rollouts.items() if name in model.imagined_branches()}


def imagined_returns(probe: Probe, batch: Batch, policies: dict[str, Policy], step: int) -> dict[str, float]:
    """Mean lambda-return of each policy's imagination from the filtered state of frame ``step + 1`` of the sequences."""
    model, behavior, settings = probe.agent.world_model, probe.agent.behavior, probe.config.behavior
    start = start_states(probe, filtered(probe, batch), step)
    with torch.no_grad():
        returns = {}
        for name, policy in policies.items():
            torch.manual_seed(0)
            trajectory = model.imagine(start, policy, settings.horizon - 1)
            values = behavior.value(behavior.features(trajectory.policy_latent))
            lambda_returns = L.lambda_returns(trajectory.reward[:-1], values[:-1], values[-1], settings.gamma, settings.lambda_)
            returns[name] = float(lambda_returns[0].mean())
    return returns


def probe_actions(probe: Probe, early_below: int, late_from: int, sequences: int) -> dict[str, dict[str, float]]:
    probe.load_agent()
    length, step = probe.config.schedule.sequence_length, 8
    policies: dict[str, Policy] = {f"constant {value:+.1f}": ConstantPolicy(value, probe.action_dim) for value in (-1.0, 0.0, 1.0)}
    policies["actor"] = probe.agent.behavior.actor
    rng = np.random.default_rng(0)
    result = {}
    for label, keep in (("early", probe.position < early_below), ("late", probe.position >= late_from)):
        starts = probe.sequence_starts(length, keep)
        if len(starts) == 0:
            raise SystemExit(f"no stored sequence of {length} steps starts {label} in an episode")
        result[label] = imagined_returns(probe, probe.batch(rng.choice(starts, sequences), length), policies, step)
        print(f"{label} states: " + ", ".join(f"{name} {value:.2f}" for name, value in result[label].items()))
    return result


def reward_action_fit(probe: Probe) -> dict[str, float]:
    """Least squares of each stored reward r_t+1 on 1, mean(a_t), mean(a_t^2) and r_t (the state's stand-in),
    over the replay's transitions whose previous reward is in the same episode."""
    size = probe.replay.size
    actions, rewards = probe.replay.actions[:size], probe.replay.rewards[:size]
    ids, last = probe.episode_ids, probe.replay.is_last[:size].astype(bool)
    rows = np.flatnonzero(~last[1:] & (ids[1:] == ids[:-1])) + 1
    design = np.stack([np.ones(len(rows)), actions[rows].mean(-1), (actions[rows] ** 2).mean(-1), rewards[rows - 1]], 1)
    coefficients = np.linalg.lstsq(design, rewards[rows], rcond=None)[0]
    return {"slope": float(coefficients[1]), "curvature": float(coefficients[2])}


ACTION_GRID = (-1.0, -0.5, 0.0, 0.5, 1.0)


def one_step_rewards(probe: Probe, rollouts: dict[str, Rollout], step: int = 8) -> dict[float, float]:
    """The model's mean predicted reward one imagined step after each constant action of ``ACTION_GRID``,
    from the filtered state of frame ``step + 1`` of the sequences (``rollouts``, from :func:`filtered`)."""
    model, start = probe.agent.world_model, start_states(probe, rollouts, step)
    # the same noise for every action, without reseeding the caller's generator (reward-fit trains on)
    with torch.no_grad(), torch.random.fork_rng():
        rewards = {}
        for value in ACTION_GRID:
            torch.manual_seed(0)
            rewards[value] = float(model.imagine(start, ConstantPolicy(value, probe.action_dim), 1).reward[0].mean())
    return rewards


def slope_and_curvature(rewards: dict[float, float]) -> dict[str, float]:
    """(r(1) - r(-1)) / 2 and (r(1) + r(-1)) / 2 - r(0): a quadratic's linear and square coefficients."""
    return {"slope": (rewards[1.0] - rewards[-1.0]) / 2, "curvature": (rewards[1.0] + rewards[-1.0]) / 2 - rewards[0.0]}


def probe_reward_action(probe: Probe, sequences: int) -> dict[str, dict[str, float]]:
    """The checkpoint's one-step rewards for constant actions (over ``sequences`` replay states), their
    slope and curvature beside the stored rewards' (:func:`reward_action_fit`)."""
    probe.load_agent()
    batch = random_sequences(probe, sequences)
    rewards = one_step_rewards(probe, filtered(probe, batch))
    result = {"model": slope_and_curvature(rewards), "data": reward_action_fit(probe)}
    print("model's one-step reward: " + ", ".join(f"a={value:+.1f} {reward:.3f}" for value, reward in rewards.items()))
    for source, fit in result.items():
        print(f"{source}: slope {fit['slope']:+.3f} curvature {fit['curvature']:+.3f}")
    return result


def held_out_correlation(probe: Probe, batch: Batch, rollouts: dict[str, Rollout]) -> float:
    """Correlation of the rewards predicted from the batch's filtered latents (``rollouts``) with the stored ones."""
    with torch.no_grad():
        return correlation(probe.agent.world_model.reward_prediction(rollouts), batch.rewards[:-1])


def print_readout(step: int, scores: dict[str, dict[str, float]]) -> None:
    """One line of :func:`state_readout`'s scores: each variable's latent / embedding R^2."""
    print(f"step {step}: state read-out R^2 (latent / embedding) " + ", ".join(
        f"{name} {scores['latent'][name]:.2f} / {scores['embedding'][name]:.2f}" for name in scores["latent"]), flush=True)


def probe_reward_fit(
    probe: Probe, steps: int, every: int, readout: ReadoutEpisodes | None = None, agent_step: int = 0
) -> list[tuple[int, float]]:
    """Train the probe's world model (fresh, unless loaded) on the replay (the last episode held out)
    at ``agent_step`` (the KL weight's step) and print, every ``every`` steps, how well it predicts
    the held-out rewards; with ``readout`` episodes also the :func:`state_readout` of the model (at
    step 0 too: what the weights hold before this training)."""
    length, batch_size = probe.config.schedule.sequence_length, probe.config.schedule.batch_size
    ids = probe.episode_ids
    train_starts = probe.sequence_starts(length, ids != ids.max())
    held_out = probe.sequence_starts(length, ids == ids.max())[:: max(1, length // 8)][:64]
    held_out_batch, rng, curve = probe.batch(held_out, length), np.random.default_rng(0), []
    if readout is not None:
        print_readout(0, state_readout(probe.agent, readout))
    for step in range(1, steps + 1):
        metrics = probe.agent.train_step(probe.batch(rng.choice(train_starts, batch_size), length), agent_step, train_actor=False)
        if step % every == 0:
            rollouts = filtered(probe, held_out_batch)  # once for both figures
            curve.append((step, held_out_correlation(probe, held_out_batch, rollouts)))
            action_fit = slope_and_curvature(one_step_rewards(probe, rollouts))
            imagined = open_loop(probe, held_out_batch, rollouts)
            print(f"step {step}: held-out reward correlation {curve[-1][1]:.3f}, one-step reward's slope "
                  f"{action_fit['slope']:+.3f} and curvature {action_fit['curvature']:+.3f} in the action, open-loop "
                  f"sum error {imagined.own_sum_error:.2f} (random actions {imagined.random_sum_error:.2f}); this step's terms: "
                  + ", ".join(f"{name[len('loss/'):]} {value:.3f}" for name, value in metrics.items() if name.startswith("loss/")), flush=True)
            if readout is not None:
                print_readout(step, state_readout(probe.agent, readout))
    return curve


@dataclass(frozen=True)
class OpenLoop:
    """:func:`open_loop`'s figures. Per imagined step k (1 to horizon - 1): the correlation with the
    stored reward of the filtered prediction (``posterior``), of the imagination with the actions the
    replay took (``own``) and with uniformly random actions (``random``: a model whose imagination
    reads the actions predicts worse with them). Over the steps: the mean absolute error of the
    imagined rewards' sum, for both, and the stored sum's mean."""

    start_step: int  # imagination starts from the filtered state of frame start_step + 1
    posterior: list[float]
    own: list[float]
    random: list[float]
    own_sum_error: float
    random_sum_error: float
    stored_sum: float


def open_loop(probe: Probe, batch: Batch, rollouts: dict[str, Rollout]) -> OpenLoop:
    """Imagine the horizon's steps from the 9th frame (earlier in short sequences) with the replay's next
    actions and with random ones, and score each against the stored rewards (see :class:`OpenLoop`)."""
    length, steps = len(batch.rewards), probe.config.behavior.horizon - 1
    step = min(8, length - 2 - steps)  # the 9th frame where the sequences are long enough
    if step < 0:
        raise SystemExit(f"open-loop needs sequences of {steps + 2} steps (schedule.sequence_length is {length})")
    model, start = probe.agent.world_model, start_states(probe, rollouts, step)
    # from frame step + 1, action a_(step+1) leads to reward r_(step+1): imagined step k scores r_(step+k)
    taken, stored = batch.actions[step + 1 : step + 1 + steps], batch.rewards[step + 1 : step + 1 + steps]
    uniform = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, taken.shape), dtype=taken.dtype)
    with torch.no_grad(), torch.random.fork_rng():
        imagined = []
        for actions in (taken, uniform):
            torch.manual_seed(0)
            imagined.append(model.imagine(start, ReplayedActions(actions), steps).reward[:steps])
        posterior = model.reward_prediction(rollouts)[step + 1 : step + 1 + steps]
    def per_step(rewards: torch.Tensor) -> list[float]:
        return [correlation(rewards[k], stored[k]) for k in range(steps)]

    def sum_error(rewards: torch.Tensor) -> float:
        return float((rewards.sum(0) - stored.sum(0)).abs().mean())

    own, uniform_rewards = imagined
    return OpenLoop(step, per_step(posterior), per_step(own), per_step(uniform_rewards), sum_error(own), sum_error(uniform_rewards), float(stored.sum(0).mean()))


def probe_open_loop(probe: Probe, sequences: int) -> OpenLoop:
    """:func:`open_loop` on ``sequences`` replay sequences with the checkpoint's model, printed."""
    probe.load_agent()
    batch = random_sequences(probe, sequences)
    result = open_loop(probe, batch, filtered(probe, batch))
    print("imagined step: reward correlation of the filtered prediction / imagination with the replay's actions / with random actions")
    for k, (posterior, own, uniform) in enumerate(zip(result.posterior, result.own, result.random), 1):
        print(f"{k:>2}: {posterior:.2f} / {own:.2f} / {uniform:.2f}")
    print(f"summed over {len(result.own)} steps, mean absolute error: replay's actions {result.own_sum_error:.3f}, "
          f"random {result.random_sum_error:.3f} (stored sum {result.stored_sum:.3f})")
    return result


@dataclass(frozen=True)
class ActionEffect:
    """:func:`action_effect`'s figures, means over the start states, for sums over the steps."""

    steps: int
    stored_sum: float  # rewards of the actions taken next (uniformly random, as the replay's prefill)
    random_difference: float  # |that sum - the sum under other uniformly random actions|
    zero_minus_taken: float  # the sum under zero actions minus the sum of the actions taken


def simulator(config: RunConfig) -> DMCEnv:
    """The run's dm-control task without its pixels (rewards and dynamics are the distracted task's too)."""
    suite, task = parse_task_id(config.env.task)
    if suite not in ("dmc", "dmc_distracted"):
        raise SystemExit(f"action-effect needs a dm-control task (env.task is {config.env.task!r})")
    return DMCEnv(task, config.env.image_size, config.seed)


FIXED_POLICIES: dict[str, Callable[[np.random.Generator, int], np.ndarray]] = {
    "zero": lambda rng, dim: np.zeros(dim),
    "constant +0.05": lambda rng, dim: np.full(dim, 0.05),
    "constant +1": lambda rng, dim: np.ones(dim),
    "uniform random": lambda rng, dim: rng.uniform(-1, 1, dim),
}


def fixed_policy_returns(config: RunConfig, episodes: int) -> dict[str, list[float]]:
    """Returns of :data:`FIXED_POLICIES` on the run's DMC task (no rendering), episodes of
    ``env.time_limit`` steps at ``env.action_repeat``, started as the learning check's random baseline."""
    env, repeat = simulator(config), config.env.action_repeat
    returns: dict[str, list[float]] = {}
    try:
        for name, policy in FIXED_POLICIES.items():
            rng = np.random.default_rng(config.seed)
            returns[name] = []
            for episode in range(episodes):
                env.reset(seed=10_000 + episode)
                total = 0.0
                for _ in range(config.env.time_limit // repeat):
                    action = policy(rng, env.action_dim)
                    total += sum(env.step(action)[0] for _ in range(repeat))
                returns[name].append(total)
    finally:
        env.close()
    return returns


def action_effect(config: RunConfig, starts: int, others: int = 3) -> ActionEffect:
    """On the run's DMC task (no rendering), from ``starts`` states that uniformly random actions reach
    at uniformly drawn points of an episode, the horizon's summed rewards (``behavior.horizon - 1``
    agent steps at ``env.action_repeat``) under the random actions taken next, ``others`` other random
    sequences and zero actions: what ``open-loop`` would print for a perfect model."""
    env = simulator(config)
    steps, repeat, rng = config.behavior.horizon - 1, config.env.action_repeat, np.random.default_rng(0)

    def summed_reward(state: np.ndarray, actions: np.ndarray) -> float:
        with env.physics.reset_context():
            env.physics.set_state(state)
        return sum(env.step(action)[0] for action in actions for _ in range(repeat))

    def uniform() -> np.ndarray:
        return rng.uniform(-1, 1, (steps, env.action_dim))

    taken_sums, differences, zero_differences = [], [], []
    try:
        for _ in range(starts):
            env.reset(seed=int(rng.integers(2**31)))
            for _ in range(rng.integers(0, max(1, config.env.time_limit - steps * repeat))):
                env.step(rng.uniform(-1, 1, env.action_dim))
            state = env.physics.get_state().copy()
            taken = summed_reward(state, uniform())
            taken_sums.append(taken)
            differences += [abs(taken - summed_reward(state, uniform())) for _ in range(others)]
            zero_differences.append(summed_reward(state, np.zeros((steps, env.action_dim))) - taken)
    finally:
        env.close()
    return ActionEffect(steps, float(np.mean(taken_sums)), float(np.mean(differences)), float(np.mean(zero_differences)))


def probe_action_effect(config: RunConfig, starts: int, episodes: int) -> ActionEffect:
    """:func:`action_effect`, printed as ``open-loop`` prints its summed errors, and the returns of
    :func:`fixed_policy_returns` over ``episodes`` episodes."""
    effect = action_effect(config, starts)
    print(f"{config.env.task} at action repeat {config.env.action_repeat}, {effect.steps} steps from {starts} states "
          f"a random policy reaches: stored sum {effect.stored_sum:.3f}; a perfect model's summed error with the "
          f"actions taken 0, with random actions {effect.random_difference:.3f}; zero actions minus those taken "
          f"{effect.zero_minus_taken:+.3f}")
    for name, returns in fixed_policy_returns(config, episodes).items():
        print(f"{name} policy: return {np.mean(returns):.1f} +- {np.std(returns):.1f} ({episodes} episodes)")
    return effect


def true_state(env: Any) -> tuple[list[str], np.ndarray]:
    """The names and values of the simulator state under an environment's wrappers (each keeps the
    one it wraps as ``env``): the toy point's position and distance to the target, or a DMC task's
    state observation (:meth:`DMCEnv.state_observation`)."""
    while not hasattr(env, "position") and not hasattr(env, "state_observation"):
        if not hasattr(env, "env"):
            raise SystemExit("state-readout needs a toy or dm-control task")
        env = env.env
    if hasattr(env, "position"):
        position = env.position
        return ["x", "y", "distance to target"], np.r_[position, np.linalg.norm(position - env.target)]
    observation = env.state_observation()
    names = [f"{key}[{index}]" for key, values in observation.items() for index in range(len(values))]
    return names, np.concatenate(list(observation.values()))


RIDGE_PENALTIES = (0.1, 1.0, 10.0, 1e2, 1e3, 1e4, 1e5)
FIT_SHARE = 0.75  # the read-outs fit on the first 3/4 of the rows (or episodes) and score on the rest


def r_squared(predicted: np.ndarray, target: np.ndarray) -> np.ndarray:
    """R^2 per column (1: perfect, 0: no better than the column's mean; NaN where the target is constant)."""
    spread = ((target - target.mean(0)) ** 2).sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(spread > 0, 1.0 - ((predicted - target) ** 2).sum(0) / spread, np.nan)


def ridge_scores(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray, penalties: tuple[float, ...]) -> np.ndarray:
    """R^2 on the test rows, one row per penalty and one column per target, of ridge regressions with
    an unpenalised intercept fitted on the train rows, the features standardised with the train
    rows' statistics (the Gram matrix is formed once for all penalties)."""
    mean, scale = train_x.mean(0), train_x.std(0) + 1e-8
    train_z, test_z, target_mean = (train_x - mean) / scale, (test_x - mean) / scale, train_y.mean(0)
    gram, cross, identity = train_z.T @ train_z, train_z.T @ (train_y - target_mean), np.eye(train_z.shape[1])
    return np.array([
        r_squared(test_z @ np.linalg.solve(gram + penalty * identity, cross) + target_mean, test_y) for penalty in penalties
    ])


def ridge_readout(features: np.ndarray, targets: np.ndarray, names: list[str], penalties: tuple[float, ...] = RIDGE_PENALTIES) -> dict[str, float]:
    """Held-out R^2 per target column (1 is a perfect read-out, 0 no better than the mean) of a ridge
    regression fitted on the first 3/4 of the rows and scored on the rest. Each column's penalty is
    the one of ``penalties`` that scores best when the first 3/4 of the fitted rows fit and the rest
    of them validate: a fixed penalty overfits wide features (a 1,024-wide embedding on a few
    thousand frames) and scores them below zero on frames with other backgrounds."""
    fit = int(FIT_SHARE * len(features))
    inner = int(FIT_SHARE * fit)
    validation = ridge_scores(features[:inner], targets[:inner], features[inner:fit], targets[inner:fit], penalties)
    chosen = np.nan_to_num(validation, nan=-np.inf).argmax(0)
    held_out = ridge_scores(features[:fit], targets[:fit], features[fit:], targets[fit:], penalties)
    return {name: float(held_out[choice, column]) for column, (name, choice) in enumerate(zip(names, chosen))}


@dataclass(frozen=True)
class ReadoutEpisodes:
    """Episodes of uniformly random actions for :func:`state_readout`, cut to the shortest one's
    length T: the frames (E, T, H, W, C), the action that led to each frame (E, T, A; zero before
    the first) and :func:`true_state` at each frame (E, T, S) with its names."""

    frames: np.ndarray
    actions: np.ndarray
    states: np.ndarray
    names: list[str]

    @property
    def state_rows(self) -> np.ndarray:
        """The true states as rows (E * T, S), episode-major, as :func:`readout_features`'s rows."""
        return self.states.reshape(-1, self.states.shape[-1])

    def with_magnitudes(self) -> ReadoutEpisodes:
        """The same episodes with each state variable's magnitude ``|name|`` as a further variable: a
        latent that reads ``|v|`` and not ``v`` holds how far from zero v is, not its sign."""
        magnitudes = np.abs(self.states)
        return replace(self, states=np.concatenate([self.states, magnitudes], -1), names=[*self.names, *(f"|{name}|" for name in self.names)])


def readout_episodes(config: RunConfig, episodes: int) -> ReadoutEpisodes:
    """``episodes`` evaluation episodes of the run's task (seeds 100, 101, ...) with uniformly random actions."""
    env, rng = make_env(config.env, seed=config.seed, mode="eval"), np.random.default_rng(0)
    recorded: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = []  # per episode: (frame, action, state)
    names: list[str] = []
    try:
        for episode in range(episodes):
            frame, _ = env.reset(seed=100 + episode)
            action, done, steps = np.zeros(env.action_dim, np.float32), False, []
            while not done:
                names, state = true_state(env)
                steps.append((frame, action, state))
                action = rng.uniform(-1, 1, env.action_dim).astype(np.float32)
                frame, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
            recorded.append(steps)
    finally:
        env.close()
    length = min(len(steps) for steps in recorded)
    frames, actions, states = (np.array([[step[part] for step in steps[:length]] for steps in recorded]) for part in range(3))
    return ReadoutEpisodes(frames, actions, states, names)


def readout_features(agent: Agent, episodes: ReadoutEpisodes) -> dict[str, np.ndarray]:
    """The agent's filtered policy latent (``latent``) and the encoders' embeddings of the frame alone
    (``embedding``) at every step of the episodes, one row per step, episode-major (so that a split
    by rows splits between whole episodes)."""
    model = agent.world_model
    count, length = episodes.frames.shape[:2]
    latents = model.initial_latents(count, torch.device("cpu"))
    features: dict[str, list[np.ndarray]] = {"latent": [], "embedding": []}
    with torch.no_grad():
        for step in range(length):  # all episodes filtered side by side, one frame each
            images = preprocess(torch.as_tensor(episodes.frames[:, step]))
            embeddings = model.embed_frame(images)
            latents = model.filter_embedded(latents, torch.as_tensor(episodes.actions[:, step]), embeddings)
            features["latent"].append(model.policy_latent(latents).float().numpy())
            features["embedding"].append(torch.cat(list(embeddings.values()), -1).float().numpy())
    # (T, E, D) -> (E * T, D)
    return {source: np.stack(rows, 1).reshape(count * length, -1) for source, rows in features.items()}


def state_readout(agent: Agent, episodes: ReadoutEpisodes, features: dict[str, np.ndarray] | None = None) -> dict[str, dict[str, float]]:
    """:func:`ridge_readout` of the episodes' true state from :func:`readout_features` (or the
    ``features`` already taken from them): the agent's filtered policy latent (``latent``) and the
    encoders' embeddings of the frame alone (``embedding``); the first three quarters of the
    episodes fit the read-out, the rest score it.

    A frame shows positions, not velocities, so the embedding's velocity scores are low by nature; a
    position the embedding holds and the latent does not is one the RSSM's posterior drops.
    """
    features = readout_features(agent, episodes) if features is None else features
    return {source: ridge_readout(rows, episodes.state_rows, episodes.names) for source, rows in features.items()}


def principal_component_readout(features: np.ndarray, targets: np.ndarray, names: list[str], counts: tuple[int, ...]) -> dict[int, tuple[float, dict[str, float]]]:
    """For each k of ``counts``: the share of the features' variance in their top k principal
    components and :func:`ridge_readout`'s scores from those k components alone. The components come
    from the rows the read-out fits (its first 3/4), so the held-out rows stay held out.

    A variable that only many components read lies in low-variance directions: a loss that weighs
    the features' directions by their variance (a squared error or cosine on them) hardly asks for it.
    """
    fit = int(FIT_SHARE * len(features))
    mean = features[:fit].mean(0)
    _, singular, directions = np.linalg.svd(features[:fit] - mean, full_matrices=False)
    variance_share = np.cumsum(singular**2) / (singular**2).sum()
    return {
        count: (float(variance_share[min(count, len(singular)) - 1]), ridge_readout((features - mean) @ directions[:count].T, targets, names))
        for count in counts
    }


def probe_state_readout(probe: Probe, episodes: int, magnitudes: bool = False, components: tuple[int, ...] = ()) -> dict[str, dict[str, float]]:
    """:func:`state_readout` of the checkpoint's agent on ``episodes`` random-action episodes, printed
    as a table; ``magnitudes`` reads each variable's magnitude too (:meth:`ReadoutEpisodes.with_magnitudes`);
    ``components`` adds :func:`principal_component_readout`'s columns, the embedding's top k
    principal components for each k."""
    probe.load_agent()
    recorded = readout_episodes(probe.config, episodes)
    if magnitudes:
        recorded = recorded.with_magnitudes()
    features = readout_features(probe.agent, recorded)
    scores = state_readout(probe.agent, recorded, features)
    by_components = principal_component_readout(features["embedding"], recorded.state_rows, recorded.names, components) if components else {}
    print(f"held-out R^2 of a ridge read-out of the true state ({episodes} random-action episodes):")
    print(f"  {'variable':<20} {'latent':>8} {'embedding':>10}" + "".join(f" {f'top {count} PCs':>11}" for count in components))
    for name in scores["latent"]:
        print(f"  {name:<20} {scores['latent'][name]:>8.3f} {scores['embedding'][name]:>10.3f}" + "".join(f" {by_components[count][1][name]:>11.3f}" for count in components))
    if components:
        print(f"  {'variance share':<20} {'':>8} {1.0:>10.3f}" + "".join(f" {by_components[count][0]:>11.3f}" for count in components))
    return scores


def frame_fit(config: RunConfig, episodes: ReadoutEpisodes, steps: int, every: int, batch_size: int) -> list[tuple[int, dict[str, float]]]:
    """The ceiling of what the run's encoder can learn of the state from one frame: a fresh encoder of
    the run's architecture and a linear head trained by regression (squared error on the
    standardised true state, Adam at the run's model learning rate) on ``batch_size`` random frames
    of the first 3/4 of ``episodes`` per step. Every ``every`` steps: the held-out R^2 per state
    variable on the other episodes' frames (step 0: the untrained encoder and head)."""
    network = config.network
    torch.manual_seed(config.seed)
    encoder = Encoder(network.embedding_size, config.env.image_size, network.cnn_depth)
    head = torch.nn.Linear(network.embedding_size, len(episodes.names))
    optimizer = torch.optim.Adam([*encoder.parameters(), *head.parameters()], lr=config.optim.model_lr)
    fit = int(FIT_SHARE * len(episodes.frames))
    fitted_frames, held_out_frames = (torch.as_tensor(part.reshape(-1, *part.shape[2:])) for part in (episodes.frames[:fit], episodes.frames[fit:]))
    fitted_states, held_out_states = (part.reshape(-1, part.shape[-1]) for part in (episodes.states[:fit], episodes.states[fit:]))
    mean, scale = fitted_states.mean(0), fitted_states.std(0) + 1e-8
    targets = torch.as_tensor((fitted_states - mean) / scale, dtype=torch.float32)
    held_out_targets = (held_out_states - mean) / scale
    rng, curve = np.random.default_rng(0), []

    def held_out_scores() -> dict[str, float]:
        with torch.no_grad():
            predicted = torch.cat([head(encoder(preprocess(chunk))) for chunk in held_out_frames.split(500)]).numpy()
        return dict(zip(episodes.names, r_squared(predicted, held_out_targets).tolist()))

    for step in range(steps + 1):
        if step:
            rows = torch.as_tensor(rng.choice(len(targets), batch_size))
            loss = ((head(encoder(preprocess(fitted_frames[rows]))) - targets[rows]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        if step % every == 0:
            curve.append((step, held_out_scores()))
            print(f"step {step}: held-out R^2 from one frame, " + ", ".join(f"{name} {score:.2f}" for name, score in curve[-1][1].items()), flush=True)
    return curve


def probe_actor(probe: Probe, steps: int, every: int, episodes: int) -> list[float]:
    probe.load_world_model()
    agent, length = probe.agent, probe.config.schedule.sequence_length
    model = agent.world_model
    starts, rng = probe.replay.valid_starts(length), np.random.default_rng(0)
    for step in range(1, steps + 1):
        with torch.no_grad():
            output = model.losses(probe.batch(rng.choice(starts, probe.config.schedule.batch_size), length), 0)
        metrics = agent.behaviour_step(model.imagination_start(output))
        if step % every == 0:
            print(f"step {step}: |mean| {metrics['action_mean_magnitude']:.2f} std {metrics['action_std']:.2f} "
                  f"imagined return {metrics['imagined_return']:.1f}", flush=True)
    env = make_env(probe.config.env, seed=probe.config.seed, mode="eval")
    returns = []
    for episode in range(episodes):
        frame, _ = env.reset(seed=episode)
        state, total, done = agent.initial_policy_state(), 0.0, False
        while not done:
            action, state = agent.act(frame, state, explore=False)
            frame, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    env.close()
    print(f"evaluation returns: {', '.join(f'{value:.1f}' for value in returns)}")
    return returns


def parse_counts(text: str) -> tuple[int, ...]:
    """``--components``'s comma-separated positive counts ("" for none)."""
    try:
        counts = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise SystemExit(f"--components: expected comma-separated whole numbers such as 16,64,256, got {text!r}") from None
    if any(count < 1 for count in counts):
        raise SystemExit(f"--components: each count must be at least 1, got {text!r}")
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("probe", choices=["actions", "reward-action", "reward-fit", "open-loop", "actor", "action-effect", "state-readout", "frame-fit"])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--set", dest="assignments", action="append", default=[], help="KEY=VALUE change to the run's config")
    parser.add_argument("--steps", type=int, default=300, help="reward-fit, actor, frame-fit: gradient steps")
    parser.add_argument("--every", type=int, default=50, help="reward-fit, actor, frame-fit: print every this many steps")
    parser.add_argument(
        "--episodes", type=int, default=None,
        help="actor: evaluation episodes (default 2); action-effect: episodes per fixed policy (default 2); "
        "state-readout, frame-fit: random-action episodes (default 16: with 2 the ridge read-out's held-out R^2 can go far below 0)",
    )
    parser.add_argument("--magnitudes", action="store_true", help="state-readout: also read each variable's magnitude |v| (a latent with |v| and not v has dropped v's sign)")
    parser.add_argument("--components", default="", help="state-readout: comma-separated counts k (e.g. 16,64,256): also read the state from the embedding's top k principal components")
    parser.add_argument("--from-checkpoint", action="store_true", help="reward-fit: start from the checkpoint's world model at its agent step, not a fresh one")
    parser.add_argument("--readout-episodes", type=int, default=0, help="reward-fit: also print the state read-out on this many random-action episodes (0: none)")
    parser.add_argument("--early-below", type=int, default=1, help="actions: early sequences start before this episode step")
    parser.add_argument("--late-from", type=int, default=200, help="actions: late sequences start at this episode step or later")
    parser.add_argument("--sequences", type=int, default=96, help="actions: sequences per group; reward-action, open-loop: sequences; action-effect: start states")
    parser.add_argument("--frames", type=int, default=512, help="frame-fit: frames per gradient step (default: the check's 16 x 32)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    args = parser.parse_args()
    if args.episodes is None:
        args.episodes = 16 if args.probe in ("state-readout", "frame-fit") else 2
    components = parse_counts(args.components)  # refused before any checkpoint is read
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.probe == "action-effect":
        probe_action_effect(changed_run_config(args.run_dir, parse_assignments(args.assignments)), args.sequences, args.episodes)
        return 0
    if args.probe == "frame-fit":
        config = changed_run_config(args.run_dir, parse_assignments(args.assignments))
        frame_fit(config, readout_episodes(config, args.episodes), args.steps, args.every, args.frames)
        return 0
    probe = Probe(args.run_dir, parse_assignments(args.assignments))
    if args.probe == "actions":
        probe_actions(probe, args.early_below, args.late_from, args.sequences)
    elif args.probe == "reward-action":
        probe_reward_action(probe, args.sequences)
    elif args.probe == "reward-fit":
        readout = readout_episodes(probe.config, args.readout_episodes) if args.readout_episodes else None
        if args.from_checkpoint:
            probe.load_world_model(allow_new_parts=True)
        probe_reward_fit(probe, args.steps, args.every, readout, probe.agent_step if args.from_checkpoint else 0)
    elif args.probe == "open-loop":
        probe_open_loop(probe, args.sequences)
    elif args.probe == "state-readout":
        probe_state_readout(probe, args.episodes, args.magnitudes, components)
    else:
        probe_actor(probe, args.steps, args.every, args.episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
