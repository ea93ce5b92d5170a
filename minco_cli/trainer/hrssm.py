"""HRSSM (Sun et al., ICML 2024) on the shared world model: the ``hrssm`` preset.

The reference is bit1029public/HRSSM (built on NM512/dreamerv3-torch), run as its README runs DMC
(``--configs dmc_vision``). The HRSSM paper's text could not be read here; what follows is what its
code does (``models.py``: ``WorldModel._train``, ``update_SimSR``, ``MBR``; ``masking_generator.py``:
``CubeMaskGenerator``; ``networks.py``: ``RSSM.obs_step_by_prior``, ``get_mlp_feat``; ``tools.py``:
``soft_update_params``), and where that lives in this trainer:

- spatio-temporal masking: per block of ``mask_block_steps`` consecutive frames, a random
  ``mask_ratio`` of the cells of a grid of ``image_size // patch_size`` cells a side, scaled up to
  the image by nearest neighbour, is set to mid-grey (0: the reference's frames are in [-0.5, 0.5],
  these in [-1, 1]); one mask for every sequence of the batch: :func:`cube_mask`. Only the online
  branch's frames are masked (:meth:`HRSSMWorldModel.views`);
- the online branch: encoder and RSSM filtering the masked frames, with the KL and reward terms:
  the shared world model's single ``world.branches`` entry;
- the target branch, with no gradient: copies of the encoder, the RSSM and the projection, moved
  toward the online ones after every model step (target <- tau * online + (1 - tau) * target,
  :func:`ema_update_`, :meth:`HRSSMWorldModel.update_targets`). The target posterior at step t reads
  the *online* belief h_t and the target embedding of the unmasked frame t; the target prior at t is
  the target transition from (h_t-1, the target posterior's state at t-1) with a_t-1 (the
  reference's ``obs_step_by_prior``): :meth:`HRSSMWorldModel.target_latents`;
- the latent reconstruction: the online posterior latent's projection against the target
  posterior latent's target projection, normalised squared error (``MBR.spr_loss``; the projection
  is ``get_mlp_feat``, a linear layer without bias): :func:`losses.latent_reconstruction_loss`;
- the bisimulation term on the online and target posteriors and priors (``update_SimSR``):
  :func:`losses.bisimulation_loss`;
- no pixel decoder (the reference's is commented out);
- imagination starts, as the reference's (``_train`` returns ``true_post``), from each filtered
  step's online belief with the target posterior's state (``hrssm.imagine_from``); acting filters the
  unmasked frame with the online encoder and RSSM, the shared ``filter_step``.

The reference pairs the latent of step t with the reward that led into it (``reward[:, :-1]`` with
``post[:, :-1]``): here, the reward the reward head predicts from that latent.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields

import torch
from torch import nn
from torch.nn import functional as F

from . import losses as L
from .branches import BranchState
from .config import RunConfig
from .networks import ema_update_
from .world_model import Batch, RewardAdversaryFit, WorldModel, WorldModelOutput, preprocess


def cube_mask(steps: int, image_size: int, patch_size: int, ratio: float, block_steps: int, device: torch.device) -> torch.Tensor:
    """Space-time cube masks (steps, image_size, image_size): 1 where a pixel is masked, else 0.

    Each block of ``block_steps`` consecutive steps (the last one possibly shorter) shares one mask
    that covers exactly ``int(ratio * cells)`` of the ``(image_size // patch_size) ** 2`` grid cells,
    drawn uniformly with torch's generator on ``device``, and the grid is scaled up to the image by
    nearest neighbour (``CubeMaskGenerator``: ``nn.Upsample`` of a shuffled 0/1 grid).
    """
    grid = image_size // patch_size
    cells = grid * grid
    blocks = -(-steps // block_steps)
    # ranks of uniform noise: a uniformly random permutation of the cells per block
    ranks = torch.rand(blocks, cells, device=device).argsort(-1)
    grid_masks = (ranks < int(ratio * cells)).float().reshape(blocks, 1, grid, grid)
    masks = F.interpolate(grid_masks, size=(image_size, image_size), mode="nearest")[:, 0]
    return masks.repeat_interleave(block_steps, 0)[:steps]


@dataclass
class TargetLatents:
    """The target branch's latents of a filtered sequence, time-major (T, B, ...), without gradient."""

    state: torch.Tensor  # the target posterior's sample s'_t
    latent: torch.Tensor  # (s'_t, online belief h_t): the target posterior's latent
    prior_latent: torch.Tensor  # (prior sample, target belief): one target transition from step t-1


@dataclass
class HRSSMOutput(WorldModelOutput):
    target_state: torch.Tensor  # the target posterior's state of every filtered step (T, B, S)


class HRSSMWorldModel(WorldModel):
    """The shared world model with HRSSM's parts added (see the module docstring).

    ``world.branches``' single branch is the online one. Added here: ``projection`` and the target
    copies ``target_encoder``, ``target_rssm`` and ``target_projection``, which the model optimiser
    never trains (:meth:`model_parameters`) and which are saved with the rest of the model.
    """

    def __init__(self, config: RunConfig, action_dim: int, channels_last: bool = True) -> None:
        super().__init__(
            config.network, config.augmentation, config.kl, config.loss, config.env.image_size, action_dim, channels_last, config.world,
            config.dreamer_v3,
        )
        self.settings = config.hrssm
        self.image_size = config.env.image_size
        self.projection = nn.Linear(self.rssm.latent_size, self.settings.projection_size, bias=False)
        # the targets start as copies of the online networks, as the reference's deepcopy
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self.target_rssm = copy.deepcopy(self.rssm).requires_grad_(False)
        self.target_projection = copy.deepcopy(self.projection).requires_grad_(False)

    def target_parameters(self) -> list[nn.Parameter]:
        """The target copies' parameters (no gradient; moved by :meth:`update_targets`)."""
        return [p for module in (self.target_encoder, self.target_rssm, self.target_projection) for p in module.parameters()]

    def model_parameters(self) -> list[nn.Parameter]:
        """The shared model parameters, without the targets (they move by :meth:`update_targets` only)."""
        targets = {id(parameter) for parameter in self.target_parameters()}
        return [parameter for parameter in super().model_parameters() if id(parameter) not in targets]

    def update_targets(self) -> None:
        """One EMA step of the target encoder (``hrssm.encoder_tau``) and of the target RSSM and
        projection (``hrssm.rssm_tau``), after every model optimiser step."""
        settings = self.settings
        ema_update_(self.encoder, self.target_encoder, settings.encoder_tau)
        ema_update_(self.rssm, self.target_rssm, settings.rssm_tau)
        ema_update_(self.projection, self.target_projection, settings.rssm_tau)

    def views(self, frames: torch.Tensor) -> list[torch.Tensor]:
        """The online branch's one view: the frames with a fresh :func:`cube_mask` set to mid-grey (0)."""
        images = preprocess(frames)
        settings = self.settings
        masks = cube_mask(
            images.shape[0], self.image_size, settings.patch_size, settings.mask_ratio, settings.mask_block_steps, images.device
        )
        # (T, H, W) -> (T, 1, 1, H, W): the same mask for every sequence and channel
        return [images * (1.0 - masks[:, None, None])]

    @torch.no_grad()
    def target_latents(self, frames: torch.Tensor, online_belief: torch.Tensor, actions: torch.Tensor, is_first: torch.Tensor) -> TargetLatents:
        """The target branch on the unmasked ``frames`` (T, B, 3, H, W) of the filtered steps.

        ``online_belief`` h_t (T, B, belief) of the online rollout, ``actions`` a_t-1 and ``is_first``
        as :meth:`RSSM.observe` takes them. Step t's target prior starts from step t-1's (h, s'), the
        zero latent at t = 0 and where step t starts an episode (with a zero action there).
        """
        rssm = self.target_rssm
        state = rssm.posterior(online_belief, self.target_encoder(preprocess(frames))).sample()
        steps, batch = online_belief.shape[:2]
        zero_belief, zero_state = rssm.initial(batch, online_belief.device)
        keep = (1.0 - is_first).unsqueeze(-1)
        previous_belief = torch.cat([zero_belief[None], online_belief[:-1]]) * keep
        previous_state = torch.cat([zero_state[None], state[:-1]]) * keep
        # one batched transition of every step (GRUCell takes a 2-d input)
        belief, prior = rssm.transition(previous_belief.flatten(0, 1), previous_state.flatten(0, 1), (actions * keep).flatten(0, 1))
        prior_latent = torch.cat([prior.sample(), belief], -1).unflatten(0, (steps, batch))
        return TargetLatents(state, torch.cat([state, online_belief], -1), prior_latent)

    def losses(self, batch: Batch, agent_step: int, fit_reward_adversary: RewardAdversaryFit | None = None) -> HRSSMOutput:
        """The shared terms on the masked frames, and the latent reconstruction and bisimulation against the target."""
        output = super().losses(batch, agent_step, fit_reward_adversary)
        online = output.rollouts[self.branch_names[0]]
        target = self.target_latents(batch.frames[1:], online.belief, batch.actions[:-1], batch.is_last[:-1])
        online_prior_latent = torch.cat([online.prior.sample(), online.belief], -1)
        terms = output.losses
        terms["latent_reconstruction"] = L.latent_reconstruction_loss(self.projection(online.latent), self.target_projection(target.latent))
        # step t's latents against step t+1's priors; the reward is the one predicted from step t's latent
        terms["bisimulation"] = L.bisimulation_loss(
            online.latent[:-1],
            target.latent[:-1],
            online_prior_latent[1:],
            target.prior_latent[1:],
            batch.rewards[:-2],
            self.settings.bisimulation_discount,
        )
        shared = {field.name: getattr(output, field.name) for field in fields(WorldModelOutput)}
        return HRSSMOutput(**shared, target_state=target.state)

    def imagination_start(self, output: WorldModelOutput) -> dict[str, BranchState]:
        """The shared start states; with ``hrssm.imagine_from=target``, the target posterior's state with the online belief."""
        start = super().imagination_start(output)
        if self.settings.imagine_from == "target":
            assert isinstance(output, HRSSMOutput)
            name = self.branch_names[0]
            start[name] = BranchState(start[name].belief, output.target_state.flatten(0, 1))
        return start
