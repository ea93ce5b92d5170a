"""Iso-Dream (Pan et al., NeurIPS 2022) on the shared world model: the ``iso-dream`` presets.

The reference is panmt/Iso-Dream's ``dmc_carla_iso`` code, run as its README runs DMC
(``--configs defaults dmc --kl_balance 0.8``). The Iso-Dream paper's text could not be read here;
what follows is what its code does, and where that lives in this trainer:

- the controllable branch: an action-conditioned RSSM with a posterior and a KL term, balanced 0.8
  toward the prior with 1 free nat on the batch's mean KL (``RSSM.kl_loss``): the shared world
  model's single ``world.branches`` entry (``kl_free_nats_over: mean``);
- the noncontrollable branch of the DMC config (``autoencoder: True``): no action and no posterior,
  driven by the previous frame's embedding for the first ``free_step`` steps of each training
  sequence and open loop after (``RSSM.img_step`` / ``obs_step``, the ``_free`` parts), so it has
  no KL term (its reference KL is a constant free nat): :class:`EmbeddingDrivenBranch`;
- a static background decoded from the first ``init_frame`` frames' background embeddings
  (``background_decoder``): :class:`BackgroundDecoder`;
- the image ``m_c * x_c + m_n * x_n + (1 - m_c - m_n) * background``, each mask the sigmoid of its
  branch decoder's fourth channel and each image clamped to the pixel range (``TrippleDecoder``):
  :func:`compose_three_part_image`, :class:`ThreePartDecoder`;
- inverse dynamics: a_t from the difference of consecutive controllable embeddings, a unit-variance
  Gaussian (the ``'action'`` head): the shared ``loss.inverse_dynamics=difference``;
- behaviour: with ``rollout_policy: False`` (the DMC config) actor and value read the controllable
  latent only, the shared behaviour; with ``rollout_policy: True`` (the CARLA config, ``window: 5``,
  ``iso_dream.policy_window``) they read it plus :class:`FutureAttention` of it over the
  noncontrollable branch's current state and the next ``window - 1`` rolled forward
  (``ImagBehavior._imagine``, ``RSSM.get_feat_rollout_policy``, ``Attention``). The attention trains
  with the value only, and the actor and the return targets read its features detached.

The three encoders (controllable, noncontrollable, background) share their first two conv layers,
as the reference's ``ConvEncoder``; the controllable one is the shared world model's ``encoder``.
Differences from the reference beyond the shared trainer's (listed at the preset): acting filters the noncontrollable branch with the previous frame's embedding at every
step and both acting and imagination roll its window open loop from the filtered state (the
reference's acting feeds it zeros after the first training step, which its DMC config never reads).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import torch
from torch import nn
from torch.nn import functional as F

from . import losses as L
from .behavior import PolicyInput
from .branches import BranchState, ImaginedTrajectory, Policy
from .config import RunConfig
from .networks import Decoder, Encoder
from .rssm import Gaussian, Rollout, stack_distributions
from .world_model import Batch, RewardAdversaryFit, WorldModel, WorldModelOutput, preprocess


class FutureAttention(nn.Module):
    """The controllable latent plus an attention summary of W noncontrollable latents (``Attention``).

    The query comes from the controllable latent, keys and values from each noncontrollable latent,
    all ``2 * query_size`` wide; scaled dot-product weights, a softmax over the W latents, the
    weighted values projected back to ``query_size`` and added to the query latent (a residual).
    """

    def __init__(self, query_size: int, memory_size: int) -> None:
        super().__init__()
        width = 2 * query_size
        self.query = nn.Linear(query_size, width)
        self.key = nn.Linear(memory_size, width)
        self.value = nn.Linear(memory_size, width)
        self.output = nn.Linear(width, query_size)
        self.scale = 1.0 / math.sqrt(width)

    def weights(self, latent: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """Attention weights (..., W) of ``latent`` (..., Q) over ``memory`` (..., W, M)."""
        scores = (self.query(latent).unsqueeze(-2) * self.key(memory)).sum(-1) * self.scale
        return torch.softmax(scores.float(), -1)

    def forward(self, latent: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        summary = (self.weights(latent, memory).unsqueeze(-1) * self.value(memory)).sum(-2)
        return latent + self.output(summary).float()


def compose_three_part_image(
    controllable: torch.Tensor, noncontrollable: torch.Tensor, background: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Iso-Dream's image: m_c * x_c + m_n * x_n + (1 - m_c - m_n) * background (``TrippleDecoder``).

    ``controllable`` and ``noncontrollable`` (..., 4, H, W) are the branch decoders' outputs: an
    image (clamped to the pixel range [-1, 1]) and a mask logit (its sigmoid is the mask). The two
    masks are independent sigmoids, so the background's weight 1 - m_c - m_n may be negative, as in
    the reference. ``background`` (..., 3, H, W) broadcasts over the leading time axis.
    Returns (image, m_c, m_n).
    """
    image_c, mask_c = controllable[..., :3, :, :].clamp(-1.0, 1.0), torch.sigmoid(controllable[..., 3:, :, :])
    image_n, mask_n = noncontrollable[..., :3, :, :].clamp(-1.0, 1.0), torch.sigmoid(noncontrollable[..., 3:, :, :])
    image = mask_c * image_c + mask_n * image_n + (1.0 - mask_c - mask_n) * background
    return image, mask_c, mask_n


class BackgroundDecoder(nn.Module):
    """The static background of a sequence from its first ``frames`` background embeddings, concatenated.

    The reference's ``background_decoder`` (a ``ConvDecoder`` on ``init_frame`` x 1024 features),
    its output clamped to the pixel range.
    """

    def __init__(self, embedding_size: int, frames: int, depth: int, channels_last: bool = True) -> None:
        super().__init__()
        self.frames = frames
        self.decoder = Decoder(frames * embedding_size, embedding_size, depth, channels_last)

    def forward(self, embeddings: torch.Tensor) -> torch.Tensor:
        """embeddings (T, B, E) of a sequence's frames -> background (B, 3, 64, 64)."""
        first = embeddings[: self.frames].transpose(0, 1).flatten(1)
        return self.decoder(first).clamp(-1.0, 1.0)


class ThreePartDecoder(nn.Module):
    """A decoder per branch (image + mask logit) and the background decoder, composed per pixel."""

    def __init__(
        self, controllable_size: int, noncontrollable_size: int, embedding_size: int, depth: int, background_frames: int, channels_last: bool = True
    ) -> None:
        super().__init__()
        self.controllable = Decoder(controllable_size, embedding_size, depth, channels_last, out_channels=4)
        self.noncontrollable = Decoder(noncontrollable_size, embedding_size, depth, channels_last, out_channels=4)
        self.background = BackgroundDecoder(embedding_size, background_frames, depth, channels_last)

    def forward(
        self, controllable_latent: torch.Tensor, noncontrollable_latent: torch.Tensor, background_embeddings: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Latents (T, B, ...) and the sequence's background embeddings -> (image, m_c, m_n), each (T, B, ., 64, 64)."""
        background = self.background(background_embeddings)
        return compose_three_part_image(self.controllable(controllable_latent), self.noncontrollable(noncontrollable_latent), background)


class EmbeddingDrivenBranch(nn.Module):
    """The noncontrollable branch of Iso-Dream's DMC config (``autoencoder: True``): no action, no posterior.

    h_t = GRU(h_t-1, MLP(u_t)), s_t ~ N(prior(h_t)): the input u_t is the previous frame's
    noncontrollable embedding while the branch is teacher-forced, zero after, and the state is
    always sampled from the prior (the reference's ``obs_step`` copies the prior into the posterior,
    so this branch's KL is zero and it learns from the reconstruction alone). Training filters the
    first ``teacher_forced_steps`` steps of a sequence with embeddings and the rest open loop
    (``free_step``), so the branch must predict the background video several steps ahead.
    """

    def __init__(self, embedding_size: int, belief_size: int, state_size: int, hidden_size: int, min_std: float) -> None:
        super().__init__()
        self.embedding_size = embedding_size
        self.belief_size = belief_size
        self.state_size = state_size
        self.min_std = min_std
        self.embed_input = nn.Sequential(nn.Linear(embedding_size, hidden_size), nn.ELU())
        self.gru = nn.GRUCell(hidden_size, belief_size)
        self.prior_net = nn.Sequential(nn.Linear(belief_size, hidden_size), nn.ELU(), nn.Linear(hidden_size, 2 * state_size))

    @property
    def latent_size(self) -> int:
        return self.belief_size + self.state_size

    def transition(self, belief: torch.Tensor, previous_embedding: torch.Tensor) -> tuple[torch.Tensor, Gaussian]:
        """Next belief and prior from the previous belief and the input embedding (zeros: open loop)."""
        next_belief = self.gru(self.embed_input(previous_embedding), belief).float()
        mean, raw_std = self.prior_net(next_belief).float().chunk(2, -1)
        return next_belief, Gaussian(mean, F.softplus(raw_std) + self.min_std)

    def observe(self, embeddings: torch.Tensor, teacher_forced_steps: int, is_first: torch.Tensor | None = None) -> Rollout:
        """Filter a sequence: ``embeddings`` (T + 1, B, E) of frames 0..T -> the latents of frames 1..T.

        Step t (1-based) gets frame t-1's embedding for t <= ``teacher_forced_steps``, zeros after.
        ``is_first`` (T, B) marks frames 1..T that start an episode: the belief and the input (of the
        previous episode's frame) are zeroed before that step, as the RSSM does at a reset.
        """
        previous = embeddings[:-1]
        inputs = [frame if step < teacher_forced_steps else torch.zeros_like(frame) for step, frame in enumerate(previous.unbind(0))]
        keeps: list[torch.Tensor | None] = [None] * len(inputs) if is_first is None else list((1.0 - is_first).unsqueeze(-1).unbind(0))
        return self._unroll(embeddings.new_zeros(embeddings.shape[1], self.belief_size), inputs, keeps)

    def imagine(self, belief: torch.Tensor, steps: int) -> Rollout:
        """Roll the branch ``steps`` steps ahead of ``belief`` open loop (zero inputs), as the steps of
        :meth:`observe` after the teacher-forced ones."""
        zeros = belief.new_zeros(*belief.shape[:-1], self.embedding_size)
        return self._unroll(belief, [zeros] * steps, [None] * steps)

    def _unroll(self, belief: torch.Tensor, inputs: list[torch.Tensor], keeps: list[torch.Tensor | None]) -> Rollout:
        """One transition per input, each state sampled from its prior; ``keep`` 0 resets before a step."""
        beliefs, states, priors = [], [], []
        for step_input, keep in zip(inputs, keeps):
            if keep is not None:
                belief, step_input = belief * keep, step_input * keep
            belief, prior = self.transition(belief, step_input)
            beliefs.append(belief)
            states.append(prior.sample())
            priors.append(prior)
        return Rollout(belief=torch.stack(beliefs), state=torch.stack(states), prior=stack_distributions(priors))


NONCONTROLLABLE = "noncontrollable"


class WindowAttention(PolicyInput):
    """The actor-critic's input network under ``iso_dream.policy_window`` W > 0.

    Its input is what :meth:`IsoDreamWorldModel.policy_latent` gives: the controllable latent, then
    W noncontrollable latents (the current one and W - 1 rolled ahead) side by side; its output,
    :class:`FutureAttention` of the first over the others, is what the actor and the value read.
    """

    def __init__(self, controllable_size: int, noncontrollable_size: int, window: int) -> None:
        super().__init__()
        self.feature_size = controllable_size
        self.window = window
        self.memory_size = noncontrollable_size
        self.attention = FutureAttention(controllable_size, noncontrollable_size)

    def forward(self, policy_latent: torch.Tensor) -> torch.Tensor:
        query, memory = policy_latent.split([self.feature_size, self.window * self.memory_size], -1)
        return self.attention(query, memory.unflatten(-1, (self.window, self.memory_size)))


class _PolicyWithWindows:
    """A policy that reads, beside the latent the world model gives it at imagined step k, the
    noncontrollable window of step k (the world model's ``imagine`` samples once per step, in order)."""

    def __init__(self, policy: Policy, windows: torch.Tensor) -> None:
        self.policy = policy
        self.windows = windows
        self.step = 0

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        window = self.windows[self.step]
        self.step += 1
        return self.policy.sample(torch.cat([latent, window], -1))


class IsoDreamWorldModel(WorldModel):
    """The shared world model with Iso-Dream's parts added (see the module docstring).

    ``world.branches``' single branch is the controllable one: its encoder, RSSM, KL term, reward
    head and the inverse dynamics (``loss.inverse_dynamics=difference``) are the shared world
    model's. Added here: the noncontrollable encoder and :class:`EmbeddingDrivenBranch`, the
    background encoder, and the ``reconstruction`` term on the three-part image. The shared model
    is built without its own reconstruction decoder for that reason. With ``iso_dream.policy_window``
    W > 0, acting and imagination give the policy the W-window of the noncontrollable branch
    rolled open loop from the current filtered state (its zero-input regime of training).
    """

    def __init__(self, config: RunConfig, action_dim: int, channels_last: bool = True) -> None:
        network, loss = config.network, config.loss
        super().__init__(
            network,
            config.augmentation,
            config.kl,
            loss.model_copy(update={"representation": "none"}),
            config.env.image_size,
            action_dim,
            channels_last,
            config.world,
            config.dreamer_v3,
        )
        self.settings = config.iso_dream
        # the reference's ConvEncoder: two conv layers shared by the three branches, two of each branch's own
        trunk = self.encoder.convs[:4]
        self.noncontrollable_encoder = Encoder(network.embedding_size, config.env.image_size, network.cnn_depth, channels_last, trunk)
        self.background_encoder = Encoder(network.embedding_size, config.env.image_size, network.cnn_depth, channels_last, trunk)
        self.noncontrollable = EmbeddingDrivenBranch(
            network.embedding_size, network.belief_size, network.state_size, network.hidden_size, network.min_std
        )
        self.image_decoder = ThreePartDecoder(
            self.latent_size(self.branch_names), self.noncontrollable.latent_size, network.embedding_size, network.cnn_depth,
            self.settings.background_frames, channels_last,
        )

    def losses(self, batch: Batch, agent_step: int, fit_reward_adversary: RewardAdversaryFit | None = None) -> WorldModelOutput:
        """The shared terms of the controllable branch, and the reconstruction of the three-part image."""
        output = super().losses(batch, agent_step, fit_reward_adversary)
        images = preprocess(batch.frames)  # one unshifted view (iso_dream needs augmentation.views=1)
        noncontrollable = self.noncontrollable.observe(
            self.noncontrollable_encoder(images), self.settings.teacher_forced_steps, batch.is_last[:-1]
        )
        background_embeddings = self.background_encoder(images[: self.settings.background_frames])
        controllable = output.rollouts[self.branch_names[0]].latent
        image, _, _ = self.image_decoder(controllable, noncontrollable.latent, background_embeddings)
        output.losses["reconstruction"] = L.reconstruction_loss(image, images[1:])
        output.rollouts[NONCONTROLLABLE] = noncontrollable
        return output

    # ---- acting and imagination with the noncontrollable window --------------------------------

    def policy_input_network(self) -> WindowAttention | None:
        """A fresh input network for the actor-critic (it trains it): attention over the window, or None."""
        window = self.settings.policy_window
        if window == 0:
            return None
        return WindowAttention(self.latent_size(self.world.policy_branches), self.noncontrollable.latent_size, window)

    @property
    def policy_latent_size(self) -> int:
        return super().policy_latent_size + self.settings.policy_window * self.noncontrollable.latent_size

    def initial_latents(self, batch_size: int, device: torch.device) -> dict[str, BranchState]:
        latents = super().initial_latents(batch_size, device)
        if self.settings.policy_window:
            branch = self.noncontrollable
            latents[NONCONTROLLABLE] = BranchState(
                torch.zeros(batch_size, branch.belief_size, device=device),
                torch.zeros(batch_size, branch.state_size, device=device),
                carry=torch.zeros(batch_size, branch.embedding_size, device=device),
            )
        return latents

    def embed_frame(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """The shared embeddings; with a policy window, also the noncontrollable encoder's (the next step's ``carry``)."""
        embeddings = super().embed_frame(images)
        if self.settings.policy_window:
            embeddings[NONCONTROLLABLE] = self.noncontrollable_encoder(images)
        return embeddings

    def filter_embedded(
        self, previous: Mapping[str, BranchState], action: torch.Tensor, embeddings: Mapping[str, torch.Tensor]
    ) -> dict[str, BranchState]:
        """The shared filtering step; with a policy window, also the noncontrollable branch, driven by
        the previous frame's embedding (the ``carry``), as in its teacher-forced training steps."""
        states = super().filter_embedded(previous, action, embeddings)
        if self.settings.policy_window:
            before = previous[NONCONTROLLABLE]
            assert before.carry is not None  # initial_latents and every filtering step set it
            belief, prior = self.noncontrollable.transition(before.belief, before.carry)
            states[NONCONTROLLABLE] = BranchState(belief, prior.sample(), carry=embeddings[NONCONTROLLABLE])
        return states

    def noncontrollable_windows(self, start: BranchState, windows: int) -> torch.Tensor:
        """The ``windows`` consecutive W-windows of noncontrollable latents from ``start`` on:
        window k holds the latents k .. k + W - 1 steps ahead (0: ``start`` itself), rolled open loop.
        Returns (windows, N, W * latent)."""
        window = self.settings.policy_window
        ahead = windows + window - 2
        latents = [start.latent]
        if ahead > 0:
            rollout = self.noncontrollable.imagine(start.belief, ahead)
            latents += list(rollout.latent.unbind(0))
        future = torch.stack(latents)
        return torch.stack([future[k : k + window].movedim(0, -2).flatten(-2) for k in range(windows)])

    def policy_latent(self, states: Mapping[str, BranchState | Rollout]) -> torch.Tensor:
        """The shared policy latent; filtered states that include the noncontrollable branch (acting)
        also get its W-window rolled from them."""
        latent = super().policy_latent(states)
        noncontrollable = states.get(NONCONTROLLABLE)
        if not self.settings.policy_window or not isinstance(noncontrollable, BranchState):
            return latent
        return torch.cat([latent, self.noncontrollable_windows(noncontrollable, 1)[0]], -1)

    def imagination_start(self, output: WorldModelOutput) -> dict[str, BranchState]:
        start = super().imagination_start(output)
        if self.settings.policy_window:
            rollout = output.rollouts[NONCONTROLLABLE]
            start[NONCONTROLLABLE] = BranchState(rollout.belief.detach().flatten(0, 1), rollout.state.detach().flatten(0, 1))
        return start

    def imagine(self, start: Mapping[str, BranchState], policy: Policy, steps: int) -> ImaginedTrajectory:
        """The shared imagination of the controllable branch; with a policy window, the policy at
        imagined step k also reads the noncontrollable window k (the reference's ``ImagBehavior._imagine``
        with ``rollout_policy``), and the trajectory's policy latents carry the windows 1 .. steps."""
        if not self.settings.policy_window:
            return super().imagine(start, policy, steps)
        windows = self.noncontrollable_windows(start[NONCONTROLLABLE], steps + 1)
        controllable = {name: state for name, state in start.items() if name != NONCONTROLLABLE}
        trajectory = super().imagine(controllable, _PolicyWithWindows(policy, windows), steps)
        return replace(
            trajectory,
            policy_latent=torch.cat([trajectory.policy_latent, windows[1:]], -1),
            start_policy_latent=torch.cat([trajectory.start_policy_latent, windows[0]], -1),
        )
