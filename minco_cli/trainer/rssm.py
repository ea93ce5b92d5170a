"""Recurrent state-space model (PlaNet/Dreamer RSSM, Section III-B).

The latent of a time step is the GRU *belief* h_t (deterministic, 200) and the Gaussian
*stochastic state* s_t (30), or, with ``classes`` set (DreamerV3's discrete latents,
``dreamer_v3.discrete_classes``), ``state_size`` categorical variables of ``classes`` classes each,
a one-hot vector per variable. The prior q(s_t | s_t-1, a_t-1) sees only the belief; the
posterior p(s_t | s_t-1, a_t-1, x_t) also sees the observation embedding x_t. An RSSM built with
``action_dim=0`` is action-free: its transition takes a zero-width action (a latent branch that
no action moves, see :mod:`minco_cli.trainer.branches`). Imagination (rolling the prior with a
policy) is :meth:`minco_cli.trainer.world_model.WorldModel.imagine`, over every branch it needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import cast

import torch
from torch import nn
from torch.nn import functional as F


@dataclass
class Gaussian:
    mean: torch.Tensor
    std: torch.Tensor

    def sample(self) -> torch.Tensor:
        return self.mean + self.std * torch.randn_like(self.std)

    def detach(self) -> Gaussian:
        return Gaussian(self.mean.detach(), self.std.detach())


@dataclass
class Categorical:
    """Independent categorical variables (DreamerV3's discrete stochastic state): normalised
    ``log_probabilities`` (..., N, K) of N variables of K classes, already mixed with the uniform
    distribution (see :func:`unimix_log_probabilities`)."""

    log_probabilities: torch.Tensor

    def sample(self) -> torch.Tensor:
        """One-hot samples, flattened to (..., N * K), with straight-through gradients: the forward value
        is the one-hot sample, the gradient that of the class probabilities (DreamerV3's OneHotDist)."""
        probabilities = self.log_probabilities.softmax(-1)
        indices = torch.multinomial(probabilities.reshape(-1, probabilities.shape[-1]), 1).reshape(probabilities.shape[:-1])
        one_hot = F.one_hot(indices, probabilities.shape[-1]).to(probabilities.dtype)
        return (one_hot + probabilities - probabilities.detach()).flatten(-2)

    def detach(self) -> Categorical:
        return Categorical(self.log_probabilities.detach())


LatentDistribution = Gaussian | Categorical


def unimix_log_probabilities(logits: torch.Tensor, unimix: float) -> torch.Tensor:
    """Log-probabilities of (1 - unimix) softmax(logits) + unimix / K over the last axis (DreamerV3's
    1 % uniform mix keeps every class probable, so the KL stays finite and gradients never vanish)."""
    probabilities = (1.0 - unimix) * logits.softmax(-1) + unimix / logits.shape[-1]
    return probabilities.log()


@dataclass
class Rollout:
    """Time-major outputs of :meth:`RSSM.observe`."""

    belief: torch.Tensor
    state: torch.Tensor
    prior: LatentDistribution
    posterior: LatentDistribution | None = None

    @property
    def latent(self) -> torch.Tensor:
        """(stochastic state, belief) concatenated: the input of every head."""
        return torch.cat([self.state, self.belief], -1)


class RSSM(nn.Module):
    def __init__(
        self,
        action_dim: int,
        embedding_size: int,
        belief_size: int = 200,
        state_size: int = 30,
        hidden_size: int = 200,
        min_std: float = 0.1,
        classes: int | None = None,
        unimix: float = 0.01,
    ) -> None:
        super().__init__()
        self.belief_size = belief_size
        self.state_size = state_size
        self.min_std = min_std
        self.classes = classes
        self.unimix = unimix
        # Gaussian: a mean and a std per state dimension; discrete: a logit per class of each variable
        outputs = 2 * state_size if classes is None else state_size * classes
        self.embed_state_action = nn.Linear(self.stochastic_size + action_dim, belief_size)
        self.gru = nn.GRUCell(belief_size, belief_size)
        self.prior_net = nn.Sequential(nn.Linear(belief_size, hidden_size), nn.ELU(), nn.Linear(hidden_size, outputs))
        self.posterior_net = nn.Sequential(
            nn.Linear(belief_size + embedding_size, hidden_size), nn.ELU(), nn.Linear(hidden_size, outputs)
        )

    @property
    def stochastic_size(self) -> int:
        """Width of a sampled stochastic state: ``state_size``, or ``state_size x classes`` one-hot entries."""
        return self.state_size if self.classes is None else self.state_size * self.classes

    @property
    def latent_size(self) -> int:
        return self.belief_size + self.stochastic_size

    def initial(self, batch_size: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero belief and state, the start of every sequence and episode."""
        return (
            torch.zeros(batch_size, self.belief_size, device=device),
            torch.zeros(batch_size, self.stochastic_size, device=device),
        )

    def _distribution(self, net: nn.Module, inputs: torch.Tensor) -> LatentDistribution:
        outputs = net(inputs).float()
        if self.classes is not None:
            return Categorical(unimix_log_probabilities(outputs.unflatten(-1, (self.state_size, self.classes)), self.unimix))
        mean, raw_std = outputs.chunk(2, -1)
        return Gaussian(mean, F.softplus(raw_std) + self.min_std)

    def transition(self, belief: torch.Tensor, state: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, LatentDistribution]:
        """Next belief and prior from the previous belief, state and action."""
        hidden = F.elu(self.embed_state_action(torch.cat([state, action], -1)))
        # the belief stays float32 between steps, also under a bfloat16 autocast
        next_belief = self.gru(hidden, belief).float()
        return next_belief, self._distribution(self.prior_net, next_belief)

    def posterior(self, belief: torch.Tensor, embedding: torch.Tensor) -> LatentDistribution:
        return self.posterior_from_share(belief, self.embedding_share(embedding))

    def embedding_share(self, embeddings: torch.Tensor) -> torch.Tensor:
        """The embedding's share of the posterior's first layer (bias included): the first layer reads
        concat(belief, embedding), so its output is W_belief belief + (W_embedding embedding + bias), and
        the filter takes this second part for all steps in one matmul."""
        first_layer = cast(nn.Linear, self.posterior_net[0])
        return F.linear(embeddings, first_layer.weight[:, self.belief_size :], first_layer.bias)

    def posterior_from_share(self, belief: torch.Tensor, embedding_share: torch.Tensor) -> LatentDistribution:
        """The posterior from the belief and :meth:`embedding_share` of the step's embedding."""
        first_layer = cast(nn.Linear, self.posterior_net[0])
        hidden = F.linear(belief, first_layer.weight[:, : self.belief_size]) + embedding_share
        return self._distribution(self.posterior_net[1:], hidden)

    def observe(self, embeddings: torch.Tensor, actions: torch.Tensor, is_first: torch.Tensor | None = None) -> Rollout:
        """Filter a sequence: ``actions`` (T, B, A) a_0..a_T-1 and ``embeddings`` (T, B, E) x_1..x_T.

        Starts from a zero latent, as the authors do for every sampled sequence; returns the
        latents of steps 1..T. ``is_first`` (T, B) is 1 where x_t is the first frame of an episode
        (a sequence sampled across episodes): the belief, the state and the action a_t-1 are zeroed
        before that step, which then starts as the agent's filter does at an episode's first frame,
        and nothing of the previous episode reaches it, forward or backward.
        """
        belief, state = self.initial(actions.shape[1], actions.device)
        keeps: Sequence[torch.Tensor | None] = [None] * len(actions) if is_first is None else (1.0 - is_first).unsqueeze(-1).unbind(0)
        beliefs, states, priors, posteriors = [], [], [], []
        for action, embedding_share, keep in zip(actions.unbind(0), self.embedding_share(embeddings).unbind(0), keeps):
            if keep is not None:
                belief, state, action = belief * keep, state * keep, action * keep
            belief, prior = self.transition(belief, state, action)
            posterior = self.posterior_from_share(belief, embedding_share)
            state = posterior.sample()
            beliefs.append(belief)
            states.append(state)
            priors.append(prior)
            posteriors.append(posterior)
        return Rollout(
            belief=torch.stack(beliefs),
            state=torch.stack(states),
            prior=stack_distributions(priors),
            posterior=stack_distributions(posteriors),
        )


def observe_views(
    rssm: RSSM, embeddings: Sequence[torch.Tensor], actions: torch.Tensor, is_first: torch.Tensor | None = None
) -> list[Rollout]:
    """``rssm.observe`` of each view's embeddings (the same actions and episode starts), filtered as one
    batch: a step of the filter at batch V x B costs little more than one at B, and there are V
    times fewer of them. Each view draws its own noise, as when filtered alone."""
    views = len(embeddings)
    if views == 1:
        return [rssm.observe(embeddings[0], actions, is_first)]
    rollout = rssm.observe(torch.cat(list(embeddings), 1), actions.repeat(1, views, 1), None if is_first is None else is_first.repeat(1, views))
    assert rollout.posterior is not None
    beliefs, states = rollout.belief.chunk(views, 1), rollout.state.chunk(views, 1)
    priors, posteriors = chunk_distribution(rollout.prior, views), chunk_distribution(rollout.posterior, views)
    return [Rollout(*parts) for parts in zip(beliefs, states, priors, posteriors)]


def chunk_distribution(distribution: LatentDistribution, chunks: int) -> list[LatentDistribution]:
    """A time-major (T, B, ...) distribution split into ``chunks`` along the batch axis."""
    kind = type(distribution)
    per_field = [getattr(distribution, field.name).chunk(chunks, 1) for field in fields(kind)]
    return [kind(*parts) for parts in zip(*per_field)]


def stack_distributions(distributions: Sequence[LatentDistribution]) -> LatentDistribution:
    """Per-step distributions (all of one kind) stacked along a new leading time axis, field by field."""
    kind = type(distributions[0])
    assert all(type(distribution) is kind for distribution in distributions), "distributions of different kinds"
    return kind(*(torch.stack([getattr(d, field.name) for d in distributions]) for field in fields(kind)))
