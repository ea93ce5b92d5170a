"""The agent: world model + actor-critic, their optimisers, one gradient step, and acting."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from . import losses as L
from .behavior import ActorCritic
from .branches import BranchState
from .config import RunConfig
from .diagnostics import encoder_gradient_cosine
from .errors import NonFiniteLossError
from .precision import autocast_for, resolve_precision
from .world_model import Batch, WorldModel, preprocess, weighted_total


@dataclass
class PolicyState:
    """What the agent carries between environment steps of one episode: every branch's latent and the last action."""

    latents: dict[str, BranchState]
    action: torch.Tensor


class Agent(nn.Module):
    """``channels_last`` and ``fused_adam`` only change how the arithmetic runs (the tests compare
    them with the plain layout and the per-parameter Adam); ``config.precision`` picks the dtype."""

    def __init__(
        self, config: RunConfig, action_dim: int, device: torch.device, channels_last: bool = True, fused_adam: bool = True
    ) -> None:
        super().__init__()
        self.config = config
        self.action_dim = action_dim
        self.device = device
        self.compute_dtype = resolve_precision(config.precision, device)
        self.autocast = autocast_for(device, self.compute_dtype)
        self.world_model = WorldModel.from_config(config, action_dim, channels_last)
        self.behavior = ActorCritic(
            self.world_model.policy_latent_size,
            config.network.hidden_size,
            action_dim,
            config.behavior,
            self.world_model.policy_input_network(),
            config.dreamer_v3,
        )
        self.to(device)
        optim = config.optim

        def adam(parameters: Any, lr: float, eps: float = 1e-8) -> torch.optim.Adam:
            # one fused kernel for all parameters instead of a dozen small ops per tensor
            return torch.optim.Adam(parameters, lr=lr, eps=eps, fused=fused_adam or None)

        self.model_optimizer = adam(self.world_model.model_parameters(), optim.model_lr, optim.adam_eps)
        self.actor_optimizer = adam(self.behavior.actor.parameters(), optim.actor_lr, optim.adam_eps)
        self.value_optimizer = adam(self.behavior.critic_parameters(), optim.value_lr, optim.adam_eps)
        log_beta = self.world_model.log_beta
        self.dual_optimizer = adam([log_beta], config.kl.beta_lr) if log_beta is not None else None
        adversaries = self.world_model.adversary_parameters()
        self.adversary_optimizer = adam(adversaries, config.world.reward_adversary_lr, optim.adam_eps) if adversaries else None

    def batch_to_device(self, arrays: dict[str, np.ndarray]) -> Batch:
        """The sampled arrays as tensors on the agent's device: on a CPU without a copy; to CUDA
        through page-locked memory, asynchronously (the copy is queued on the current stream, ahead
        of the kernels that read it)."""
        if self.device.type != "cuda":
            return Batch(**{name: torch.as_tensor(value) for name, value in arrays.items()})
        return Batch(**{name: torch.from_numpy(value).pin_memory().to(self.device, non_blocking=True) for name, value in arrays.items()})

    def train_step(self, batch: Batch, agent_step: int, diagnose: bool = False, train_actor: bool = True) -> dict[str, float]:
        """One world-model update, then one actor and one value update; returns scalar metrics.

        With ``train_actor`` False (``schedule.model_warmup_steps``) the actor is left as it is: the
        imagination that gives the value its targets is rolled out without a gradient graph.
        """
        config = self.config
        with self.autocast():
            fit = self._fit_reward_adversary if self.adversary_optimizer is not None else None
            output = self.world_model.losses(batch, agent_step, fit)
        total = weighted_total(output.losses, config.loss.scales)
        metrics = _scalars({**{f"loss/{name}": value for name, value in output.losses.items()}, "loss/model": total, "kl_divergence": output.kl_value})
        metrics["kl_weight"] = output.kl_weight
        _check_finite(metrics, agent_step)
        if diagnose:
            cosine = self.gradient_cosine(output.losses)
            if cosine is not None:
                metrics["grad_cosine"] = cosine
        self._optimise(self.model_optimizer, total, self.world_model.clip_groups())
        self.world_model.update_targets()
        if output.dual_loss is not None:
            assert self.dual_optimizer is not None
            self.dual_optimizer.zero_grad(set_to_none=True)
            output.dual_loss.backward()
            self.dual_optimizer.step()

        behaviour_metrics = self.behaviour_step(self.world_model.imagination_start(output), train_actor)
        _check_finite(behaviour_metrics, agent_step)
        return {**metrics, **behaviour_metrics}

    def behaviour_step(self, start: dict[str, BranchState], train_actor: bool = True) -> dict[str, float]:
        """One actor update (unless ``train_actor`` is False) and one value update on imagination from
        ``start`` (see :meth:`WorldModel.imagination_start`); returns their scalar metrics."""
        with self.autocast(), torch.set_grad_enabled(train_actor):
            imagination = self.behavior.actor_loss(self.world_model, self.world_model.model_parameters(), start)
        if train_actor:
            self._optimise(self.actor_optimizer, imagination.actor_loss, [list(self.behavior.actor.parameters())])
        with self.autocast():
            value_loss = self.behavior.value_loss(imagination.latent, imagination.returns)
        self._optimise(self.value_optimizer, value_loss, [self.behavior.critic_parameters()])
        self.behavior.update_value_copies()
        behaviour = {
            "loss/value": value_loss,
            "action_entropy": imagination.action_entropy,
            "action_std": imagination.action_std,
            "action_mean_magnitude": imagination.action_mean_magnitude,
            "imagined_return": imagination.returns.mean(),
        }
        if train_actor:
            behaviour["loss/actor"] = imagination.actor_loss
        return _scalars(behaviour)

    def _optimise(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor, clip_groups: list[list[nn.Parameter]]) -> None:
        """One step of ``optimizer`` on ``loss``, each group's gradient clipped to ``optim.grad_clip`` on its own."""
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        for group in clip_groups:
            nn.utils.clip_grad_norm_(group, self.config.optim.grad_clip)
        optimizer.step()

    def _fit_reward_adversary(self, head: nn.Module, latent: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        """TIA: ``world.reward_adversary_steps`` Adam steps of an adversary reward head on a detached latent
        (its own optimiser), called by the world model before it takes the dissociation term."""
        assert self.adversary_optimizer is not None
        for _ in range(self.config.world.reward_adversary_steps):
            loss = L.reward_loss(head(latent), target, mask)
            # called inside the world model's autocast region: the backward pass runs outside it
            with torch.autocast(self.device.type, enabled=False):
                self._optimise(self.adversary_optimizer, loss, [list(head.parameters())])

    def gradient_cosine(self, terms: dict[str, torch.Tensor]) -> float | None:
        """cos(grad KL, grad representation) on the first branch's encoder (Fig. 5); None without a representation term.

        The KL side is the KL term of every branch that filters that encoder's embeddings, each weighted
        by its scale as in the objective: with one encoder shared by all branches (Denoised MDP) every
        branch's, KL_x + beta_y KL_y; with an encoder per branch (TIA) the task branch's alone, on the
        task encoder against the masked joint reconstruction (the encoder the policy's latent comes from).
        """
        representation = self.config.loss.representation
        if representation not in terms:
            return None
        world_model = self.world_model
        first = world_model.branch_names[0]
        scales = self.config.loss.scales
        kl_names = ["kl" if name == first else f"kl_{name}" for name in world_model.branch_names if world_model.encoder_of[name] == first]
        kl = torch.stack([scales[name] * terms[name] for name in kl_names]).sum()
        return encoder_gradient_cosine(kl, terms[representation], list(world_model.encoder.parameters()))

    def initial_policy_state(self) -> PolicyState:
        return PolicyState(self.world_model.initial_latents(1, self.device), torch.zeros(1, self.action_dim, device=self.device))

    @torch.no_grad()
    def act(self, frame: np.ndarray, policy_state: PolicyState, explore: bool) -> tuple[np.ndarray, PolicyState]:
        """Filter one frame into the latent and pick an action: a sample when exploring, else the mode."""
        images = preprocess(torch.as_tensor(frame, device=self.device)[None])
        latents = self.world_model.filter_step(policy_state.latents, policy_state.action, images)
        latent = self.behavior.features(self.world_model.policy_latent(latents))
        actor = self.behavior.actor
        action = actor.sample(latent) if explore else actor.mode(latent)
        return action[0].cpu().numpy(), PolicyState(latents, action)

    def optimizer_state(self) -> dict[str, Any]:
        optimizers = {"model": self.model_optimizer, "actor": self.actor_optimizer, "value": self.value_optimizer}
        if self.dual_optimizer is not None:
            optimizers["dual"] = self.dual_optimizer
        if self.adversary_optimizer is not None:
            optimizers["reward_adversary"] = self.adversary_optimizer
        return {name: optimizer.state_dict() for name, optimizer in optimizers.items()}

    def load_optimizer_state(self, state: dict[str, Any]) -> None:
        self.model_optimizer.load_state_dict(state["model"])
        self.actor_optimizer.load_state_dict(state["actor"])
        self.value_optimizer.load_state_dict(state["value"])
        if self.dual_optimizer is not None:
            self.dual_optimizer.load_state_dict(state["dual"])
        if self.adversary_optimizer is not None:
            self.adversary_optimizer.load_state_dict(state["reward_adversary"])


def _scalars(tensors: dict[str, torch.Tensor]) -> dict[str, float]:
    """Scalar tensors as floats with one device-to-host transfer."""
    values = torch.stack([value.detach().float() for value in tensors.values()]).tolist()
    return dict(zip(tensors, values))


def _check_finite(metrics: dict[str, float], agent_step: int) -> None:
    for name, value in metrics.items():
        if not math.isfinite(value):
            raise NonFiniteLossError(f"{name} is {value} at agent step {agent_step}; the run stopped before applying it")
