"""The resolved run config: every setting of the one trainer, validated.

A run is fully described by a :class:`RunConfig`. Methods (MInCo, Dreamer, RePo and the paper's
variants) are not code paths but presets of these settings (see :mod:`minco_cli.trainer.presets`).
Defaults are the paper's values (Appendix C) or, where the paper is silent, those of the authors'
code; every place where this project deviates from the authors is a named setting.

Step counters: budgets and intervals are in *environment* steps (the paper's "1M steps");
the time-varying KL weight is driven by the *agent* step counter, as in the authors' code
(see :func:`minco_cli.trainer.losses.tvd_kl_weight`).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    model_validator,
)

from minco_cli.envs.base import EnvSettings


class ConfigError(ValueError):
    """A config that cannot be run; the message names the setting."""


class _Section(BaseModel):
    # every number finite: NaN or infinity in a setting is a typo, never a value
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class NetworkConfig(_Section):
    """Sizes from Appendix C (Dreamer's architecture)."""

    cnn_depth: PositiveInt = Field(32, description="encoder channels depth x 1/2/4/8, decoder 4/2/1 (paper: 32)")
    embedding_size: PositiveInt = Field(1024, description="encoder output; 1024 for 64x64 inputs")
    belief_size: PositiveInt = Field(200, description="GRU deterministic state")
    state_size: PositiveInt = Field(30, description="Gaussian stochastic state")
    hidden_size: PositiveInt = Field(200, description="MLP width of RSSM, reward, actor and value heads")
    min_std: PositiveFloat = Field(0.1, description="std floor of prior and posterior")
    predictor_hidden: PositiveInt = Field(256, description="SimSiam predictor hidden width (authors: 256)")
    inverse_hidden: PositiveInt = Field(512, description="inverse dynamics MLP width")
    encoder: Literal["conv", "state_code"] = Field(
        "conv",
        description="conv: the paper's convolutional encoder; state_code (a diagnostic, not the paper): "
        "read the state vector from frames of the dmc option state_frames and map it to the embedding "
        "by an MLP of two hidden_size layers",
    )


class AugmentationConfig(_Section):
    """Random-shift views of each sampled sequence (Section IV-B)."""

    views: Literal[1, 2] = Field(2, description="1: no augmentation; 2: two random-shift views")
    max_shift: NonNegativeFloat = Field(
        0.05, description="largest shift, as a fraction of half the image (authors: 0.05, ~1.6 px)"
    )
    shift_per: Literal["sequence", "timestep"] = Field(
        "sequence",
        description="sequence: one shift per sequence, same at every step (the paper); "
        "timestep: one shift per time step shared by all sequences (what the authors' code does)",
    )


class KLConfig(_Section):
    """The weight beta of the KL term and KL balancing."""

    schedule: Literal["tvd", "constant", "dual"] = Field(
        "tvd", description="tvd: beta = min(10^(a t - b), c) (Eq. 12); constant: beta = weight; "
        "dual: RePo's Lagrangian beta driven toward target_kl"
    )
    a: float = Field(8e-6, description="Eq. 12 slope (per agent step)")
    b: float = Field(5.0, description="Eq. 12 offset: beta(0) = 10^-b")
    c: NonNegativeFloat = Field(0.007, description="Eq. 12 ceiling")
    weight: NonNegativeFloat = Field(1.0, description="beta for schedule=constant")
    free_nats: NonNegativeFloat = Field(0.0, description="KL below this many nats is not penalised (Dreamer: 3)")
    balance_ratio: PositiveFloat | None = Field(
        5.0, description="r in alpha = r/(r+1): prior trained with alpha, posterior with 1-alpha "
        "(Appendix C, r=5 as RePo); null: plain unbalanced KL (Dreamer)"
    )
    target_kl: NonNegativeFloat = Field(3.0, description="dual: KL target (RePo)")
    beta_lr: PositiveFloat = Field(1e-4, description="dual: Adam lr of log beta")
    init_beta: PositiveFloat = Field(1e-5, description="dual: initial beta")


class LossConfig(_Section):
    """Which terms the world-model objective has, and their scales."""

    representation: Literal["simsiam", "reconstruction", "none"] = "simsiam"
    inverse_dynamics: Literal["cross", "difference", "off"] = Field(
        "cross", description="cross: MInCo's cross-view inverse dynamics (Eq. 13-14); difference: a_t predicted from "
        "the difference of consecutive embeddings of one view, unit-variance Gaussian (Iso-Dream's code); off"
    )
    inverse_likelihood: Literal["gaussian", "squared"] = Field(
        "gaussian", description="gaussian: NLL of a learned-std Gaussian (authors' code); "
        "squared: the squared error written in the paper (Eq. 14)"
    )
    rssm_views: Literal["both", "first"] = Field(
        "both", description="with two views: both: filter both views through the RSSM and average "
        "their KL terms (authors' code); first: only view 1"
    )
    probe_decoder: bool = Field(
        True, description="train a decoder on detached latents, for visualisation only (Fig. 7-8)"
    )
    probe_sequences: PositiveInt | None = Field(
        8,
        description="sequences of each batch the probe decoder trains on (it never feeds the agent); "
        "null: the whole batch, as the authors (about a fifth of a MInCo step's time at batch 50)",
    )
    probe_clip: Literal["shared", "separate"] = Field(
        "shared", description="shared: the probe decoder's gradient is clipped together with the rest of the "
        "world model's (the authors); separate: the probe decoder's gradient and the rest's are each clipped to "
        "optim.grad_clip on their own (no effect when the decoder is the reconstruction model)",
    )
    reward_overshoot_steps: NonNegativeInt = Field(
        0, description="0: the reward is predicted from each filtered latent only (the paper); K: also from the "
        "prior rolled 1..K steps ahead of each filtered latent with the replay's actions, a `reward_overshoot` "
        "term (needs loss.scales.reward_overshoot); a deviation, not in the paper or the authors' code"
    )
    embedding_prediction: bool = Field(
        False, description="false: the latent is taught by the reward and the KL only (the paper); true: also an "
        "`embedding_prediction` term, a head on view 1's filtered latent predicting the encoder's embedding of the "
        "last view's frame at that step (negative cosine, stop-gradient on the embedding), which asks the latent for "
        "what the SimSiam-trained embedding holds (needs loss.scales.embedding_prediction); a deviation, not in the "
        "paper or the authors' code",
    )
    scales: dict[str, NonNegativeFloat] = Field(
        default_factory=lambda: {
            "reward": 1.0,
            "kl": 1.0,
            "simsiam": 1.0,
            "reconstruction": 1.0,
            "inverse_dynamics": 1.0,
            "probe": 1.0,
        },
        description="weight of each world-model loss term; every active term must have one",
    )


class BehaviorConfig(_Section):
    """Dreamer's actor-critic in imagination."""

    horizon: int = Field(
        15, description="imagination horizon as the authors count it: start state + 14 imagined steps"
    )
    gamma: float = Field(0.99, gt=0, le=1)
    lambda_: float = Field(0.95, ge=0, le=1, alias="lambda")
    action_entropy_scale: float = 3e-4
    actor_mean_scale: float = 5.0
    actor_min_std: NonNegativeFloat = 0.1
    actor_init_std: float = 0.0
    action_samples: PositiveInt = Field(
        100, description="samples used for the tanh-Gaussian's entropy and mode (authors: 100)"
    )
    actor_gradient: Literal["dynamics", "reinforce"] = Field(
        "dynamics", description="dynamics: the actor maximises the lambda-returns by backpropagating through the "
        "imagined dynamics (Dreamer v1, the authors); reinforce: the likelihood-ratio gradient of the imagined "
        "actions, weighted by their advantage over the value (DreamerV2's actor_grad: reinforce), no gradient "
        "through the world model",
    )
    actor_value_gradient: Literal["through", "detached"] = Field(
        "through", description="through: the actor's lambda-returns backpropagate into the imagined states through the "
        "value's input as well as the rewards' (Dreamer v1, the authors); detached: the values in those returns are "
        "constants to the actor, which then follows the predicted rewards alone (a deviation, for diagnosis)",
    )
    target_value_every: PositiveInt | None = Field(
        None, description="the lambda-returns bootstrap from a copy of the value, refreshed from it every this many "
        "value steps, which is also reinforce's baseline (DreamerV2's slow_target True, slow_target_update 100, "
        "slow_target_fraction 1; a deviation from the authors' Dreamer v1); null: from the value being trained (the authors)",
    )
    policy: Literal["learned", "uniform_random"] = Field(
        "learned", description="learned: the actor, trained as above; uniform_random: uniformly random actions "
        "in training and evaluation and no gradient steps (the `random` preset, the return others are read against)",
    )

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False)


class OptimConfig(_Section):
    model_lr: PositiveFloat = 3e-4
    actor_lr: PositiveFloat = 8e-5
    value_lr: PositiveFloat = 8e-5
    grad_clip: PositiveFloat = 100.0
    adam_eps: PositiveFloat = 1e-8


class ScheduleConfig(_Section):
    """Budget and cadence, in environment steps (action repeat included)."""

    total_env_steps: PositiveInt = Field(1_000_000, description="policy-phase budget, prefill not counted")
    prefill_env_steps: NonNegativeInt = Field(10_000, description="random-action steps before training (authors: 5000 agent steps)")
    train_every_env_steps: PositiveInt = 1000
    train_steps: PositiveInt = Field(100, description="gradient steps per training round")
    batch_size: PositiveInt = 50
    sequence_length: int = 50
    eval_every_env_steps: PositiveInt = 10_000
    eval_episodes: PositiveInt = Field(1, description="episodes per evaluation (authors: 1)")
    checkpoint_every_env_steps: PositiveInt = Field(10_000, description="checkpoints are taken at the first episode end past each multiple")
    model_warmup_steps: NonNegativeInt = Field(
        0, description="gradient steps of the world model and the value, not the actor, on the prefill data before "
        "the policy phase (not in the authors' code; Dreamer's own code pretrains 100 steps); 0: none, as the authors",
    )
    wall_clock_budget_minutes: PositiveFloat | None = Field(
        None, description="end training once the run's wall time (summed over resumes, prefill included) reaches "
        "this, then evaluate once and finish; a run so stopped depends on the machine's speed. None: train for "
        "total_env_steps, as the authors",
    )


class ReplayConfig(_Section):
    capacity: PositiveInt | None = Field(None, description="frames kept; null: the whole run, nothing evicted")
    sampling: Literal["across_episodes", "within_episode"] = Field(
        "across_episodes", description="across_episodes: sequence starts uniform over the stored rows, so every stored "
        "step has equal weight, and the recurrent state is reset where a sequence enters a new episode (the authors' "
        "buffer); within_episode: sequences never cross an episode, so its first and last steps are sampled less often",
    )
    storage: Literal["memmap", "memory"] = Field(
        "memmap", description="memmap: file-backed arrays in the run directory; memory: RAM, saved whole at checkpoints"
    )
    prefetch: Literal["auto", "on", "off"] = Field(
        "auto", description="gather the next batch and copy it to the device in a background thread while the "
        "current gradient step runs: the same batches in the same order; auto: on with CUDA, off on a CPU (where "
        "a step takes seconds and sampling milliseconds: docs/benchmarks.md)",
    )
    keep: Literal["always", "until_done", "never"] = Field(
        "until_done", description="the replay/ directory after a session: always kept; until_done: deleted when the "
        "run is done (checkpoints kept); never: also deleted (with the checkpoint) when a run stops early, "
        "so its next attempt starts over"
    )


# Settings added after results were made, and their defaults: ``config.json`` leaves each out while
# it is at its default, so the configs and job hashes of those results stay valid.
LATER_SETTINGS_DEFAULTS: dict[str, Any] = {
    "schedule.model_warmup_steps": 0,
    "behavior.policy": "learned",
    "behavior.actor_gradient": "dynamics",
    "behavior.actor_value_gradient": "through",
    "behavior.target_value_every": None,
    "env.train_time_limit": None,
    "loss.reward_overshoot_steps": 0,
    "loss.embedding_prediction": False,
    "network.encoder": "conv",
    "schedule.wall_clock_budget_minutes": None,
    "replay.prefetch": "auto",
}

# Settings that decide what stays on disk or how batches reach the device, not what is learned: a
# job's hash leaves them out, so changing one never trains a finished run again, and a run resumes
# under a new value.
UNHASHED_SETTINGS = ("replay.keep", "replay.prefetch")
# Settings that decide how fast a run goes, not what it learns: a run resumes under a new value (a
# run started on 2 threads may go on with 8), and ``config.json`` then records the new one.
EXECUTION_SETTINGS = ("threads",)
# The frame size every network is built for (Dreamer's and the paper's 64 x 64).
IMAGE_SIZE = 64
# What a run under ``behavior.policy: uniform_random`` reads (with ``method`` and ``seed``, which
# name it): the environment, the step budget, the evaluation cadence and the policy. It builds a
# model that it never trains or consults, so any other setting leaves its actions and returns
# exactly as they are; two such runs that differ only there are one experiment.
RANDOM_POLICY_SETTINGS = (
    "method",
    "seed",
    "env.",
    "behavior.policy",
    "schedule.total_env_steps",
    "schedule.prefill_env_steps",
    "schedule.eval_every_env_steps",
    "schedule.eval_episodes",
    "schedule.wall_clock_budget_minutes",
)


def reads_every_setting(policy: str) -> bool:
    """Whether a run whose ``behavior.policy`` is ``policy`` reads every setting: all but a uniformly random policy."""
    return policy != "uniform_random"


def reads_setting(policy: str, dotted_key: str) -> bool:
    """Whether a run whose ``behavior.policy`` is ``policy`` reads ``dotted_key`` (e.g. ``kl.a``):
    every run reads every setting, except a uniformly random policy (``RANDOM_POLICY_SETTINGS``)."""
    if reads_every_setting(policy):
        return True
    return any(dotted_key == name or (name.endswith(".") and dotted_key.startswith(name)) for name in RANDOM_POLICY_SETTINGS)


def policy_of(config: Mapping[str, Any]) -> str:
    """``behavior.policy`` of a config written as a nested dict (``config.json`` leaves out defaults)."""
    return str(config.get("behavior", {}).get("policy", "learned"))


def read_settings(config: Mapping[str, Any]) -> dict[str, Any]:
    """A resolved config (as a nested dict) less the settings its policy never reads (a shallow
    copy where it reads them all)."""
    policy = policy_of(config)
    if reads_every_setting(policy):
        return dict(config)

    def kept(node: Mapping[str, Any], prefix: str) -> dict[str, Any]:
        view: dict[str, Any] = {}
        for key, value in node.items():
            dotted = f"{prefix}{key}"
            if isinstance(value, Mapping) and value and not reads_setting(policy, dotted):
                inner = kept(value, f"{dotted}.")
                if inner:
                    view[key] = inner
            elif reads_setting(policy, dotted):
                view[key] = value
        return view

    return kept(config, "")


class DiagnosticsConfig(_Section):
    grad_cosine_every: NonNegativeInt = Field(
        0, description="every K gradient steps, log cos(grad KL, grad representation) on the encoder (Fig. 5); 0: off"
    )


class BranchConfig(_Section):
    """One latent branch of the world model: an RSSM (belief + stochastic state) with its options."""

    name: str = Field("main", pattern=r"^[a-z][a-z0-9_]*$", description="names the branch's modules and loss terms")
    action_conditioned: bool = Field(
        True, description="false: the branch's transition sees no action (a zero-width action input)"
    )
    encoder: Literal["own", "shared"] = Field(
        "own", description="own: the branch has its own encoder; shared: it filters the first branch's embeddings"
    )
    belief_size: PositiveInt | None = Field(None, description="null: network.belief_size")
    state_size: PositiveInt | None = Field(None, description="null: network.state_size")
    kl_free_nats_over: Literal["step", "mean"] = Field(
        "step", description="step: each step's KL is clipped at kl.free_nats, then averaged (RePo's PyTorch Dreamer); "
        "mean: the batch's mean KL is clipped (Dreamer v1's and TIA's TensorFlow code)"
    )
    reward_dissociation: bool = Field(
        False, description="TIA: an adversary head learns to predict the reward from this branch's detached latent, "
        "and the branch is trained to make it fail (term reward_dissociation_<name>, a negated reward NLL)"
    )
    own_reconstruction: bool = Field(
        False, description="a decoder of this branch's latent alone also reconstructs the frame (term "
        "reconstruction_<name>; TIA's distractor-only reconstruction)"
    )
    free_nats: NonNegativeFloat | None = Field(
        None, description="KL below this many nats is not penalised in this branch's KL term; null: kl.free_nats "
        "(Denoised MDP: 3 on x, 0 on y)"
    )


class WorldConfig(_Section):
    """Which latent branches the world model has and what reads which (see :mod:`minco_cli.trainer.branches`).

    The default, one action-conditioned branch that everything reads, is the MInCo/Dreamer/RePo
    world model. The first branch keeps the single-branch modules' names (``encoder``, ``rssm``)
    and its KL is the ``kl`` term; a further branch ``name`` adds modules ``<name>_encoder`` /
    ``<name>_rssm`` and a ``kl_<name>`` term (weighted by the same KL schedule times its scale).
    """

    branches: tuple[BranchConfig, ...] = Field((BranchConfig(),), min_length=1)
    reward_branches: tuple[str, ...] = Field(("main",), min_length=1, description="the reward head reads these branches' latents")
    policy_branches: tuple[str, ...] = Field(
        ("main",), min_length=1, description="actor and value read these branches' latents, and no other"
    )
    reward_heads: Literal["joint", "per_branch"] = Field(
        "joint", description="joint: one reward head on the reward branches' latents concatenated; per_branch: a "
        "head per reward branch, the predicted reward their sum (Denoised MDP's r_x(x) + r_y(y))"
    )
    imagined_reward_branches: tuple[str, ...] | None = Field(
        None, description="per_branch: the reward branches whose heads score imagined steps (imagination rolls these "
        "and the policy branches, no other); null: every reward branch (Denoised MDP: x alone)"
    )
    decoding: Literal["joint", "masked"] = Field(
        "joint", description="joint: one decoder on all branches' latents concatenated; masked: a decoder per "
        "branch, their images mixed per pixel by a softmax over the branches' learned mask logits"
    )
    mask_channels: PositiveInt = Field(
        3, description="masked: mask feature channels each branch decoder outputs besides its image; a 1x1 "
        "convolution maps all branches' features to one logit per branch"
    )
    reward_adversary_steps: PositiveInt = Field(
        20, description="reward_dissociation: Adam steps of each adversary head on the batch's detached latents "
        "before the dissociation term is taken (TIA: num_reward_opt_iters)"
    )
    reward_adversary_lr: PositiveFloat = Field(6e-4, description="reward_dissociation: the adversary heads' Adam lr (TIA: disen_reward_lr)")
    clip: Literal["together", "per_branch"] = Field(
        "together", description="together: the world model's gradient is clipped as loss.probe_clip says; per_branch: "
        "each branch's modules (encoder, RSSM, own decoder; the reward head with the first reward branch, other heads "
        "with the first branch) and the decoder are each clipped to optim.grad_clip on their own (TIA's one optimiser each)"
    )

    def branch_names(self) -> list[str]:
        return [branch.name for branch in self.branches]


class IsoDreamConfig(_Section):
    """Iso-Dream's own parts (Pan et al., NeurIPS 2022; see :mod:`minco_cli.trainer.iso_dream`).

    Defaults are the reference code's DMC config (panmt/Iso-Dream ``configs.yaml``: defaults + dmc).
    """

    enabled: bool = Field(
        False, description="build Iso-Dream's world model: world.branches' single branch is the controllable one; "
        "it adds the action-free noncontrollable branch, the static background and the three-part image"
    )
    teacher_forced_steps: PositiveInt = Field(
        40, description="filtered steps of each training sequence in which the noncontrollable branch reads the "
        "previous frame's embedding; the later steps read zeros, open loop (reference free_step, DMC: 40)"
    )
    background_frames: PositiveInt = Field(
        10, description="first frames of each sequence whose background embeddings the static-background decoder "
        "reads (reference init_frame: 10)"
    )
    policy_window: NonNegativeInt = Field(
        0, description="0: actor and value read the controllable latent (reference DMC config, rollout_policy: "
        "False); W: they read it plus attention over the noncontrollable branch's current latent and W - 1 "
        "latents rolled ahead (reference CARLA config: rollout_policy: True, window: 5)"
    )


class HRSSMConfig(_Section):
    """HRSSM's own parts (Sun et al., ICML 2024; see :mod:`minco_cli.trainer.hrssm`).

    Defaults are the reference code's (bit1029public/HRSSM: ``configs.yaml`` defaults, ``dreamer.py``'s
    arguments); each description ends with the reference's name and value.
    """

    enabled: bool = Field(
        False, description="build HRSSM's world model: world.branches' single branch is the online one and filters "
        "masked frames; EMA target copies of its encoder, RSSM and projection filter the unmasked frames; adds the "
        "latent_reconstruction and bisimulation terms"
    )
    mask_ratio: float = Field(
        0.5, ge=0, lt=1, description="fraction of the mask grid's cells set to mid-grey in the online branch's frames "
        "(mask_ratio 0.5)"
    )
    patch_size: PositiveInt = Field(
        10, description="the mask grid has env.image_size // patch_size cells a side, scaled up to the image by "
        "nearest neighbour (patch_size 10: 6 x 6 cells at 64 px)"
    )
    mask_block_steps: PositiveInt = Field(
        4, description="consecutive frames of a sequence that share one spatial mask (a space-time cube); each block "
        "draws its own, the same for every sequence of the batch (block_size 4)"
    )
    projection_size: PositiveInt = Field(
        32, description="width of the linear projection (no bias) of a latent that the latent reconstruction compares "
        "(dyn_cont_stoch_size 32)"
    )
    encoder_tau: float = Field(
        0.05, gt=0, le=1, description="after every model step, target encoder <- tau * online + (1 - tau) * target "
        "(encoder_tau 0.05)"
    )
    rssm_tau: float = Field(0.05, gt=0, le=1, description="the same for the target RSSM and projection (dynamics_tau 0.05)")
    bisimulation_discount: float = Field(
        0.99, ge=0, le=1, description="weight of the next-latent distance in the bisimulation target (simsr_discount 0.99)"
    )
    imagine_from: Literal["target", "online"] = Field(
        "target", description="imagination starts from each filtered step's online belief with the state of the target "
        "posterior (the reference's start, true_post) or of the online posterior"
    )


class DreamerV3Config(_Section):
    """Parts of the DreamerV3 backbone (Hafner et al., 2023), each off by default (the Dreamer v1/v2 backbone).

    Defaults are NM512/dreamerv3-torch's, the code HRSSM builds on.
    """

    discrete_classes: PositiveInt | None = Field(
        None, description="each of the network.state_size stochastic variables is a categorical of this many classes, "
        "sampled one-hot with straight-through gradients (dyn_discrete 32); null: the Gaussian stochastic state"
    )
    unimix: float = Field(0.01, ge=0, lt=1, description="with discrete_classes: the uniform share mixed into every categorical (unimix_ratio 0.01)")
    two_hot_heads: bool = Field(
        False, description="the reward and value heads predict a softmax over bins evenly spaced in symlog space, trained "
        "by the cross-entropy with the target's symlog two-hot encoding, output layer zero-initialised "
        "(DiscDist, outscale 0); false: unit-variance Gaussian heads"
    )
    two_hot_bins: int = Field(255, ge=2, description="with two_hot_heads: the bins, evenly spaced over [-20, 20] in symlog space (255)")
    bounded_normal_actor: bool = Field(
        False, description="the actor is a Gaussian with mean tanh(m) and std (actor_max_std - behavior.actor_min_std) "
        "sigmoid(s + 2) + behavior.actor_min_std, its samples scaled back onto +-1 where they leave it (actor_dist: "
        "normal); false: the tanh-squashed Gaussian of behavior.actor_mean_scale and actor_init_std (Dreamer v1)"
    )
    actor_max_std: PositiveFloat = Field(1.0, description="with bounded_normal_actor: the actor's largest std (actor_max_std 1.0)")
    slow_value_fraction: float | None = Field(
        None, gt=0, le=1, description="a slow copy of the value, moved this fraction toward it after every value step; "
        "the value loss adds the value's NLL of the slow copy's prediction, which holds the value near its recent "
        "past (slow_value_target True, slow_target_update 1, slow_target_fraction 0.02); null: no slow copy"
    )
    return_normalisation: bool = Field(
        False, description="the actor maximises the advantage (R - v) / max(1, P_high - P_low) of its lambda-returns R, "
        "P each an EMA of a percentile of the batch's returns (reward_EMA: RewardEMA); false: the raw returns"
    )
    return_percentiles: tuple[float, float] = Field(
        (0.05, 0.95), description="the low and high percentiles, as fractions (RewardEMA range 0.05, 0.95)"
    )
    return_percentile_rate: float = Field(
        0.01, gt=0, le=1, description="per gradient step, P <- rate * percentile + (1 - rate) * P, from P = 0 (RewardEMA alpha 1e-2)"
    )

    @model_validator(mode="after")
    def _check_percentiles(self) -> DreamerV3Config:
        low, high = self.return_percentiles
        if not 0 <= low < high <= 1:
            raise ValueError(f"dreamer_v3.return_percentiles must be 0 <= low < high <= 1, got {self.return_percentiles}")
        return self


class RunConfig(_Section):
    """Everything one training run needs, and nothing else."""

    method: str = "minco"
    seed: int = Field(0, ge=0, le=2**31 - 1)
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: PositiveInt | None = Field(None, description="torch CPU threads; null: torch's default")
    precision: Literal["fp32", "bf16", "auto"] = Field(
        "fp32",
        description="fp32: float32 everywhere (the authors); bf16: bfloat16 autocast for convolutions, "
        "matmuls and recurrent cells, with float32 weights, optimiser state, latent state and losses; "
        "auto: bf16 where the hardware runs it fast (CUDA GPUs with bf16, CPUs with AMX), else fp32",
    )
    env: EnvSettings = EnvSettings()
    network: NetworkConfig = NetworkConfig()
    augmentation: AugmentationConfig = AugmentationConfig()
    kl: KLConfig = KLConfig()
    loss: LossConfig = LossConfig()
    behavior: BehaviorConfig = BehaviorConfig()
    optim: OptimConfig = OptimConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    replay: ReplayConfig = ReplayConfig()
    diagnostics: DiagnosticsConfig = DiagnosticsConfig()
    world: WorldConfig = WorldConfig()
    iso_dream: IsoDreamConfig = IsoDreamConfig()
    hrssm: HRSSMConfig = HRSSMConfig()
    dreamer_v3: DreamerV3Config = DreamerV3Config()

    @model_validator(mode="after")
    def _check_consistent(self) -> RunConfig:
        for problem in consistency_problems(self):
            raise ValueError(problem)
        return self

    def active_losses(self) -> list[str]:
        """Names of the world-model loss terms this config trains."""
        return active_losses(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict, the form written to ``config.json`` and hashed into a job's id.

        The ``world`` section is left out while it is the single-branch default, so the configs and
        job hashes of runs made before it existed stay valid (``config_from_dict`` fills it back in).
        """
        tree = self.settings_tree()
        if self.world == WorldConfig():
            del tree["world"]
        # likewise the iso_dream section, off in every other method
        if self.iso_dream == IsoDreamConfig():
            del tree["iso_dream"]
        if self.hrssm == HRSSMConfig():
            del tree["hrssm"]
        if self.dreamer_v3 == DreamerV3Config():
            del tree["dreamer_v3"]
        # and single settings added later, while at their default
        for key, default in LATER_SETTINGS_DEFAULTS.items():
            section, leaf = key.split(".")
            if tree[section][leaf] == default:
                del tree[section][leaf]
        return tree

    def settings_tree(self) -> dict[str, Any]:
        """Every setting as a plain dict, the ``world`` section included (the tree overrides are set in)."""
        return self.model_dump(mode="json", by_alias=True)


def active_losses(config: RunConfig) -> list[str]:
    """Names of the world-model loss terms a config trains, in a fixed order."""
    loss = config.loss
    names = ["reward", "kl"]
    if loss.representation != "none":
        names.append(loss.representation)
    if loss.inverse_dynamics != "off":
        names.append("inverse_dynamics")
    if loss.probe_decoder and loss.representation != "reconstruction":
        names.append("probe")
    if loss.reward_overshoot_steps:
        names.append("reward_overshoot")
    if loss.embedding_prediction:
        names.append("embedding_prediction")
    names += [f"{term}_{branch}" for branch in config.world.branch_names()[1:] for term in BRANCH_LOSS_TERMS]
    for branch in config.world.branches:
        if branch.reward_dissociation:
            names.append(f"reward_dissociation_{branch.name}")
        if branch.own_reconstruction:
            names.append(f"reconstruction_{branch.name}")
    if config.hrssm.enabled:
        names += HRSSM_LOSS_TERMS
    return names


# the loss terms hrssm.enabled adds
HRSSM_LOSS_TERMS = ("latent_reconstruction", "bisimulation")


# loss terms every branch after the first adds, each named ``<term>_<branch>``
BRANCH_LOSS_TERMS = ("kl",)


def world_problems(world: WorldConfig, kl_schedule: str) -> list[str]:
    """Contradictions within the ``world`` section (and with the KL schedule)."""
    names = world.branch_names()
    problems = []
    if len(set(names)) != len(names):
        problems.append(f"world.branches: branch names must differ, got {names}")
    if world.branches[0].encoder != "own":
        problems.append("world.branches: the first branch must have its own encoder (encoder: own); others may share it")
    for key in ("reward_branches", "policy_branches"):
        unknown = [name for name in getattr(world, key) if name not in names]
        if unknown:
            problems.append(f"world.{key} names unknown branch(es) {unknown}; branches: {names}")
    imagined = world.imagined_reward_branches
    if imagined is not None:
        if world.reward_heads != "per_branch":
            problems.append("world.imagined_reward_branches needs world.reward_heads=per_branch (a joint head reads every reward branch)")
        outside = [name for name in imagined if name not in world.reward_branches]
        if outside or not imagined:
            problems.append(f"world.imagined_reward_branches must name some of world.reward_branches {list(world.reward_branches)}, got {list(imagined)}")
    read = {*world.reward_branches, *world.policy_branches}
    dissociated_and_read = [branch.name for branch in world.branches if branch.reward_dissociation and branch.name in read]
    if dissociated_and_read:
        problems.append(
            f"world.branches: {dissociated_and_read} dissociated from the reward (reward_dissociation) cannot be read "
            "by world.reward_branches or world.policy_branches"
        )
    if kl_schedule == "dual" and len(names) > 1:
        problems.append("kl.schedule=dual drives one KL toward its target: it needs a single world.branches entry")
    return problems


def iso_dream_problems(config: RunConfig) -> list[str]:
    """Settings the ``iso_dream`` section needs elsewhere."""
    settings = config.iso_dream
    if not settings.enabled:
        return ["iso_dream.policy_window needs iso_dream.enabled"] if settings.policy_window else []
    problems = []
    if config.augmentation.views != 1:
        problems.append("iso_dream.enabled needs augmentation.views=1 (its code trains on unshifted frames)")
    if config.loss.representation != "reconstruction":
        problems.append("iso_dream.enabled needs loss.representation=reconstruction (of its three-part image)")
    if config.loss.inverse_dynamics == "cross":
        problems.append("iso_dream.enabled takes loss.inverse_dynamics=difference or off (cross pairs two views)")
    if len(config.world.branches) != 1:
        problems.append("iso_dream.enabled: world.branches holds only the controllable branch (the noncontrollable one is Iso-Dream's own)")
    if config.schedule.sequence_length < settings.background_frames:
        problems.append(
            f"schedule.sequence_length={config.schedule.sequence_length} is shorter than "
            f"iso_dream.background_frames={settings.background_frames}"
        )
    return problems


def hrssm_problems(config: RunConfig) -> list[str]:
    """Settings the ``hrssm`` section needs elsewhere."""
    settings = config.hrssm
    if not settings.enabled:
        return [] if settings == HRSSMConfig() else ["the hrssm settings need hrssm.enabled"]
    problems = []
    if len(config.world.branches) != 1:
        problems.append("hrssm.enabled: world.branches holds only the online branch (the target is HRSSM's own)")
    if config.augmentation.views != 1:
        problems.append("hrssm.enabled needs augmentation.views=1 (its online view is the masked frame, the target's the frame)")
    if config.iso_dream.enabled:
        problems.append("hrssm.enabled and iso_dream.enabled build different world models: choose one")
    if config.loss.representation != "none" or config.loss.probe_decoder:
        problems.append(
            "hrssm.enabled takes loss.representation=none and loss.probe_decoder=false: the reference has no pixel "
            "decoder, and a decoder here would take the masked frames as its targets"
        )
    if settings.patch_size > config.env.image_size:
        problems.append(f"hrssm.patch_size={settings.patch_size} is larger than env.image_size={config.env.image_size}")
    return problems


def dreamer_v3_problems(config: RunConfig) -> list[str]:
    """DreamerV3 backbone parts that the rest of the config cannot take."""
    dreamer_v3, problems = config.dreamer_v3, []
    if dreamer_v3.two_hot_heads and config.world.reward_heads != "joint":
        problems.append(
            "dreamer_v3.two_hot_heads needs world.reward_heads=joint (a per-branch sum of rewards has no two-hot distribution)"
        )
    if dreamer_v3.discrete_classes is not None and config.iso_dream.enabled:
        problems.append("dreamer_v3.discrete_classes is not available with iso_dream.enabled (its noncontrollable RSSM is Gaussian)")
    return problems


def consistency_problems(config: RunConfig) -> list[str]:
    """Contradictory settings, each as a message naming the settings involved."""
    problems = world_problems(config.world, config.kl.schedule) + iso_dream_problems(config) + hrssm_problems(config)
    problems += dreamer_v3_problems(config)
    views = config.augmentation.views
    if config.loss.representation == "simsiam" and views != 2:
        problems.append("loss.representation=simsiam needs augmentation.views=2 (two random-shift views)")
    if config.loss.inverse_dynamics == "cross" and views != 2:
        problems.append("loss.inverse_dynamics=cross needs augmentation.views=2 (it pairs the two views)")
    overshoot = config.loss.reward_overshoot_steps
    if overshoot and overshoot > config.schedule.sequence_length - 2:
        problems.append(
            f"loss.reward_overshoot_steps={overshoot} leaves no latent to roll that far: at most "
            f"schedule.sequence_length - 2 = {config.schedule.sequence_length - 2}"
        )
    if overshoot and config.iso_dream.enabled:
        problems.append("loss.reward_overshoot_steps is for RSSM branches; Iso-Dream's noncontrollable branch is not one")
    if config.env.image_size != IMAGE_SIZE:
        problems.append(
            f"env.image_size={config.env.image_size}: the networks take {IMAGE_SIZE} x {IMAGE_SIZE} frames (the paper's; "
            "the encoder's four stride-2 convolutions and the decoders are built for that size)"
        )
    state_frames = config.env.options.get("state_frames") is True
    if (config.network.encoder == "state_code") != state_frames:
        problems.append(
            "network.encoder=state_code and the dmc env option state_frames=true go together (one reads what the "
            f"other writes); got network.encoder={config.network.encoder} and state_frames={config.env.options.get('state_frames', False)}"
        )
    if config.network.encoder == "state_code" and config.iso_dream.enabled:
        problems.append("network.encoder=state_code is not available with iso_dream.enabled (its branches have their own conv encoders)")
    if config.loss.embedding_prediction and config.iso_dream.enabled:
        problems.append("loss.embedding_prediction is not available with iso_dream.enabled (its world model has its own terms)")
    missing = [name for name in active_losses(config) if name not in config.loss.scales]
    if missing:
        problems.append(f"loss.scales has no scale for active loss term(s) {missing}")
    known = list(dict.fromkeys([*_LOSS_NAMES, *active_losses(config)]))
    unknown = sorted(set(config.loss.scales) - set(known))
    if unknown:
        problems.append(f"loss.scales has unknown term(s) {unknown}; known: {known}")
    if config.env.action_repeat < 1 or config.env.time_limit < 1:
        return ["env.action_repeat and env.time_limit must be >= 1"]
    if config.env.train_time_limit is not None and config.env.train_time_limit < config.env.action_repeat:
        return [f"env.train_time_limit={config.env.train_time_limit} must be >= env.action_repeat={config.env.action_repeat}"]
    schedule = config.schedule
    if schedule.eval_every_env_steps > schedule.total_env_steps:
        problems.append(
            f"schedule.eval_every_env_steps={schedule.eval_every_env_steps} is past the budget "
            f"schedule.total_env_steps={schedule.total_env_steps}: the run would end without evaluating what it learned"
        )
    if schedule.sequence_length < 3:
        problems.append("schedule.sequence_length must be >= 3")
    limit_name = "env.time_limit" if config.env.train_time_limit is None else "env.train_time_limit"
    min_episode = config.env.episode_limit("train") // config.env.action_repeat + 1
    if schedule.sequence_length > min_episode:
        problems.append(
            f"schedule.sequence_length={schedule.sequence_length} is longer than an episode "
            f"({min_episode} frames = {limit_name} / env.action_repeat + 1): the first training round may have "
            "only one stored episode"
        )
    if schedule.prefill_env_steps < config.env.action_repeat:
        problems.append("schedule.prefill_env_steps must be >= env.action_repeat: training samples need a stored episode")
    for key in ("train_every_env_steps", "eval_every_env_steps", "checkpoint_every_env_steps"):
        if getattr(schedule, key) % config.env.action_repeat:
            problems.append(f"schedule.{key} must be a multiple of env.action_repeat={config.env.action_repeat}")
    capacity = config.replay.capacity
    if capacity is not None and config.replay.storage == "memmap" and capacity < total_frames(config):
        problems.append(
            "replay.storage=memmap keeps resumes exact only without eviction: set replay.capacity "
            f">= {total_frames(config)} (or null), or use replay.storage=memory"
        )
    if config.behavior.horizon < 2:
        problems.append("behavior.horizon must be >= 2")
    return problems


_LOSS_NAMES = ("reward", "kl", "simsiam", "reconstruction", "inverse_dynamics", "probe")


def total_frames(config: RunConfig) -> int:
    """Upper bound on frames a run stores: every agent step plus one final frame per episode."""
    repeat = config.env.action_repeat
    agent_steps = (config.schedule.total_env_steps + config.schedule.prefill_env_steps) // repeat
    episode_steps = max(1, config.env.episode_limit("train") // repeat)
    # the prefill completes whole episodes, so allow one extra episode
    return agent_steps + episode_steps + agent_steps // episode_steps + 2


def set_dotted(tree: dict[str, Any], dotted_key: str, value: Any) -> None:
    """Set ``tree['a']['b'] = value`` for ``dotted_key='a.b'``, naming the key on a bad path."""
    parts = dotted_key.split(".")
    node = tree
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part)
        if not isinstance(child, dict):
            raise ConfigError(_unknown_key_message(".".join(parts[: depth + 1]), node))
        node = child
    leaf = parts[-1]
    if leaf not in node and not (len(parts) >= 2 and parts[-2] in _FREE_FORM_DICTS):
        raise ConfigError(_unknown_key_message(dotted_key, node))
    node[leaf] = value


# dict-valued settings whose keys are free-form (anything may be added)
_FREE_FORM_DICTS = {"options", "scales"}


def _unknown_key_message(dotted_key: str, siblings: Mapping[str, Any]) -> str:
    leaf = dotted_key.rsplit(".", 1)[-1]
    close = difflib.get_close_matches(leaf, list(siblings), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else f"; valid keys: {', '.join(siblings)}"
    return f"unknown setting {dotted_key!r}{hint}"


def config_from_dict(tree: Mapping[str, Any]) -> RunConfig:
    """Validate a nested dict into a :class:`RunConfig`, raising :class:`ConfigError` naming the setting."""
    try:
        return RunConfig.model_validate(dict(tree))
    except ValidationError as error:
        raise ConfigError(_format_validation_error(error, tree)) from None


def _format_validation_error(error: ValidationError, tree: Mapping[str, Any]) -> str:
    lines = []
    for issue in error.errors():
        location = ".".join(str(part) for part in issue["loc"])
        message = issue["msg"]
        if issue["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
            parent: Any = RunConfig().settings_tree()
            for part in issue["loc"][:-1]:
                parent = parent.get(str(part), {}) if isinstance(parent, dict) else {}
            lines.append(_unknown_key_message(location, parent if isinstance(parent, dict) else {}))
        elif location:
            lines.append(f"{location}: {message}")
        else:
            lines.append(message.removeprefix("Value error, "))
    return "; ".join(lines)
