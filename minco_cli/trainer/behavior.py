"""Behaviour learning in imagination (Dreamer, Section IV-E): actor and value on latent rollouts."""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn

from . import losses as L
from .branches import BranchState, Imaginer
from .config import BehaviorConfig, DreamerV3Config
from .networks import Actor, BoundedNormalActor, TwoHotHead, ema_update_, scalar_head


@contextmanager
def frozen(parameters: Sequence[nn.Parameter]) -> Iterator[None]:
    """Parameters take no gradient inside the block; gradients still flow *through* them."""
    previous = [p.requires_grad for p in parameters]
    for parameter in parameters:
        parameter.requires_grad_(False)
    try:
        yield
    finally:
        for parameter, flag in zip(parameters, previous):
            parameter.requires_grad_(flag)


@dataclass
class Imagination:
    actor_loss: torch.Tensor
    returns: torch.Tensor
    latent: torch.Tensor  # (H - 1, N, policy latent): the imagined states as the actor and value see them
    action_entropy: torch.Tensor
    # the policy's Gaussian before the tanh, averaged over the imagined states: a falling entropy is a
    # narrowing std or a mean pushed into the tanh's flat tails (|mean| > 2: actions within 0.04 of +-1)
    action_std: torch.Tensor
    action_mean_magnitude: torch.Tensor


class PolicyInput(nn.Module):
    """A network between the policy latent and what actor and value read (``feature_size`` wide)."""

    feature_size: int


class _ActorThroughInput:
    """The actor sampling from the input network's features of a latent, detached: the input
    network trains with the value only (as Iso-Dream's attention, ``policy(feat.detach())``)."""

    def __init__(self, actor: Actor | BoundedNormalActor, input_network: PolicyInput) -> None:
        self.actor = actor
        self.input_network = input_network

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        return self.actor.sample(self.input_network(latent).detach())


class ReturnScale(nn.Module):
    """DreamerV3's return normalisation: EMAs of a low and a high percentile of the imagined returns
    (a buffer, saved with the agent) and the scale max(1, high - low) the advantages are divided by."""

    def __init__(self, fractions: tuple[float, float], rate: float) -> None:
        super().__init__()
        self.register_buffer("percentiles", torch.zeros(2))
        self.fractions = torch.tensor(fractions)
        self.rate = rate

    def update(self, returns: torch.Tensor) -> torch.Tensor:
        """One EMA step on a batch of returns; returns the scale after it."""
        self.percentiles.copy_(L.ema_return_percentiles(self.percentiles, returns, self.fractions, self.rate))
        return L.return_scale(self.percentiles)


class ActorCritic(nn.Module):
    """Actor and value on the policy latent, or, with an ``input_network`` (from
    :meth:`minco_cli.trainer.world_model.WorldModel.policy_input_network`), on its features of it."""

    def __init__(
        self,
        latent_size: int,
        hidden_size: int,
        action_dim: int,
        config: BehaviorConfig,
        input_network: PolicyInput | None = None,
        dreamer_v3: DreamerV3Config = DreamerV3Config(),
    ) -> None:
        super().__init__()
        self.config = config
        self.input_network = input_network
        # registered only when on, so the other methods' checkpoints keep their keys
        self.return_scale = (
            ReturnScale(dreamer_v3.return_percentiles, dreamer_v3.return_percentile_rate) if dreamer_v3.return_normalisation else None
        )
        feature_size = latent_size if input_network is None else input_network.feature_size
        self.actor: Actor | BoundedNormalActor
        if dreamer_v3.bounded_normal_actor:
            self.actor = BoundedNormalActor(feature_size, hidden_size, action_dim, config.actor_min_std, dreamer_v3.actor_max_std)
        else:
            self.actor = Actor(
                feature_size,
                hidden_size,
                action_dim,
                mean_scale=config.actor_mean_scale,
                min_std=config.actor_min_std,
                init_std=config.actor_init_std,
                samples=config.action_samples,
            )
        self.value = scalar_head(feature_size, hidden_size, dreamer_v3)
        self.slow_value_fraction = dreamer_v3.slow_value_fraction
        # registered only when on, like return_scale; the value optimiser never trains these copies
        self.slow_value = copy.deepcopy(self.value).requires_grad_(False) if self.slow_value_fraction is not None else None
        self.target_value = copy.deepcopy(self.value).requires_grad_(False) if config.target_value_every is not None else None
        if self.target_value is not None:
            # a buffer, so that a resumed run refreshes the copy on the same value steps
            self.register_buffer("value_steps", torch.zeros((), dtype=torch.long))

    @property
    def bootstrap_value(self) -> nn.Module:
        """The value the lambda-returns bootstrap from: the target copy if there is one, else the value."""
        return self.value if self.target_value is None else self.target_value

    def features(self, latent: torch.Tensor) -> torch.Tensor:
        """What actor and value read of a policy latent."""
        return latent if self.input_network is None else self.input_network(latent)

    def critic_parameters(self) -> list[nn.Parameter]:
        """What the value optimiser trains: the value, and the input network if there is one."""
        networks = [self.value] if self.input_network is None else [self.value, self.input_network]
        return [parameter for network in networks for parameter in network.parameters()]

    def actor_loss(
        self, world_model: Imaginer, world_model_parameters: Sequence[nn.Parameter], start: Mapping[str, BranchState]
    ) -> Imagination:
        """Imagine from detached start latents with the world model frozen, and score the actor.

        ``world_model.imagine`` rolls the branches of ``start`` forward and returns the policy's
        input and the predicted reward of each imagined step. As the authors count it, ``horizon``
        H includes the start state: H - 1 steps are imagined and the start itself is not scored.
        """
        config = self.config
        detached = {name: BranchState(branch.belief.detach(), branch.state.detach()) for name, branch in start.items()}
        policy = self.actor if self.input_network is None else _ActorThroughInput(self.actor, self.input_network)
        reinforce = config.actor_gradient == "reinforce"
        # the likelihood-ratio gradient needs no graph through the rollout
        with frozen(world_model_parameters), torch.set_grad_enabled(torch.is_grad_enabled() and not reinforce):
            trajectory = world_model.imagine(detached, policy, config.horizon - 1)
            latent = trajectory.policy_latent
            # through an input network, values and entropy read detached features (Iso-Dream's
            # targets and actor use imag_feat.detach()): the actor's gradient comes via the rewards
            features = latent if self.input_network is None else self.features(latent).detach()
            bootstrap = self.bootstrap_value
            with frozen(list(bootstrap.parameters())):
                values = bootstrap(features.detach() if config.actor_value_gradient == "detached" else features)
        returns = L.lambda_returns(trajectory.reward[:-1], values[:-1], values[-1], config.gamma, config.lambda_)
        if reinforce:
            # the start state through the actor too: the first imagined action was taken there
            start_features = self.features(trajectory.start_policy_latent).detach()
            acting_mean, acting_std = self.actor.gaussian(torch.cat([start_features[None], features]))
            mean, std = acting_mean[1:], acting_std[1:]
        else:
            mean, std = self.actor.gaussian(features)
        entropy = self.actor.entropy(mean, std)
        if reinforce:
            loss = self._reinforce_loss(trajectory.actions, acting_mean, acting_std, start_features, values, returns, entropy)
        elif self.return_scale is None:
            loss = L.actor_loss(returns, entropy, config.action_entropy_scale)
        else:
            scale = self.return_scale.update(returns)
            loss = L.normalised_actor_loss(returns, values[:-1], scale, entropy, config.action_entropy_scale)
        return Imagination(loss, returns, latent, entropy.mean().detach(), std.mean().detach(), mean.abs().mean().detach())

    def _reinforce_loss(
        self,
        actions: torch.Tensor,
        acting_mean: torch.Tensor,
        acting_std: torch.Tensor,
        start_features: torch.Tensor,
        values: torch.Tensor,
        returns: torch.Tensor,
        entropy: torch.Tensor,
    ) -> torch.Tensor:
        """``behavior.actor_gradient: reinforce``: action a_t, taken in state s_t (the start for t = 0),
        leads to imagined state t + 1, whose return R_t scores it against the baseline v(s_t).
        ``acting_mean`` and ``acting_std`` are the policy's Gaussian at the start and every imagined state."""
        scored = len(returns)
        with torch.no_grad():
            baseline = torch.cat([self.bootstrap_value(start_features[None]), values[: scored - 1]])
        log_prob = self.actor.log_prob(acting_mean[:scored], acting_std[:scored], actions[:scored].detach())
        if self.return_scale is not None:
            scale = self.return_scale.update(returns)
            returns, baseline = returns / scale, baseline / scale
        return L.reinforce_actor_loss(log_prob, returns, baseline, entropy, self.config.action_entropy_scale)

    def value_loss(self, latent: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
        """Regress v(s_t) on the lambda-returns of the imagined states that have one (the input
        network, if any, trains here) and, with a slow value, on the slow value's predictions too."""
        features = self.features(latent[:-1].detach())
        # one forward of the value serves both targets
        output = self.value.logits(features) if isinstance(self.value, TwoHotHead) else self.value(features)
        loss = self._value_nll(output, returns)
        if self.slow_value is not None:
            with torch.no_grad():
                slow_prediction = self.slow_value(features)
            loss = loss + self._value_nll(output, slow_prediction)
        return loss

    def _value_nll(self, output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The value's NLL of ``target``; ``output`` is the head's logits (two-hot) or its prediction."""
        if isinstance(self.value, TwoHotHead):
            return L.two_hot_value_loss(output, target, self.value.bins)
        return L.value_loss(output, target)

    def update_value_copies(self) -> None:
        """After a value step: the slow value moves ``slow_value_fraction`` of the way toward the value,
        and the target value becomes the value on every ``target_value_every``-th step."""
        if self.slow_value is not None:
            assert self.slow_value_fraction is not None
            ema_update_(self.value, self.slow_value, self.slow_value_fraction)
        if self.target_value is not None:
            assert self.config.target_value_every is not None
            self.value_steps += 1
            # a weight of 1 (copy) or 0 (keep) as a tensor: no host sync on CUDA
            refresh = (self.value_steps % self.config.target_value_every == 0).float()
            ema_update_(self.value, self.target_value, refresh)
