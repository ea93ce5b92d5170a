"""Methods as data: each method of the paper is a set of overrides of the one trainer's config.

``resolve_config(method, task, seed, overrides)`` is the single way a run config is made:
defaults -> the method's preset -> Table II's (a, b, c) for the task -> the caller's overrides.
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Mapping
from typing import Any

from minco_cli.envs.registry import UnknownTaskError, parse_task_id

from .config import ConfigError, RunConfig, config_from_dict, set_dotted

_MINCO: dict[str, Any] = {
    "augmentation.views": 2,
    "loss.representation": "simsiam",
    "loss.inverse_dynamics": "cross",
    "loss.probe_decoder": True,
    "kl.schedule": "tvd",
    "kl.free_nats": 0.0,
    "kl.balance_ratio": 5.0,
}
_DREAMER: dict[str, Any] = {
    "augmentation.views": 1,
    "loss.representation": "reconstruction",
    "loss.inverse_dynamics": "off",
    "loss.probe_decoder": False,
    "kl.schedule": "constant",
    "kl.weight": 1.0,
    "kl.free_nats": 3.0,
    "kl.balance_ratio": None,
}
_REPO: dict[str, Any] = {
    "augmentation.views": 1,
    "loss.representation": "none",
    "loss.inverse_dynamics": "off",
    "loss.probe_decoder": True,
    "kl.schedule": "dual",
    "kl.free_nats": 0.0,
    "kl.balance_ratio": 5.0,
}
# Denoised MDP (Wang et al., ICML 2022) as its official code runs DMC (facebookresearch/denoised_mdp; the
# MInCo paper used the official code and its reported settings). The code's default, the paper's Figure 2b
# variant, has two latent parts, both filtering one encoder's embeddings:
#   x: controllable and reward-relevant, transition p(x_t | x_t-1, a_t-1);
#   y: uncontrollable, transition p(y_t | y_t-1) without the action, with a reward head of its own for the
#      reward-relevant noise: r ~ N(r_x(x) + r_y(y), 1) (the code's RewardModel);
# one decoder from (x, y) (ObservationModel on the full feature); actor, value and imagination read x alone and
# score imagined steps with r_x (imagine_ahead_noiseless); objective reconstruction + reward
# + alpha * (beta_x KL_x + beta_y KL_y), each KL plain (no balancing) and clipped per step at its free nats (KLLoss).
# Deviations, all the shared trainer's: a posterior per part, each from its own belief and the embedding (the
# code: one joint posterior of x and y from both beliefs); RSSM, reward, actor and value MLPs of
# network.hidden_size 200 (the code: belief-sized RSSM MLPs, 400-unit heads, 2 reward layers); no projection
# layer after the encoder's 1024 conv features (the code has a 1024 x 1024 one); no exploration noise (the code
# adds N(0, 0.3)) and no discount weighting of the actor and value losses; the optional z part of the paper's
# Figure 2c (whose transition reads x, y and the action) is not built.
_DENOISED_MDP: dict[str, Any] = {
    **_DREAMER,  # reconstruction of one unshifted view, no probe decoder, constant unbalanced KL
    "world.branches": [
        {"name": "x"},  # action-conditioned, own encoder
        {"name": "y", "action_conditioned": False, "encoder": "shared", "free_nats": 0.0},  # KLLoss free_nats_y = 0
    ],
    "world.reward_branches": ["x", "y"],
    "world.reward_heads": "per_branch",
    "world.imagined_reward_branches": ["x"],
    "world.policy_branches": ["x"],
    "network.belief_size": 120,  # TransitionModelConfig: x and y belief 120, state 20
    "network.state_size": 20,
    "kl.weight": 1.0,  # alpha: 1 for DMC's 64x64x3 observations (README, Hyperparameter choice)
    "kl.free_nats": 3.0,  # free_nats_x (KLLoss.Config)
    "loss.scales.kl": 1.0,  # beta_x (KLLoss.Config: 1 to reproduce the paper)
    "loss.scales.kl_y": 0.25,  # beta_y (KLLoss.Config default; README: in (0, 1), smaller for noisier tasks)
    "optim.model_lr": 6e-4,  # VariationalModelLearning.Config lr
    "optim.adam_eps": 1e-7,  # OptimizationConfig adam_eps
    "behavior.action_entropy_scale": 0.0,  # DynamicsBackpropagateActorCritic: no entropy bonus
    "behavior.actor_init_std": math.log(math.expm1(5.0)),  # ActorModel init_std 5: softplus(raw + this) = 5 at raw 0
    "behavior.actor_min_std": 1e-4,  # ActorModel min_std
    "behavior.horizon": 16,  # planning_horizon 15 imagined steps (this trainer counts the start state too)
}
# TIA (Fu et al., ICML 2021) as its official code runs DMC (the MInCo paper used the official code and
# its reported settings): kyonofx/tia, Dreamer/train_configs/tia.yaml (dmc) and SeparationDreamer in
# Dreamer/dreamers.py. The task model keeps Dreamer v1's objective (reconstruction, unbalanced KL with
# kl_scale 1 and free_nats 3, each clipped on the batch's mean KL as Dreamer v1's code does).
# Deviations, all the shared trainer's: reward/value/actor heads of network.hidden_size 200 with 3
# reward layers (TIA: num_units 400, 2 reward layers), Adam eps 1e-8 (TF's 1e-7), no exploration noise
# (as the dreamer preset), and the joint decoder's gradient taken once (TIA's decode optimiser sums the
# task and distractor losses, so it sees the joint reconstruction twice; Adam is nearly scale-free).
_TIA: dict[str, Any] = {
    **_DREAMER,
    "world.branches": [
        {"name": "task", "kl_free_nats_over": "mean"},
        {"name": "distractor", "kl_free_nats_over": "mean", "reward_dissociation": True, "own_reconstruction": True},
    ],
    "world.reward_branches": ["task"],
    "world.policy_branches": ["task"],  # only the task model's dynamics are imagined (_imagine_ahead(post))
    "world.decoding": "masked",  # ConvDecoderMaskEnsemble: 3 mask channels per decoder, 1x1 conv, sigmoid
    "world.mask_channels": 3,
    "world.clip": "per_branch",  # model / disen / decode optimisers, each clipping at grad_clip 100
    "world.reward_adversary_steps": 20,  # num_reward_opt_iters
    "world.reward_adversary_lr": 6e-4,  # disen_reward_lr
    "loss.scales.kl_distractor": 1.0,  # disen_kl_scale
    "loss.scales.reward_dissociation_distractor": 20000.0,  # disen_neg_rew_scale
    "loss.scales.reconstruction_distractor": 1.5,  # disen_rec_scale
    "network.cnn_depth": 26,  # cnn_depth and disen_cnn_depth
    "network.embedding_size": 832,  # 32 x 26 conv features: no projection layer, as TIA's encoder
    "optim.model_lr": 6e-4,  # model_lr (also the disen and decode optimisers')
}
# Iso-Dream (Pan et al., NeurIPS 2022) as its official code runs DMC: panmt/Iso-Dream, dmc_carla_iso/
# configs.yaml "defaults" + "dmc", README: --kl_balance 0.8 (see minco_cli/trainer/iso_dream.py for
# the parts). Deviations, all the shared trainer's: Dreamer v1 heads (network.hidden_size 200, 3 reward
# layers; reference units 400, 2 reward layers), ReLU convolutions (ELU), a plain GRU (layer-norm GRU),
# softplus state std (2 sigmoid(x/2)), the tanh-Gaussian actor and value without a slow target
# (trunc-normal actor, slow value target every 100 updates), float32 (AMP), no pretraining burst.
_ISO_DREAM: dict[str, Any] = {
    "iso_dream.enabled": True,  # mask 3, autoencoder True, free_step 40, init_frame 10, rollout_policy False
    "world.branches": [{"name": "controllable", "kl_free_nats_over": "mean"}],  # RSSM.kl_loss clips the mean KL
    "world.reward_branches": ["controllable"],  # use_free False
    "world.policy_branches": ["controllable"],
    "augmentation.views": 1,
    "loss.representation": "reconstruction",
    "loss.inverse_dynamics": "difference",  # inverse_dynamics True: the 'action' head on embedding differences
    "loss.probe_decoder": False,
    # pixels are in [-0.5, 0.5] there and [-1, 1] here, so the unit-variance NLL of an image is 4x larger here
    "loss.scales.reconstruction": 0.25,
    "loss.scales.reward": 2.0,  # reward_scale 2 (dmc)
    "loss.scales.inverse_dynamics": 1.0,  # action_scale 1
    "kl.schedule": "constant",
    "kl.weight": 1.0,  # kl_scale 1.0
    "kl.free_nats": 1.0,  # kl_free 1.0
    "kl.balance_ratio": 4.0,  # kl_balance 0.8 on the prior side: r / (r + 1) = 0.8
    "network.state_size": 50,  # dyn_stoch 50 (dyn_deter 200, dyn_hidden 200: the defaults)
    "network.inverse_hidden": 400,  # the action head: reward_layers 2 of units 400
    "behavior.action_entropy_scale": 1e-4,  # actor_entropy 1e-4 (imag_horizon 15, discount 0.99, lambda 0.95)
    "optim.adam_eps": 1e-5,  # opt_eps 1e-5 (model_lr 3e-4, actor_lr and value_lr 8e-5, grad_clip 100)
    "schedule.prefill_env_steps": 5000,  # prefill 2500 agent steps at action_repeat 2
    "replay.sampling": "within_episode",  # tools.sample_episodes: each sequence from one episode
}

# HRSSM (Sun et al., ICML 2024) as its official code runs DMC: bit1029public/HRSSM, configs.yaml "defaults" +
# "dmc_vision" and dreamer.py's arguments (see minco_cli/trainer/hrssm.py for the parts). Its backbone is
# DreamerV3 (NM512/dreamerv3-torch); HRSSM's parts run here on the shared backbone with five DreamerV3 parts
# switched on (the dreamer_v3 section): discrete latents (32 categoricals of 32 classes, 1% unimix,
# straight-through samples), symlog two-hot reward and value heads (255 bins, zero-initialised outputs),
# return normalisation, the Gaussian actor with tanh mean and std 0.9 sigmoid(x + 2) + 0.1 (actor_dist
# normal, min 0.1, max 1; samples scaled back onto +-1, as its RSSM does to each action) and the slow value
# (an EMA of the value, fraction 0.02 every update, whose predictions the value also regresses on). The
# backbone still differs from DreamerV3 in: a zero initial latent (learned, tanh(W)),
# ELU MLPs and a plain GRU without normalisation (LayerNorm + SiLU, a layer-norm GRU), ReLU convolutions to
# 2 x 2 x 256 = 1024 features (LayerNorm + SiLU to 4 x 4 x 256), reward and value heads of 3 hidden layers
# (2 layers of 512 units), no continuation head (cont, scale 1, whose discounts also weight the actor and value
# losses), an actor of 4 ELU
# layers of the hidden size (2 of 512 units with LayerNorm + SiLU), PyTorch's default initialisation
# (truncated normal), one Adam eps 1e-8 and one gradient clip 100 for all optimisers (actor and value eps
# 1e-5; model clip 1000); and, in the loop, one environment (4), no pretraining burst of 100 gradient steps
# after the prefill, and gradient steps in rounds of 250 every 1000 environment steps (one every 4
# environment steps).
_HRSSM: dict[str, Any] = {
    "hrssm.enabled": True,  # masking, target encoder and RSSM, latent reconstruction, bisimulation (mbr and simsr on)
    "hrssm.mask_ratio": 0.5,  # mask_ratio 0.5
    "hrssm.patch_size": 10,  # patch_size 10: a 6 x 6 grid at 64 px
    "hrssm.mask_block_steps": 4,  # block_size 4
    "hrssm.projection_size": 32,  # dyn_cont_stoch_size 32
    "hrssm.encoder_tau": 0.05,  # encoder_tau 0.05
    "hrssm.rssm_tau": 0.05,  # dynamics_tau 0.05
    "hrssm.bisimulation_discount": 0.99,  # simsr_discount 0.99
    "hrssm.imagine_from": "target",  # Dreamer._train starts imagination from WorldModel._train's true_post
    "augmentation.views": 1,  # augmentation: [] (the mask is the only corruption)
    "loss.representation": "none",  # no pixel decoder: WorldModel's decoder is commented out
    "loss.inverse_dynamics": "off",
    "loss.probe_decoder": False,
    "loss.scales.reward": 1.0,  # reward_scale 1.0
    "loss.scales.latent_reconstruction": 1.0,  # mbr_scale 1
    "loss.scales.bisimulation": 1.0,  # simsr_scale 1
    # DreamerV3's KL: 0.5 KL(sg(post) || prior) + 0.1 KL(post || sg(prior)), each step's KL clipped at 1 nat
    # (dyn_scale 0.5, rep_scale 0.1, kl_free 1.0): weight 0.6 times a 5 : 1 balance
    "kl.schedule": "constant",
    "kl.weight": 0.6,
    "kl.balance_ratio": 5.0,
    "kl.free_nats": 1.0,
    "network.belief_size": 512,  # dyn_deter 512
    "network.state_size": 32,  # dyn_stoch 32, each a categorical of dyn_discrete 32 classes
    "dreamer_v3.discrete_classes": 32,  # dyn_discrete 32 (unimix_ratio 0.01: the default)
    "dreamer_v3.two_hot_heads": True,  # reward_head / value_head: symlog_disc, 255 bins, outscale 0
    "network.hidden_size": 512,  # dyn_hidden 512, units 512 (reward, actor and value MLPs)
    "optim.model_lr": 1e-4,  # model_lr 1e-4 (opt_eps 1e-8, the default)
    "optim.actor_lr": 3e-5,  # actor_lr 3e-5
    "optim.value_lr": 3e-5,  # value_lr 3e-5
    "behavior.gamma": 0.997,  # discount 0.997 (discount_lambda 0.95, imag_horizon 15, actor_entropy 3e-4: the defaults)
    # DreamerV3's return normalisation (reward_EMA True: RewardEMA's 5th and 95th percentiles, alpha 1e-2)
    "dreamer_v3.return_normalisation": True,
    # actor_dist normal, actor_min_std 0.1 (behavior.actor_min_std's default), actor_max_std 1.0
    "dreamer_v3.bounded_normal_actor": True,
    # slow_value_target True, slow_target_update 1, slow_target_fraction 0.02
    "dreamer_v3.slow_value_fraction": 0.02,
    "schedule.batch_size": 16,  # batch_size 16
    "schedule.sequence_length": 64,  # batch_length 64
    "schedule.train_steps": 250,  # train_ratio 512 at batch 16 x 64: one gradient step per 2 agent steps
    "schedule.prefill_env_steps": 5000,  # prefill 2500 agent steps at action_repeat 2
}

# name -> (description, dotted overrides). Variants name their base first so the ablation
# command can derive them; "<task c>" means the task's Table II c (see :func:`task_relative`).
PRESETS: dict[str, tuple[str, dict[str, Any]]] = {
    "minco": ("MInCo: SimSiam + time-varying KL + cross inverse dynamics", _MINCO),
    "dreamer": ("Dreamer (v1, as in RePo's PyTorch code): reconstruction + constant KL, free nats 3", _DREAMER),
    "repo": ("RePo: no visual loss + dual (Lagrangian) KL toward a target", _REPO),
    "minco-no-inv": ("MInCo w/o INV (Fig. 9)", {**_MINCO, "loss.inverse_dynamics": "off"}),
    "minco-no-simsiam": (
        "MInCo w/o SimSiam (Fig. 9): two views kept for cross inverse dynamics",
        {**_MINCO, "loss.representation": "none"},
    ),
    "minco-no-tvd": (
        "MInCo w/o TVD (Fig. 9): constant beta, by default the task's Table II c",
        {**_MINCO, "kl.schedule": "constant", "kl.weight": "<task c>"},
    ),
    "repo-simsiam": ("RePo + SimSiam (Fig. 11a)", {**_REPO, "augmentation.views": 2, "loss.representation": "simsiam"}),
    "dreamer-tvd": ("Dreamer + TVD (Fig. 11b): Table II's a, b, c for the task", {**_DREAMER, "kl.schedule": "tvd"}),
    "tia": ("TIA: task and distractor models, masked joint reconstruction, distractor dissociated from the reward", _TIA),
    "iso-dream": (
        "Iso-Dream: controllable + action-free noncontrollable branches, inverse dynamics, three-part masked image",
        _ISO_DREAM,
    ),
    "iso-dream-rollout": (
        "Iso-Dream with its CARLA config's policy: attention over the noncontrollable branch's next 5 latents",
        {**_ISO_DREAM, "iso_dream.policy_window": 5},  # rollout_policy True, window 5
    ),
    "denoised-mdp": ("Denoised MDP: action-conditioned x and action-free y parts, policy on x, KL_y weighted beta", _DENOISED_MDP),
    "hrssm": ("HRSSM: masked online branch, EMA target, latent reconstruction and bisimulation (on this Dreamer backbone)", _HRSSM),
    # Not a method of the paper: the reference row every return is read against (what `learning_check.py`
    # compares with); it acts uniformly at random in training and evaluation and takes no gradient step.
    "random": ("Uniformly random actions, no training: the return a method must beat", {"behavior.policy": "uniform_random", "loss.probe_decoder": False}),
}

# Table II: (a, b, c) of beta = min(10^(a t - b), c), t = agent step. Keyed by DMC "domain-task";
# the paper gives one row for all of Realistic ManiSkill.
TABLE_II: dict[str, tuple[float, float, float]] = {
    "hopper-stand": (8e-5, 4.3, 0.015),
    "cheetah-run": (8e-5, 5.0, 0.007),
    "cartpole-swingup": (8e-5, 4.0, 0.0025),
    "walker-stand": (8e-5, 5.0, 0.15),
    "walker-walk": (8e-5, 5.0, 0.15),
    "walker-run": (8e-6, 5.0, 0.015),
    "maniskill": (8e-6, 4.0, 0.0025),
}


def table_ii_row(task_id: str) -> tuple[float, float, float] | None:
    """Table II's (a, b, c) for a task id such as ``dmc_distracted:walker-walk``; None if not listed."""
    suite, _, task = task_id.partition(":")
    if suite == "maniskill":
        return TABLE_II["maniskill"]
    return TABLE_II.get(task)


TASK_C = "<task c>"


def task_relative(value: Any, task_c: float) -> Any:
    """``value`` with the task's Table II c put in: ``"<task c>"`` is c, ``"<task c> * K"`` is K times
    c to 12 significant digits (a sweep around each task's c, e.g. of the w/o-TVD constant weight);
    other values unchanged."""
    if not isinstance(value, str) or not value.startswith(TASK_C):
        return value
    rest = value[len(TASK_C):].strip()
    if not rest:
        return task_c
    if rest.startswith("*"):
        try:
            return float(f"{float(rest[1:]) * task_c:.12g}")
        except ValueError:
            pass
    raise ConfigError(f"{value!r}: write {TASK_C!r} or '{TASK_C} * K' with a number K")


def preset_names() -> list[str]:
    """All method preset names."""
    return list(PRESETS)


def resolve_config(
    method: str,
    task: str,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
) -> RunConfig:
    """The fully resolved config for ``method`` on ``task`` with ``seed``.

    ``overrides`` maps dotted keys (``"kl.a"``, ``"env.videos"``, ``"schedule.total_env_steps"``)
    to values and is applied last; a value may be relative to the task's c (:func:`task_relative`).
    Tasks outside Table II keep the trainer's default (a, b, c), the authors' code defaults.
    """
    if method not in PRESETS:
        close = difflib.get_close_matches(method, PRESETS, n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise ConfigError(f"unknown method {method!r}.{hint} Known methods: {', '.join(PRESETS)}")
    try:
        parse_task_id(task)
    except UnknownTaskError as error:
        raise ConfigError(str(error)) from None
    tree = RunConfig().settings_tree()
    set_dotted(tree, "method", method)
    set_dotted(tree, "seed", seed)
    set_dotted(tree, "env.task", task)
    row = table_ii_row(task)
    if row is not None:
        for key, value in zip(("kl.a", "kl.b", "kl.c"), row):
            set_dotted(tree, key, value)
    task_c = tree["kl"]["c"]
    _, preset = PRESETS[method]
    for key, value in preset.items():
        set_dotted(tree, key, task_relative(value, task_c))
    for key, value in (overrides or {}).items():
        set_dotted(tree, key, task_relative(copy.deepcopy(value), task_c))
    return config_from_dict(tree)
