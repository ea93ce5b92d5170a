"""Every loss of the trainer as a small pure function.

Equation numbers refer to the paper (``shared/paper/minco_paper.tex``). Losses are minimised, so
the paper's objectives J (maximised) appear with their sign flipped. Tensors are time-major.
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

from .rssm import Categorical, Gaussian, LatentDistribution

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


def unit_gaussian_nll(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Elementwise -ln N(target; prediction, 1)."""
    return 0.5 * (target - prediction) ** 2 + _HALF_LOG_2PI


def reconstruction_loss(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """-J_O (a term of Eq. 3): unit-variance Gaussian NLL summed over pixels, averaged over (T, B).

    Also the probe decoder's loss, on detached latents.
    """
    return unit_gaussian_nll(prediction, target).sum((-3, -2, -1)).mean()


def reward_loss(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """-J_R (a term of Eq. 3): unit-variance Gaussian NLL of rewards; ``mask`` zeroes invalid transitions."""
    return (unit_gaussian_nll(prediction, target) * mask).mean()


def overshoot_masks(mask: torch.Tensor, steps: int) -> list[torch.Tensor]:
    """Which filtered latents a ``reward_overshoot`` term rolls ahead (not in the paper: PlaNet's
    overshooting, Hafner et al. 2019 Eq. 7, applied to the reward instead of the KL).

    ``mask`` (T, B) is 1 where transition t (action a_t from frame t) is real; filtered latent i
    (frame i + 1) rolled k steps ahead takes transitions i + 1 .. i + k and predicts reward i + k.
    Returns, for k = 1 .. ``steps``, a (T - k, B) mask that is 1 where all k transitions are real.
    """
    masks, valid = [], torch.ones_like(mask)
    for ahead in range(1, steps + 1):
        valid = valid[:-1] * mask[ahead:]
        masks.append(valid)
    return masks


def gaussian_kl(posterior: Gaussian, prior: Gaussian) -> torch.Tensor:
    """KL(posterior || prior) of diagonal Gaussians, summed over the state dimension."""
    variance_ratio = (posterior.std / prior.std) ** 2
    mean_term = ((posterior.mean - prior.mean) / prior.std) ** 2
    return 0.5 * (variance_ratio + mean_term - 1.0 - variance_ratio.log()).sum(-1)


def categorical_kl(posterior: Categorical, prior: Categorical) -> torch.Tensor:
    """KL(posterior || prior) of independent categoricals (``log_probabilities`` (..., N, K)),
    summed over the N variables (DreamerV3's discrete latents)."""
    log_posterior = posterior.log_probabilities
    return (log_posterior.exp() * (log_posterior - prior.log_probabilities)).sum((-2, -1))


def latent_kl(posterior: LatentDistribution, prior: LatentDistribution) -> torch.Tensor:
    """KL(posterior || prior) of a stochastic state, Gaussian or discrete: :func:`gaussian_kl` or :func:`categorical_kl`."""
    if isinstance(posterior, Categorical) and isinstance(prior, Categorical):
        return categorical_kl(posterior, prior)
    assert isinstance(posterior, Gaussian) and isinstance(prior, Gaussian), "posterior and prior of different kinds"
    return gaussian_kl(posterior, prior)


def balanced_kl(posterior: LatentDistribution, prior: LatentDistribution, balance_ratio: float | None, free_nats: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The KL of Eq. 2 / Eq. 11 before its weight beta, with KL balancing; returns (loss, KL value).

    ``balance_ratio`` r gives alpha = r / (r + 1) (Appendix C): the prior is trained by
    alpha * KL(sg(posterior) || prior) and the posterior by (1 - alpha) * KL(posterior || sg(prior)).
    ``None`` is the plain KL, whose gradient reaches both sides with weight 1 (Dreamer).
    ``free_nats`` clips each step's KL from below, so KL under it gives no gradient (Dreamer: 3).
    """
    value = latent_kl(posterior, prior)
    if balance_ratio is None:
        loss = torch.clamp(value, min=free_nats).mean()
    else:
        alpha = balance_ratio / (balance_ratio + 1.0)
        prior_side = torch.clamp(latent_kl(posterior.detach(), prior), min=free_nats).mean()
        posterior_side = torch.clamp(latent_kl(posterior, prior.detach()), min=free_nats).mean()
        loss = alpha * prior_side + (1.0 - alpha) * posterior_side
    return loss, value.mean().detach()


def tvd_kl_weight(agent_step: int, a: float, b: float, c: float) -> float:
    """Time-varying KL weight beta = min(10^(a t - b), c) (Eq. 12).

    ``t`` is the authors' step counter: agent steps (one per action, i.e. environment steps /
    action repeat 2) of the policy phase, not counting the random prefill. Table II's ``a`` values
    assume this counter; counting environment steps would need ``a / 2``.
    """
    return min(10.0 ** (a * agent_step - b), c)


def dual_kl_losses(kl_loss: torch.Tensor, log_beta: torch.Tensor, target_kl: float) -> tuple[torch.Tensor, torch.Tensor]:
    """RePo's constrained KL as a Lagrangian: (model loss, dual loss).

    The model minimises beta * (KL - target) with beta fixed; beta = exp(log_beta) is raised by
    gradient descent on -log_beta * (KL - target) while the KL exceeds its target and lowered
    otherwise.
    """
    violation = kl_loss - target_kl
    model_loss = log_beta.exp().detach() * violation
    dual_loss = -log_beta * violation.detach()
    return model_loss, dual_loss


def negative_cosine(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """-D(p, z) (D of Eq. 8): negative cosine similarity along the last axis, averaged."""
    return -F.cosine_similarity(prediction, target, dim=-1).mean()


def embedding_prediction_loss(prediction: torch.Tensor, embedding: torch.Tensor) -> torch.Tensor:
    """Not in the paper (``loss.embedding_prediction``, a deviation): -D(g(s_t), sg(e_t)), with D of
    Eq. 8 between a head g on the filtered latent s_t and the encoder's embedding e_t of that step's
    frame, which receives no gradient from this term. In MInCo only the reward and the KL shape the
    latent; this term asks it for what the embedding holds as well."""
    return negative_cosine(prediction, embedding.detach())


def simsiam_loss(
    prediction_1: torch.Tensor,
    prediction_2: torch.Tensor,
    embedding_1: torch.Tensor,
    embedding_2: torch.Tensor,
) -> torch.Tensor:
    """-J_SimSiam (Eq. 10): symmetric negative cosine with stop-gradient on the target embeddings.

    ``prediction_i`` is the predictor applied to view i's embedding; view i's embedding is the
    target of the other view's prediction, and receives no gradient from that term.
    """
    return 0.5 * negative_cosine(prediction_1, embedding_2.detach()) + 0.5 * negative_cosine(prediction_2, embedding_1.detach())


def inverse_dynamics_nll(mean: torch.Tensor, std: torch.Tensor, action: torch.Tensor, mask: torch.Tensor, likelihood: str) -> torch.Tensor:
    """One direction of the cross inverse dynamics loss, averaged over unmasked transitions.

    ``likelihood="squared"``: 1/2 sum_i (a_hat_i - a_i)^2, as written in Eq. 14;
    ``likelihood="gaussian"``: -ln N(a; mean, std) with a learned std, as the authors' code trains it.
    """
    if likelihood == "squared":
        per_transition = 0.5 * ((mean - action) ** 2).sum(-1)
    elif likelihood == "gaussian":
        per_transition = (0.5 * ((action - mean) / std) ** 2 + std.log() + _HALF_LOG_2PI).sum(-1)
    else:
        raise ValueError(f"loss.inverse_likelihood must be 'gaussian' or 'squared', got {likelihood!r}")
    return (per_transition * mask).sum() / mask.sum().clamp(min=1.0)


def lambda_returns(rewards: torch.Tensor, values: torch.Tensor, bootstrap: torch.Tensor, gamma: float, lambda_: float) -> torch.Tensor:
    """TD(lambda) returns over an imagined trajectory (Dreamer, Eq. 6 of Hafner et al. 2020).

    R_t = r_t + gamma * ((1 - lambda) * v_t+1 + lambda * R_t+1), with R_H = ``bootstrap``.
    ``rewards`` and ``values`` are (H, N) for steps 0..H-1; ``values[t]`` is v(s_t).
    """
    next_values = torch.cat([values[1:], bootstrap[None]], 0)
    returns = []
    last = bootstrap
    for step in reversed(range(rewards.shape[0])):
        last = rewards[step] + gamma * ((1.0 - lambda_) * next_values[step] + lambda_ * last)
        returns.append(last)
    return torch.stack(returns[::-1])


def actor_loss(returns: torch.Tensor, entropy: torch.Tensor, entropy_scale: float) -> torch.Tensor:
    """Dreamer's actor objective: maximise imagined lambda-returns plus an entropy bonus."""
    return -returns.mean() - entropy_scale * entropy.mean()


def reinforce_actor_loss(
    log_prob: torch.Tensor, returns: torch.Tensor, baseline: torch.Tensor, entropy: torch.Tensor, entropy_scale: float
) -> torch.Tensor:
    """DreamerV2's likelihood-ratio actor objective (Hafner et al. 2021, its actor loss with rho = 1): maximise
    ln pi(a_t | s_t) sg(R_t - v(s_t)) plus the entropy bonus. ``log_prob`` of the imagined action a_t,
    ``returns`` R_t of taking it and ``baseline`` v(s_t) of the state it was taken in; neither return nor
    baseline carries a gradient, so nothing flows through the world model."""
    advantage = (returns - baseline).detach()
    return -(log_prob * advantage).mean() - entropy_scale * entropy.mean()


def value_loss(prediction: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """Value regression on detached lambda-returns (unit-variance Gaussian NLL)."""
    return unit_gaussian_nll(prediction, returns.detach()).mean()


# --- Denoised MDP ---
# Wang et al., "Denoised MDPs: Learning World Models Better Than the World Itself" (ICML 2022).
# Its objective (the paper's text could not be read here; by its terms and the reference code,
# facebookresearch/denoised_mdp, agents/learning/model.py) is made of the trainer's own terms, so
# it adds no function here: the observation term is :func:`reconstruction_loss` from all latent
# parts; the reward term is :func:`reward_loss` of the sum of a head on x and a head on y
# (``world.reward_heads=per_branch``); each part p's KL is :func:`balanced_kl` without balancing,
# with that part's free nats (``world.branches[].free_nats``), weighted alpha * beta_p
# (``kl.weight`` * ``loss.scales.kl`` for x, * ``loss.scales.kl_y`` for y).


# --- Iso-Dream ---
# Pan et al., "Iso-Dream: Isolating and Leveraging Noncontrollable Visual Dynamics in World Models"
# (NeurIPS 2022). The paper's text could not be read here, so these docstrings cite its terms and
# the reference code (panmt/Iso-Dream, dmc_carla_iso/) by function, not by equation number.


def iso_dream_inverse_dynamics_loss(predicted_action: torch.Tensor, action: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The inverse-dynamics term: -ln N(a_t; g(e_t+1 - e_t), 1), summed over the action dimension.

    ``predicted_action`` is the head's output on the difference of consecutive controllable-branch
    embeddings (``WorldModel._train``'s ``'action'`` head in ``models.py``: a unit-variance Gaussian
    ``DenseHead``); averaged over the transitions that ``mask`` keeps (1: a real transition).
    """
    per_transition = unit_gaussian_nll(predicted_action, action).sum(-1)
    return (per_transition * mask).sum() / mask.sum().clamp(min=1.0)


def mean_clipped_balanced_kl(posterior: LatentDistribution, prior: LatentDistribution, balance_ratio: float, free_nats: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The KL term of one latent branch as Iso-Dream's code computes it; returns (loss, KL value).

    KL balancing with alpha = r / (r + 1) on the prior side, as :func:`balanced_kl`, but each side's
    KL is averaged over (T, B) *before* it is clipped at ``free_nats`` (``RSSM.kl_loss`` in
    ``networks.py``, ``kl_forward: False``; the DreamerV2 form): the whole term gives no gradient
    while the batch's mean KL is under the free nats, and every step's KL gets gradient otherwise.
    The reference's ``kl_balance`` b is the prior side's weight: b = 0.8 is r = 4.
    """
    alpha = balance_ratio / (balance_ratio + 1.0)
    prior_side = latent_kl(posterior.detach(), prior).mean().clamp(min=free_nats)
    posterior_side = latent_kl(posterior, prior.detach()).mean().clamp(min=free_nats)
    return alpha * prior_side + (1.0 - alpha) * posterior_side, latent_kl(posterior, prior).mean().detach()


# --- TIA ---
# Fu et al., "Learning Task Informed Abstractions" (ICML 2021). The paper's text could not be read
# here, so these docstrings cite its terms and the official code (kyonofx/tia, Dreamer/dreamers.py,
# ``SeparationDreamer._train``) by name, not by equation number. TIA's other terms are the trainer's
# own: the cooperative (masked joint) reconstruction and the distractor-only reconstruction are
# :func:`reconstruction_loss`, the adversary head's fit is :func:`reward_loss`.


def reward_dissociation_loss(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """TIA's reward dissociation of the distractor model: +ln N(r; r_adv(s_distractor), 1), averaged.

    ``prediction`` is the adversary reward head, fitted beforehand on the detached distractor latents
    and frozen here, applied to the distractor latent. Minimising this (the negated reward NLL,
    i.e. maximising the adversary's error) pushes reward information out of the distractor model;
    TIA weighs it by ``disen_neg_rew_scale`` (``reward_like_disen * disen_neg_rew_scale`` in
    ``model_loss_disen``). ``mask`` zeroes invalid transitions, as in :func:`reward_loss`.
    """
    return -reward_loss(prediction, target, mask)


def mean_clipped_kl(posterior: LatentDistribution, prior: LatentDistribution, free_nats: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Dreamer v1's KL term as TIA's code computes it: max(mean KL(posterior || prior), free_nats).

    The KL is averaged over (T, B) *before* the clip (``div = tf.maximum(tf.reduce_mean(kl), free_nats)``
    for both the task and the distractor model), so the whole term gives no gradient while the batch's
    mean KL is under ``free_nats``; unbalanced, its gradient reaches both sides. Returns (loss, KL value).
    """
    value = latent_kl(posterior, prior).mean()
    return torch.clamp(value, min=free_nats), value.detach()


# --- HRSSM ---
# Sun et al., "Learning Latent Dynamic Robust Representations for World Models" (ICML 2024). The
# paper's text could not be read here, so these docstrings cite its terms and the reference code
# (bit1029public/HRSSM, models.py) by function, not by equation number. Its other terms are the
# trainer's own: the reward term is :func:`reward_loss`, the KL is :func:`balanced_kl`.


def latent_reconstruction_loss(online_projection: torch.Tensor, target_projection: torch.Tensor) -> torch.Tensor:
    """The latent reconstruction term: ||n(p_t) - n(sg(q_t))||^2, summed over features, averaged over (T, B).

    ``online_projection`` p_t is the projection of the online posterior's latent (filtered from the
    masked frames), ``target_projection`` q_t the target projection of the target posterior's latent
    (from the unmasked frames); n(x) = x / max(||x||_2, 1e-3). For unit vectors this is
    2 - 2 cos(p_t, q_t). ``MBR.spr_loss`` / ``MBR.norm_mse_loss`` (eps 1e-3) on ``get_mlp_feat`` features.
    """
    online = F.normalize(online_projection.float(), dim=-1, eps=1e-3)
    target = F.normalize(target_projection.detach().float(), dim=-1, eps=1e-3)
    return ((online - target) ** 2).sum(-1).mean()


def bisimulation_loss(
    online_latent: torch.Tensor,
    target_latent: torch.Tensor,
    online_next: torch.Tensor,
    target_next: torch.Tensor,
    reward: torch.Tensor,
    discount: float,
) -> torch.Tensor:
    """The bisimulation term (SimSR's cosine form): Huber(d(z_i, z'_j), sg(|r_i - r_j| + discount * d(p_i, p'_j))).

    Every pair (i, j) of the N samples (all leading axes flattened): z_i is the online posterior's
    latent of sample i, z'_j the target posterior's of sample j; p_i and p'_j are the online and the
    target prior's latents of the step after; r_i the reward of sample i; d(u, v) = 1 - cos(u, v).
    The target posterior's latents and the target distance are detached, so the gradient reaches z
    alone. Huber with delta 1, averaged over the N x N pairs (``WorldModel.update_SimSR``,
    ``torch.nn.HuberLoss()``).
    """

    def cosine_distances(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
        first = F.normalize(first.flatten(0, -2).float(), dim=-1)
        second = F.normalize(second.flatten(0, -2).float(), dim=-1)
        return 1.0 - first @ second.T

    rewards = reward.flatten().float()
    target = (rewards[:, None] - rewards[None, :]).abs() + discount * cosine_distances(online_next, target_next)
    return F.huber_loss(cosine_distances(online_latent, target_latent.detach()), target.detach(), delta=1.0)


# --- DreamerV3 backbone ---
# Hafner et al., "Mastering Diverse Domains through World Models" (2023), as NM512/dreamerv3-torch
# (the code HRSSM builds on) computes it: ``RewardEMA`` and ``ImagBehavior._compute_actor_loss``.


def ema_return_percentiles(previous: torch.Tensor, returns: torch.Tensor, fractions: torch.Tensor, rate: float) -> torch.Tensor:
    """Return normalisation's EMA: rate * quantiles(returns, fractions) + (1 - rate) * previous.

    ``previous`` and ``fractions`` (2,): the low and high percentiles so far and which they are (0.05,
    0.95); the quantiles are over every element of the detached ``returns`` (``RewardEMA.__call__``).
    """
    quantiles = torch.quantile(returns.detach().float().flatten(), fractions.to(returns.device))
    return rate * quantiles + (1.0 - rate) * previous


def return_scale(percentiles: torch.Tensor) -> torch.Tensor:
    """max(1, P_high - P_low): returns spread over less than 1 are not scaled up (``RewardEMA``)."""
    return torch.clamp(percentiles[1] - percentiles[0], min=1.0)


def normalised_actor_loss(
    returns: torch.Tensor, values: torch.Tensor, scale: torch.Tensor, entropy: torch.Tensor, entropy_scale: float
) -> torch.Tensor:
    """DreamerV3's actor objective with return normalisation: maximise (R_t - v(s_t)) / S plus the entropy bonus.

    (R - offset) / S - (v - offset) / S, the normalised return minus the normalised baseline with the
    same offset, is (R - v) / S; ``scale`` S is :func:`return_scale` (no gradient), and the gradient
    reaches the actor through both R and v(s_t) of the imagined states (``imag_gradient: dynamics``).
    """
    return -((returns - values) / scale.detach()).mean() - entropy_scale * entropy.mean()


# --- DreamerV3's symlog two-hot heads (dreamer_v3.two_hot_heads) ---
# Hafner et al., "Mastering Diverse Domains through World Models" (2023), as NM512/dreamerv3-torch
# (the code HRSSM builds on) computes them: tools.symlog / symexp and DiscDist.


def symlog(values: torch.Tensor) -> torch.Tensor:
    """sign(x) ln(1 + |x|): compresses large magnitudes, near the identity around 0."""
    return torch.sign(values) * torch.log1p(values.abs())


def symexp(values: torch.Tensor) -> torch.Tensor:
    """sign(x) (exp(|x|) - 1), the inverse of :func:`symlog`."""
    return torch.sign(values) * torch.expm1(values.abs())


def two_hot(values: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """Two-hot encodings (..., K) of ``values`` (...) over ascending ``bins`` (K): the weight split
    between the two bins around each value in proportion to closeness (values outside the bins clipped
    to the end bins), so that the weights' expectation over the bins is the value."""
    clipped = values.clamp(float(bins[0]), float(bins[-1]))
    above = torch.bucketize(clipped, bins).clamp(1, len(bins) - 1)
    below = above - 1
    weight_above = (clipped - bins[below]) / (bins[above] - bins[below])
    encoding = torch.zeros(*values.shape, len(bins), dtype=values.dtype, device=values.device)
    encoding.scatter_(-1, below.unsqueeze(-1), (1.0 - weight_above).unsqueeze(-1))
    encoding.scatter_add_(-1, above.unsqueeze(-1), weight_above.unsqueeze(-1))
    return encoding


def two_hot_symlog_nll(logits: torch.Tensor, target: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """Elementwise cross-entropy of bin ``logits`` (..., K) with the two-hot encoding of symlog(target) (...)."""
    return -(two_hot(symlog(target), bins) * F.log_softmax(logits, -1)).sum(-1)


def two_hot_reward_loss(logits: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """-J_R with a two-hot reward head: :func:`two_hot_symlog_nll`, invalid transitions zeroed, averaged as :func:`reward_loss`."""
    return (two_hot_symlog_nll(logits, target, bins) * mask).mean()


def two_hot_value_loss(logits: torch.Tensor, returns: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """Value regression on detached lambda-returns with a two-hot value head (:func:`two_hot_symlog_nll`)."""
    return two_hot_symlog_nll(logits, returns.detach(), bins).mean()
