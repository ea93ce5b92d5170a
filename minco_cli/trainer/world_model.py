"""The world model: encoder(s) + RSSM latent branch(es) + reward head + the optional representation parts.

Which terms the objective has is decided by the config (``loss.representation``,
``loss.inverse_dynamics``, ``loss.probe_decoder``, ``kl.schedule``, ``world``); :meth:`WorldModel.losses`
returns them in a dict, and :func:`weighted_total` weights each by its named scale. So MInCo's
objective (Eq. 15), Dreamer's (Eq. 3) and RePo's are the same code with different settings.

Several latent branches (``world.branches``) are the extension point for methods that split the
latent; see :mod:`minco_cli.trainer.branches` for what a branch is and which methods of
:class:`WorldModel` the agent acts and imagines through.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import nn

from . import losses as L
from .augment import random_shift
from .behavior import PolicyInput
from .branches import BranchState, ImaginedTrajectory, MaskedDecoder, Policy, concat_latents
from .config import AugmentationConfig, DreamerV3Config, KLConfig, LossConfig, NetworkConfig, RunConfig, WorldConfig
from .networks import (
    Decoder,
    Encoder,
    InverseDynamics,
    ScalarHead,
    SimSiamPredictor,
    StateCodeEncoder,
    TwoHotHead,
    init_log_beta,
    mlp,
    scalar_head,
)
from .behavior import frozen
from .rssm import RSSM, LatentDistribution, Rollout, observe_views


@dataclass
class Batch:
    """A sampled batch of sequences, time-major: frames (T, B, 3, H, W) uint8, the rest float."""

    frames: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    is_last: torch.Tensor


@dataclass
class WorldModelOutput:
    losses: dict[str, torch.Tensor]
    kl_weight: float
    kl_value: torch.Tensor
    dual_loss: torch.Tensor | None
    rollouts: dict[str, Rollout]  # view 1's filtered latents per branch: the start states of imagination


# How the agent fits an adversary reward head (TIA) during the world model's forward pass:
# (head, detached latent, reward target, transition mask) -> None, the head's own optimiser steps.
RewardAdversaryFit = Callable[[nn.Module, torch.Tensor, torch.Tensor, torch.Tensor], None]


def preprocess(frames: torch.Tensor) -> torch.Tensor:
    """uint8 pixels -> float in [-1, 1] (the authors' scaling)."""
    return frames.float() / 127.5 - 1.0


class WorldModel(nn.Module):
    def __init__(
        self,
        network: NetworkConfig,
        augmentation: AugmentationConfig,
        kl: KLConfig,
        loss: LossConfig,
        image_size: int,
        action_dim: int,
        channels_last: bool = True,
        world: WorldConfig = WorldConfig(),
        dreamer_v3: DreamerV3Config = DreamerV3Config(),
    ) -> None:
        super().__init__()
        self.augmentation = augmentation
        self.kl_settings = kl
        self.loss_settings = loss
        self.world = world
        self.branch_names = world.branch_names()
        self.action_conditioned = {branch.name for branch in world.branches if branch.action_conditioned}
        # plain dicts (the modules are registered under their names below): branch -> its RSSM, and
        # branch -> the branch whose encoder it filters (itself, or the first branch when shared)
        self.rssms: dict[str, RSSM] = {}
        self.encoders: dict[str, Encoder | StateCodeEncoder] = {}
        self.encoder_of: dict[str, str] = {}
        for index, branch in enumerate(world.branches):
            prefix = "" if index == 0 else f"{branch.name}_"
            if branch.encoder == "own":
                encoder = (
                    StateCodeEncoder(network.embedding_size, network.hidden_size)
                    if network.encoder == "state_code"
                    else Encoder(network.embedding_size, image_size, network.cnn_depth, channels_last)
                )
                self.add_module(f"{prefix}encoder", encoder)
                self.encoders[branch.name] = encoder
            self.encoder_of[branch.name] = branch.name if branch.encoder == "own" else self.branch_names[0]
            rssm = RSSM(
                action_dim if branch.action_conditioned else 0,
                network.embedding_size,
                branch.belief_size or network.belief_size,
                branch.state_size or network.state_size,
                network.hidden_size,
                network.min_std,
                dreamer_v3.discrete_classes,
                dreamer_v3.unimix,
            )
            self.add_module(f"{prefix}rssm", rssm)
            self.rssms[branch.name] = rssm
        # one head on the reward branches' latents, or (per_branch) a head per reward branch: the first
        # keeps the single-branch name, a further one is <branch>_reward_head
        self.reward_heads: dict[str, ScalarHead] = {}
        if world.reward_heads == "joint":
            self.reward_head = scalar_head(self.latent_size(world.reward_branches), network.hidden_size, dreamer_v3)
        else:
            for index, name in enumerate(world.reward_branches):
                head = ScalarHead(self.rssms[name].latent_size, network.hidden_size)
                self.add_module("reward_head" if index == 0 else f"{name}_reward_head", head)
                self.reward_heads[name] = head
        self.free_nats = {branch.name: kl.free_nats if branch.free_nats is None else branch.free_nats for branch in world.branches}
        needs_decoder = loss.representation == "reconstruction" or loss.probe_decoder
        self.decoder: Decoder | MaskedDecoder | None = self._make_decoder(network, channels_last) if needs_decoder else None
        self.predictor = SimSiamPredictor(network.embedding_size, network.predictor_hidden) if loss.representation == "simsiam" else None
        self.inverse_dynamics = (
            InverseDynamics(network.embedding_size, action_dim, network.inverse_hidden) if loss.inverse_dynamics == "cross" else None
        )
        # Iso-Dream's head: a_t from e_t+1 - e_t, two hidden layers (its reward_layers) of inverse_hidden units
        self.difference_inverse_dynamics = (
            mlp(network.embedding_size, network.inverse_hidden, action_dim, hidden_layers=2) if loss.inverse_dynamics == "difference" else None
        )
        primary_latent_size = self.rssms[self.branch_names[0]].latent_size
        self.embedding_predictor = (
            mlp(primary_latent_size, network.hidden_size, network.embedding_size, hidden_layers=1) if loss.embedding_prediction else None
        )
        self.log_beta = init_log_beta(kl.init_beta) if kl.schedule == "dual" else None
        # TIA's per-branch parts: a decoder of the branch alone (own_reconstruction), and an adversary
        # reward head the agent fits on the branch's detached latent (reward_dissociation)
        self.branch_settings = {branch.name: branch for branch in world.branches}
        self.own_decoders: dict[str, Decoder] = {}
        self.reward_adversaries: dict[str, ScalarHead] = {}
        for branch in world.branches:
            size = self.rssms[branch.name].latent_size
            if branch.own_reconstruction:
                self.own_decoders[branch.name] = Decoder(size, network.embedding_size, network.cnn_depth, channels_last)
                self.add_module(f"{branch.name}_decoder", self.own_decoders[branch.name])
            if branch.reward_dissociation:
                self.reward_adversaries[branch.name] = ScalarHead(size, network.hidden_size)
                self.add_module(f"{branch.name}_reward_adversary", self.reward_adversaries[branch.name])

    def _make_decoder(self, network: NetworkConfig, channels_last: bool) -> Decoder | MaskedDecoder:
        if self.world.decoding == "joint":
            return Decoder(self.latent_size(self.branch_names), network.embedding_size, network.cnn_depth, channels_last)
        sizes = {name: rssm.latent_size for name, rssm in self.rssms.items()}
        return MaskedDecoder(sizes, network.embedding_size, network.cnn_depth, self.world.mask_channels, channels_last)

    @classmethod
    def from_config(cls, config: RunConfig, action_dim: int, channels_last: bool = True) -> WorldModel:
        """The world model a run config describes (``channels_last``: memory layout of the convolutions)."""
        if config.iso_dream.enabled:
            # Iso-Dream adds its own parts on top of this class (imported here: it subclasses it)
            from .iso_dream import IsoDreamWorldModel

            return IsoDreamWorldModel(config, action_dim, channels_last)
        if config.hrssm.enabled:
            from .hrssm import HRSSMWorldModel

            return HRSSMWorldModel(config, action_dim, channels_last)
        return cls(
            config.network, config.augmentation, config.kl, config.loss, config.env.image_size, action_dim, channels_last, config.world,
            config.dreamer_v3,
        )

    # ---- branches: what the agent acts and imagines through -----------------------------------

    def latent_size(self, branches: tuple[str, ...] | list[str]) -> int:
        """Width of the named branches' latents side by side."""
        return sum(self.rssms[name].latent_size for name in branches)

    @property
    def policy_latent_size(self) -> int:
        return self.latent_size(self.world.policy_branches)

    def policy_input_network(self) -> PolicyInput | None:
        """A fresh network the actor-critic reads policy latents through and trains with its value
        (Iso-Dream's attention); None: actor and value read the policy latent as it is."""
        return None

    def branch_action(self, branch: str, action: torch.Tensor) -> torch.Tensor:
        """The action as ``branch``'s transition takes it: zero-width for an action-free branch."""
        return action if branch in self.action_conditioned else action[..., :0]

    def policy_latent(self, states: Mapping[str, BranchState | Rollout]) -> torch.Tensor:
        """The actor's and the value's input: the policy branches' latents, and nothing of the others."""
        return concat_latents([states[name].latent for name in self.world.policy_branches])

    def reward_latent(self, states: Mapping[str, BranchState | Rollout]) -> torch.Tensor:
        return concat_latents([states[name].latent for name in self.world.reward_branches])

    def reward_prediction(self, states: Mapping[str, BranchState | Rollout], branches: Sequence[str] | None = None) -> torch.Tensor:
        """The predicted reward: the joint head on every reward branch, or (``world.reward_heads=per_branch``)
        the sum of the heads of ``branches`` (None: every reward branch), each reading its branch alone."""
        if self.world.reward_heads == "joint":
            return self.reward_head(self.reward_latent(states))
        read = self.world.reward_branches if branches is None else branches
        return torch.stack([self.reward_heads[name](states[name].latent) for name in read]).sum(0)

    def initial_latents(self, batch_size: int, device: torch.device) -> dict[str, BranchState]:
        """Zero belief and state of every branch, the start of every episode."""
        return {name: BranchState(*rssm.initial(batch_size, device)) for name, rssm in self.rssms.items()}

    def embed_frame(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """What :meth:`filter_embedded` reads of a frame: each encoder's embedding of ``images``
        (B, 3, H, W) in [-1, 1], by the name of the branch that owns the encoder."""
        return {name: encoder(images) for name, encoder in self.encoders.items()}

    def filter_step(self, previous: Mapping[str, BranchState], action: torch.Tensor, images: torch.Tensor) -> dict[str, BranchState]:
        """One filtering step while acting: every branch's posterior sample after ``action`` and ``images``.

        ``images`` (B, 3, H, W) in [-1, 1] (see :func:`preprocess`); ``action`` (B, A) led to them.
        """
        return self.filter_embedded(previous, action, self.embed_frame(images))

    def filter_embedded(
        self, previous: Mapping[str, BranchState], action: torch.Tensor, embeddings: Mapping[str, torch.Tensor]
    ) -> dict[str, BranchState]:
        """:meth:`filter_step` from the frame's :meth:`embed_frame`, for a caller that reads the embeddings too
        (the frame is encoded once)."""
        states = {}
        for name, rssm in self.rssms.items():
            before = previous[name]
            belief, _ = rssm.transition(before.belief, before.state, self.branch_action(name, action))
            states[name] = BranchState(belief, rssm.posterior(belief, embeddings[self.encoder_of[name]]).sample())
        return states

    def imagined_branches(self) -> list[str]:
        """The branches imagination rolls forward: those whose reward scores it or the policy reads, in branch order."""
        read = {*(self.world.imagined_reward_branches or self.world.reward_branches), *self.world.policy_branches}
        return [name for name in self.branch_names if name in read]

    def imagination_start(self, output: WorldModelOutput) -> dict[str, BranchState]:
        """Imagination's start states: every filtered step of view 1, detached, flattened to (T * B, ...)."""
        return {
            name: BranchState(output.rollouts[name].belief.detach().flatten(0, 1), output.rollouts[name].state.detach().flatten(0, 1))
            for name in self.imagined_branches()
        }

    def imagine(self, start: Mapping[str, BranchState], policy: Policy, steps: int) -> ImaginedTrajectory:
        """Roll the priors of the ``start`` branches ``steps`` times with ``policy.sample``.

        The policy sees its branches' detached latents (its gradient reaches the latents only
        through the dynamics, as in Dreamer); an action-free branch is rolled without the action.
        Returns the ``steps`` imagined latents, not the start.
        """
        current = dict(start)
        beliefs: dict[str, list[torch.Tensor]] = {name: [] for name in current}
        states: dict[str, list[torch.Tensor]] = {name: [] for name in current}
        actions = []
        for _ in range(steps):
            action = policy.sample(self.policy_latent(current).detach())
            actions.append(action)
            for name, before in current.items():
                belief, prior = self.rssms[name].transition(before.belief, before.state, self.branch_action(name, action))
                current[name] = BranchState(belief, prior.sample())
                beliefs[name].append(belief)
                states[name].append(current[name].state)
        imagined = {name: BranchState(torch.stack(beliefs[name]), torch.stack(states[name])) for name in current}
        reward = self.reward_prediction(imagined, self.world.imagined_reward_branches)
        return ImaginedTrajectory(imagined, self.policy_latent(imagined), reward, torch.stack(actions), self.policy_latent(start).detach())

    def decode(self, latents: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Images from every branch's latent (``Rollout.latent`` / ``BranchState.latent`` tensors)."""
        assert self.decoder is not None
        if isinstance(self.decoder, MaskedDecoder):
            return self.decoder(latents)
        return self.decoder(concat_latents([latents[name] for name in self.branch_names]))

    def model_parameters(self) -> list[nn.Parameter]:
        """Everything the model optimiser trains: all but RePo's dual variable and TIA's adversary reward heads."""
        adversaries = {id(parameter) for parameter in self.adversary_parameters()}
        return [p for name, p in self.named_parameters() if name != "log_beta" and id(p) not in adversaries]

    def update_targets(self) -> None:
        """Called by the agent after every model optimiser step: moves slow target networks toward
        the trained ones (HRSSM's EMA copies); this model has none."""

    def adversary_parameters(self) -> list[nn.Parameter]:
        """The adversary reward heads (``reward_dissociation``): trained by their own optimiser only."""
        return [parameter for head in self.reward_adversaries.values() for parameter in head.parameters()]

    def clip_groups(self) -> list[list[nn.Parameter]]:
        """The model parameters in the groups whose gradients are clipped each on its own: all in one
        group, or with ``loss.probe_clip=separate`` the probe decoder's apart from the rest."""
        if self.world.clip == "per_branch":
            return self._per_branch_clip_groups()
        loss = self.loss_settings
        if loss.probe_clip == "shared" or self.decoder is None or loss.representation == "reconstruction":
            return [self.model_parameters()]
        probe = {id(parameter) for parameter in self.decoder.parameters()}
        rest = [parameter for parameter in self.model_parameters() if id(parameter) not in probe]
        return [rest, list(self.decoder.parameters())]

    def _per_branch_clip_groups(self) -> list[list[nn.Parameter]]:
        """``world.clip=per_branch``: a group per branch (its encoder, RSSM and own decoder; the reward
        head joins the first reward branch, any other head the first branch) and one of the decoder."""
        group_of_module = {"reward_head": self.world.reward_branches[0], "decoder": "decoder"}
        for index, name in enumerate(self.branch_names):
            prefix = "" if index == 0 else f"{name}_"
            group_of_module.update({f"{prefix}encoder": name, f"{prefix}rssm": name, f"{name}_decoder": name})
        trained = {id(parameter) for parameter in self.model_parameters()}
        groups: dict[str, list[nn.Parameter]] = {}
        for parameter_name, parameter in self.named_parameters():
            if id(parameter) in trained:
                group = group_of_module.get(parameter_name.split(".")[0], self.branch_names[0])
                groups.setdefault(group, []).append(parameter)
        return list(groups.values())

    def views(self, frames: torch.Tensor) -> list[torch.Tensor]:
        """One unshifted view, or two independently shifted views of the same sequences."""
        images = preprocess(frames)
        augmentation = self.augmentation
        if augmentation.views == 1:
            return [images]
        return [random_shift(images, augmentation.max_shift, augmentation.shift_per) for _ in range(2)]

    def kl_weight(self, agent_step: int) -> float:
        kl = self.kl_settings
        if kl.schedule == "tvd":
            return L.tvd_kl_weight(agent_step, kl.a, kl.b, kl.c)
        if kl.schedule == "constant":
            return kl.weight
        assert self.log_beta is not None
        return float(self.log_beta.detach().exp())

    def embed(self, views: list[torch.Tensor]) -> dict[str, list[torch.Tensor]]:
        """Each branch's embeddings of each view; every view through each encoder in one batched call."""
        per_encoder = {name: list(encoder(torch.cat(views, 1)).chunk(len(views), 1)) for name, encoder in self.encoders.items()}
        return {name: per_encoder[self.encoder_of[name]] for name in self.branch_names}

    def losses(self, batch: Batch, agent_step: int, fit_reward_adversary: RewardAdversaryFit | None = None) -> WorldModelOutput:
        """All active world-model loss terms for one batch (unweighted by scales).

        ``fit_reward_adversary`` (the agent's, in training) fits each adversary reward head on its
        branch's detached latent before the dissociation term is taken, as TIA's code does; None
        leaves the heads as they are.
        """
        kl, loss = self.kl_settings, self.loss_settings
        views = self.views(batch.frames)
        embeddings = self.embed(views)
        # a_t leads from frame t to frame t+1; a_t is a dummy when frame t ends its episode, and
        # frame t+1 then starts the next one (a sequence sampled across episodes)
        actions = batch.actions[:-1]
        transition_mask = 1.0 - batch.is_last[:-1]
        filtered_views = range(len(views)) if loss.rssm_views == "both" else range(1)
        rollouts = {
            name: observe_views(rssm, [embeddings[name][view][1:] for view in filtered_views], self.branch_action(name, actions), batch.is_last[:-1])
            for name, rssm in self.rssms.items()
        }
        first_view = {name: branch_rollouts[0] for name, branch_rollouts in rollouts.items()}

        kl_losses, kl_values = {}, {}
        for name, branch_rollouts in rollouts.items():
            kl_terms = []
            for view_rollout in branch_rollouts:
                assert view_rollout.posterior is not None  # observe() always filters
                kl_terms.append(self._branch_kl(name, view_rollout.posterior, view_rollout.prior, self.free_nats[name]))
            kl_losses[name] = torch.stack([term[0] for term in kl_terms]).mean()
            kl_values[name] = torch.stack([term[1] for term in kl_terms]).mean()
        primary = self.branch_names[0]
        dual_loss = None
        kl_weight = self.kl_weight(agent_step)
        if kl.schedule == "dual":
            assert self.log_beta is not None
            weighted_kl, dual_loss = L.dual_kl_losses(kl_losses[primary], self.log_beta, kl.target_kl)
        else:
            weighted_kl = kl_weight * kl_losses[primary]

        terms: dict[str, torch.Tensor] = {
            # the reward is predicted from view 1's latents only, as in the authors' code
            "reward": self._reward_loss(first_view, batch.rewards[:-1], transition_mask),
            "kl": weighted_kl,
        }
        if loss.reward_overshoot_steps:
            terms["reward_overshoot"] = self._reward_overshoot_loss(first_view, actions, batch.rewards[:-1], transition_mask)
        for name in self.branch_names[1:]:
            terms[f"kl_{name}"] = kl_weight * kl_losses[name]
        terms.update(self._own_reconstruction_and_dissociation(first_view, views[0][1:], batch, fit_reward_adversary))
        first_embeddings = embeddings[primary]
        if self.predictor is not None:
            terms["simsiam"] = L.simsiam_loss(
                self.predictor(first_embeddings[0]), self.predictor(first_embeddings[1]), first_embeddings[0], first_embeddings[1]
            )
        if self.decoder is not None:
            if loss.representation == "reconstruction":
                terms["reconstruction"] = L.reconstruction_loss(self.decode({name: r.latent for name, r in first_view.items()}), views[0][1:])
            else:
                # the probe only visualises, so it may train on a subset of the (random) sequences
                probed = slice(0, loss.probe_sequences)
                detached = {name: r.latent[:, probed].detach() for name, r in first_view.items()}
                terms["probe"] = L.reconstruction_loss(self.decode(detached), views[0][1:, probed])
        if self.embedding_predictor is not None:
            # view 1's latent predicts the last view's embedding: with two views, the other shift's
            predicted = self.embedding_predictor(first_view[primary].latent).float()
            terms["embedding_prediction"] = L.embedding_prediction_loss(predicted, first_embeddings[-1][1:])
        if self.inverse_dynamics is not None:
            terms["inverse_dynamics"] = self.cross_inverse_dynamics(first_embeddings, actions, transition_mask)
        if self.difference_inverse_dynamics is not None:
            view = first_embeddings[0]
            predicted = self.difference_inverse_dynamics(view[1:] - view[:-1]).float()
            terms["inverse_dynamics"] = L.iso_dream_inverse_dynamics_loss(predicted, actions, transition_mask)
        return WorldModelOutput(terms, kl_weight, kl_values[primary], dual_loss, first_view)

    def _reward_overshoot_loss(
        self, first_view: Mapping[str, Rollout], actions: torch.Tensor, rewards: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """The ``reward_overshoot`` term (``loss.reward_overshoot_steps`` = K, a deviation): the reward
        term's mean over k = 1 .. K of the rewards predicted after rolling the reward branches' priors
        k steps ahead of every filtered latent of view 1 with the replay's actions
        (:func:`losses.overshoot_masks`). Its gradient reaches the transition, so the prior must carry
        what decides the coming rewards, and the posterior what the prior needs of the frame."""
        current = {name: BranchState(first_view[name].belief, first_view[name].state) for name in self.world.reward_branches}
        terms = []
        for ahead, valid in enumerate(L.overshoot_masks(mask, self.loss_settings.reward_overshoot_steps), start=1):
            for name, before in current.items():
                starts = (before.belief.shape[0] - 1, before.belief.shape[1])  # (T - ahead, B)
                belief, prior = self.rssms[name].transition(
                    before.belief[:-1].flatten(0, 1), before.state[:-1].flatten(0, 1), self.branch_action(name, actions[ahead:]).flatten(0, 1)
                )
                current[name] = BranchState(belief.unflatten(0, starts), prior.sample().unflatten(0, starts))
            terms.append(self._reward_loss(current, rewards[ahead:], valid))
        return torch.stack(terms).mean()

    def _reward_loss(self, states: Mapping[str, BranchState | Rollout], rewards: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The reward term: the Gaussian NLL of the predicted reward, or a two-hot head's cross-entropy."""
        if isinstance(self.reward_head, TwoHotHead):
            return L.two_hot_reward_loss(self.reward_head.logits(self.reward_latent(states)), rewards, mask, self.reward_head.bins)
        return L.reward_loss(self.reward_prediction(states), rewards, mask)

    def _branch_kl(
        self, branch: str, posterior: LatentDistribution, prior: LatentDistribution, free_nats: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A branch's KL term before its weight, clipped at ``free_nats`` per step or on the batch's mean
        (the branch's ``kl_free_nats_over``); returns (loss, KL value)."""
        balance_ratio = self.kl_settings.balance_ratio
        if self.branch_settings[branch].kl_free_nats_over == "step":
            return L.balanced_kl(posterior, prior, balance_ratio, free_nats)
        if balance_ratio is None:
            return L.mean_clipped_kl(posterior, prior, free_nats)
        return L.mean_clipped_balanced_kl(posterior, prior, balance_ratio, free_nats)

    def _own_reconstruction_and_dissociation(
        self, first_view: Mapping[str, Rollout], frames: torch.Tensor, batch: Batch, fit_reward_adversary: RewardAdversaryFit | None
    ) -> dict[str, torch.Tensor]:
        """TIA's per-branch terms on view 1: ``reconstruction_<b>``, the frame from branch b's latent alone,
        and ``reward_dissociation_<b>``, the negated reward NLL of b's adversary head (see
        :func:`losses.reward_dissociation_loss`). The head is frozen in that term, so its gradient
        reaches branch b's RSSM and encoder only (pushing reward information out of them), never the
        head, which learns from ``fit_reward_adversary`` alone, on detached latents."""
        terms = {}
        for name, decoder in self.own_decoders.items():
            terms[f"reconstruction_{name}"] = L.reconstruction_loss(decoder(first_view[name].latent), frames)
        rewards, mask = batch.rewards[:-1], 1.0 - batch.is_last[:-1]
        for name, head in self.reward_adversaries.items():
            latent = first_view[name].latent
            if fit_reward_adversary is not None:
                fit_reward_adversary(head, latent.detach(), rewards, mask)
            with frozen(list(head.parameters())):
                terms[f"reward_dissociation_{name}"] = L.reward_dissociation_loss(head(latent), rewards, mask)
        return terms

    def cross_inverse_dynamics(self, embeddings: list[torch.Tensor], actions: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """-J_c-inv (Eq. 13-14): predict a_t from (view 1 at t, view 2 at t+1) and (view 2 at t, view 1 at t+1)."""
        assert self.inverse_dynamics is not None
        first, second = embeddings
        likelihood = self.loss_settings.inverse_likelihood
        directions = [(first[:-1], second[1:]), (second[:-1], first[1:])]
        terms = []
        for now, after in directions:
            mean, std = self.inverse_dynamics(now, after)
            terms.append(L.inverse_dynamics_nll(mean, std, actions, mask, likelihood))
        return 0.5 * (terms[0] + terms[1])


def weighted_total(terms: dict[str, torch.Tensor], scales: dict[str, float]) -> torch.Tensor:
    """Sum of each loss term times its named scale; a term without a scale is a bug."""
    missing = set(terms) - set(scales)
    assert not missing, f"loss terms without a scale: {sorted(missing)}"
    return torch.stack([scales[name] * value for name, value in terms.items()]).sum()
