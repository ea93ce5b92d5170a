"""Latent branches: the world model's extension points for methods with several latent parts.

A method that splits its latent (TIA's task and distractor parts, Iso-Dream's controllable and
noncontrollable ones, Denoised MDP's x/y/z) describes the split as data, in the ``world`` section
of the run config (:class:`minco_cli.trainer.config.WorldConfig`), not as a code path:

- ``world.branches``: each branch is one :class:`minco_cli.trainer.rssm.RSSM` (the same class for
  all) with its own options: ``action_conditioned`` (false: the transition gets a zero-width
  action), ``encoder`` (``own``, or ``shared`` with the first branch), ``belief_size`` /
  ``state_size``. The first branch keeps the single-branch module names (``encoder``, ``rssm``) and
  the ``kl`` term, so MInCo, Dreamer and RePo checkpoints are unchanged; branch ``name`` after it
  adds ``<name>_encoder`` (when own), ``<name>_rssm`` and a ``kl_<name>`` loss term.
- ``world.reward_branches`` / ``world.policy_branches``: which branches' latents the reward head and
  the actor-critic read (concatenated in the order listed). The policy never sees the other branches.
- ``world.decoding``: ``joint``, one decoder on all branches' latents concatenated; or ``masked``,
  a decoder per branch mixed per pixel by learned masks (:class:`MaskedDecoder`).

What the agent uses, all on :class:`minco_cli.trainer.world_model.WorldModel` (it never reaches
into the RSSMs or encoders itself):

- ``initial_latents(batch_size, device)`` and ``filter_step(previous, action, images)``: the
  per-branch :class:`BranchState` of one filtering step while acting (``filter_step`` is
  ``filter_embedded`` of ``embed_frame(images)``; a model that filters its own way overrides those two);
- ``policy_latent(states)``: the actor's input, the policy branches' latents only;
- ``imagination_start(output)`` and ``imagine(start, policy, steps)``: the detached start states
  of the branches imagination rolls forward (reward and policy branches, action-free ones rolled
  without the action) and the :class:`ImaginedTrajectory` the actor-critic scores. A world model
  that imagines differently (e.g. a policy that also reads an action-free branch's future) only
  needs an ``imagine`` of the :class:`Imaginer` protocol.
- ``update_targets()``: called after every model optimiser step, for slow target networks a
  method trains against (HRSSM's EMA copies of the encoder and RSSM); the base model has none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import nn

from .networks import Decoder


class Policy(Protocol):
    def sample(self, latent: torch.Tensor) -> torch.Tensor: ...


@dataclass
class BranchState:
    """One branch's latent: GRU belief h_t and stochastic state s_t (any leading batch/time shape)."""

    belief: torch.Tensor
    state: torch.Tensor
    # what the branch's next filtering step reads besides (belief, state), not part of the latent:
    # Iso-Dream's noncontrollable branch is driven by the previous frame's embedding
    carry: torch.Tensor | None = None

    @property
    def latent(self) -> torch.Tensor:
        """(stochastic state, belief) concatenated, as :attr:`minco_cli.trainer.rssm.Rollout.latent`."""
        return torch.cat([self.state, self.belief], -1)


@dataclass
class ImaginedTrajectory:
    """What the actor-critic scores: per imagined step, the policy's input and the predicted reward."""

    states: dict[str, BranchState]  # (steps, N, ...) per imagined branch
    policy_latent: torch.Tensor  # (steps, N, policy latent)
    reward: torch.Tensor  # (steps, N)
    actions: torch.Tensor  # (steps, N, A): action k leads from state k - 1 (the start for k = 0) to imagined state k
    start_policy_latent: torch.Tensor  # (N, policy latent): what the policy read at the start state


class Imaginer(Protocol):
    def imagine(self, start: Mapping[str, BranchState], policy: Policy, steps: int) -> ImaginedTrajectory: ...


def concat_latents(latents: Sequence[torch.Tensor]) -> torch.Tensor:
    """Branch latents side by side; a single branch's latent as it is (no copy)."""
    return latents[0] if len(latents) == 1 else torch.cat(list(latents), -1)


class MaskedDecoder(nn.Module):
    """A decoder per branch; their images mixed per pixel by a softmax over per-branch mask logits.

    Each branch decoder outputs its image and ``mask_channels`` mask features; a 1x1 convolution
    maps all branches' features to one logit per branch (TIA's ``ConvDecoderMaskEnsemble`` does the
    same for two branches with one sigmoid logit: a softmax over two logits is the sigmoid of
    their difference, so the same family of masks).
    """

    def __init__(
        self, latent_sizes: Mapping[str, int], embedding_size: int, depth: int, mask_channels: int, channels_last: bool = True
    ) -> None:
        super().__init__()
        self.branch_decoders = nn.ModuleDict(
            {name: Decoder(size, embedding_size, depth, channels_last, out_channels=3 + mask_channels) for name, size in latent_sizes.items()}
        )
        self.mixer = nn.Conv2d(len(latent_sizes) * mask_channels, len(latent_sizes), kernel_size=1)

    def compose(self, latents: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
        """(mixed image, each branch's image, mask weights (..., branches, 64, 64) summing to 1 per pixel)."""
        outputs = {name: decoder(latents[name]) for name, decoder in self.branch_decoders.items()}
        images = {name: output[..., :3, :, :] for name, output in outputs.items()}
        features = torch.cat([output[..., 3:, :, :] for output in outputs.values()], -3)
        batch_shape = features.shape[:-3]
        logits = self.mixer(features.reshape(-1, *features.shape[-3:])).float()
        weights = torch.softmax(logits, 1).reshape(*batch_shape, -1, *logits.shape[-2:])
        mixed = sum(weights[..., index, None, :, :] * image for index, image in enumerate(images.values()))
        assert isinstance(mixed, torch.Tensor)
        return mixed, images, weights

    def forward(self, latents: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.compose(latents)[0]
