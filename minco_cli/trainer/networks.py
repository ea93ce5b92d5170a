"""Neural network parts, with the sizes of Appendix C (Dreamer's architecture).

All modules take and return time-major tensors flattened by the caller where needed; none of them
computes a loss (see :mod:`minco_cli.trainer.losses`). Every module returns float32, also under a
bfloat16 autocast (``precision: bf16``), so the losses and the latent state stay float32.

The convolutional parts keep their weights and activations channels-last (NHWC) by default: the
same arithmetic in another memory layout, which oneDNN and cuDNN run markedly faster.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from ..envs import state_frames
from .config import DreamerV3Config
from .losses import symexp


class Encoder(nn.Module):
    """4 conv layers (``depth`` x 1/2/4/8 channels, kernel 4, stride 2, ReLU): 64x64x3 -> features.

    The paper's depth 32 gives 32/64/128/256 channels and 1024 features. A linear layer maps the
    conv features to ``embedding_size`` only when they differ (as in the authors' code), so the
    paper's setting has no extra layer. ``shared_trunk``: the first two conv layers (with their
    activations) of another encoder, shared with it, so this one adds only the last two (Iso-Dream's
    encoders share them); None: all four are this encoder's own.
    """

    def __init__(
        self,
        embedding_size: int = 1024,
        image_size: int = 64,
        depth: int = 32,
        channels_last: bool = True,
        shared_trunk: nn.Sequential | None = None,
    ) -> None:
        super().__init__()
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        widths = (depth, 2 * depth, 4 * depth, 8 * depth)
        layers: list[nn.Module] = [] if shared_trunk is None else [shared_trunk]
        in_channels = 3 if shared_trunk is None else widths[1]
        for channels in widths if shared_trunk is None else widths[2:]:
            layers += [nn.Conv2d(in_channels, channels, kernel_size=4, stride=2), nn.ReLU()]
            in_channels = channels
        self.convs = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            conv_features = self.convs(torch.zeros(1, 3, image_size, image_size)).shape[-1]
        self.project = nn.Identity() if conv_features == embedding_size else nn.Linear(conv_features, embedding_size)
        self.convs.to(memory_format=self.memory_format)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """images (..., 3, H, W) in [-1, 1] -> embeddings (..., embedding_size)."""
        batch_shape = images.shape[:-3]
        flat = images.reshape(-1, *images.shape[-3:]).contiguous(memory_format=self.memory_format)
        return self.project(self.convs(flat)).float().reshape(*batch_shape, -1)


class StateCodeEncoder(nn.Module):
    """``network.encoder: state_code`` (a diagnostic): the state vector that a state frame carries
    (:mod:`minco_cli.envs.state_frames`), read back exactly, through an MLP of two ELU layers to the
    embedding. Takes the :class:`Encoder`'s inputs, so the world model uses either alike."""

    def __init__(self, embedding_size: int = 1024, hidden_size: int = 200) -> None:
        super().__init__()
        self.net = mlp(state_frames.capacity(), hidden_size, embedding_size, hidden_layers=2)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """images (..., 3, H, W) in [-1, 1], state frames -> embeddings (..., embedding_size)."""
        return self.net(state_frames.decode_state(images.float())).float()


class Decoder(nn.Module):
    """Dreamer's transposed-conv decoder: latent (belief, state) -> mean image (3, 64, 64).

    Channels 128/64/32 at the paper's depth 32.

    Used as the reconstruction model (Dreamer) and as the probe decoder (trained on detached
    latents for visualisation only). ``out_channels`` > 3 adds channels after the image's three
    (a branch decoder's mask features, see :class:`minco_cli.trainer.branches.MaskedDecoder`).
    """

    def __init__(
        self, latent_size: int, embedding_size: int = 1024, depth: int = 32, channels_last: bool = True, out_channels: int = 3
    ) -> None:
        super().__init__()
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.embedding_size = embedding_size
        self.out_channels = out_channels
        self.project = nn.Linear(latent_size, embedding_size)
        self.deconvs = nn.Sequential(
            nn.ConvTranspose2d(embedding_size, 4 * depth, kernel_size=5, stride=2),
            nn.ReLU(),
            nn.ConvTranspose2d(4 * depth, 2 * depth, kernel_size=5, stride=2),
            nn.ReLU(),
            nn.ConvTranspose2d(2 * depth, depth, kernel_size=6, stride=2),
            nn.ReLU(),
            nn.ConvTranspose2d(depth, out_channels, kernel_size=6, stride=2),
        )
        self.deconvs.to(memory_format=self.memory_format)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        batch_shape = latent.shape[:-1]
        # no nonlinearity between the projection and the first deconvolution (Dreamer)
        hidden = self.project(latent.reshape(-1, latent.shape[-1]))
        images = self.deconvs[1:](self._first_deconvolution(hidden).contiguous(memory_format=self.memory_format))
        return images.float().contiguous().reshape(*batch_shape, self.out_channels, 64, 64)

    def _first_deconvolution(self, hidden: torch.Tensor) -> torch.Tensor:
        """``self.deconvs[0]`` on ``hidden`` as a 1 x 1 image, computed as the one matrix product it is.

        Each output pixel of a transposed convolution of a 1 x 1 input is the input times one slice
        of the kernel; oneDNN's transposed-convolution backward for this shape is several times
        slower than the matrix product (``docs/benchmarks.md``). Same parameters, same result.
        """
        first = self.deconvs[0]
        out_channels, height, width = first.out_channels, *first.kernel_size
        weight = first.weight.reshape(self.embedding_size, out_channels * height * width).t()
        bias = first.bias.repeat_interleave(height * width)
        return F.linear(hidden, weight, bias).reshape(-1, out_channels, height, width)


def mlp(in_size: int, hidden_size: int, out_size: int, hidden_layers: int, activation: type[nn.Module] = nn.ELU) -> nn.Sequential:
    """``hidden_layers`` hidden layers of ``hidden_size`` with ``activation``, then a linear output."""
    layers: list[nn.Module] = []
    size = in_size
    for _ in range(hidden_layers):
        layers += [nn.Linear(size, hidden_size), activation()]
        size = hidden_size
    layers.append(nn.Linear(size, out_size))
    return nn.Sequential(*layers)


class ScalarHead(nn.Module):
    """Reward or value model: 3 hidden layers of 200 ELU units on (stochastic state, belief)."""

    def __init__(self, latent_size: int, hidden_size: int) -> None:
        super().__init__()
        self.net = mlp(latent_size, hidden_size, 1, hidden_layers=3)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.net(latent).float().squeeze(-1)


class TwoHotHead(nn.Module):
    """DreamerV3's reward or value model (``dreamer_v3.two_hot_heads``): the MLP of :class:`ScalarHead`
    with a logit per bin of ``bins`` evenly spaced over [-20, 20] in symlog space. It predicts
    symexp of the bins' expectation; :func:`minco_cli.trainer.losses.two_hot_symlog_nll` trains its
    :meth:`logits`. The output layer starts at zero (outscale 0): every prediction starts at 0."""

    bins: torch.Tensor  # (bins,) ascending, in symlog space

    def __init__(self, latent_size: int, hidden_size: int, bins: int = 255) -> None:
        super().__init__()
        self.net = mlp(latent_size, hidden_size, bins, hidden_layers=3)
        output_layer = self.net[-1]
        assert isinstance(output_layer, nn.Linear)
        nn.init.zeros_(output_layer.weight)
        nn.init.zeros_(output_layer.bias)
        self.register_buffer("bins", torch.linspace(-20.0, 20.0, bins), persistent=False)

    def logits(self, latent: torch.Tensor) -> torch.Tensor:
        return self.net(latent).float()

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return symexp((self.logits(latent).softmax(-1) * self.bins).sum(-1))


def scalar_head(latent_size: int, hidden_size: int, dreamer_v3: DreamerV3Config) -> ScalarHead | TwoHotHead:
    """A reward or value model: Gaussian (:class:`ScalarHead`), or two-hot with ``dreamer_v3.two_hot_heads``."""
    if dreamer_v3.two_hot_heads:
        return TwoHotHead(latent_size, hidden_size, dreamer_v3.two_hot_bins)
    return ScalarHead(latent_size, hidden_size)


class SimSiamPredictor(nn.Module):
    """SimSiam's predictor: embedding -> hidden (ReLU, no bias, no normalisation) -> embedding."""

    def __init__(self, embedding_size: int, hidden_size: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(embedding_size, hidden_size, bias=False),
            nn.ReLU(),
            nn.Linear(hidden_size, embedding_size),
        )

    def forward(self, embedding: torch.Tensor) -> torch.Tensor:
        return self.net(embedding).float()


class InverseDynamics(nn.Module):
    """3-layer MLP (512 units, ELU): (embedding_t, embedding_t+1) -> Gaussian over a_t."""

    def __init__(self, embedding_size: int, action_dim: int, hidden_size: int, min_std: float = 0.1) -> None:
        super().__init__()
        self.net = mlp(2 * embedding_size, hidden_size, 2 * action_dim, hidden_layers=2)
        self.min_std = min_std

    def forward(self, embedding: torch.Tensor, next_embedding: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw_std = self.net(torch.cat([embedding, next_embedding], -1)).float().chunk(2, -1)
        return mean, F.softplus(raw_std) + self.min_std


class Actor(nn.Module):
    """Tanh-squashed Gaussian policy: 4 hidden layers of 200 ELU units (the authors' actor)."""

    def __init__(
        self,
        latent_size: int,
        hidden_size: int,
        action_dim: int,
        mean_scale: float = 5.0,
        min_std: float = 0.1,
        init_std: float = 0.0,
        samples: int = 100,
    ) -> None:
        super().__init__()
        self.net = mlp(latent_size, hidden_size, 2 * action_dim, hidden_layers=4)
        self.mean_scale = mean_scale
        self.min_std = min_std
        self.init_std = init_std
        self.samples = samples

    def gaussian(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the Gaussian before the tanh squashing."""
        mean, raw_std = self.net(latent).float().chunk(2, -1)
        mean = self.mean_scale * torch.tanh(mean / self.mean_scale)
        return mean, F.softplus(raw_std + self.init_std) + self.min_std

    def _candidates(self, mean: torch.Tensor, std: torch.Tensor, samples: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``samples`` reparameterised actions per (pre-tanh) ``mean`` and ``std`` and their log-probabilities."""
        noise = torch.randn((samples, *mean.shape), dtype=mean.dtype, device=mean.device)
        pre_tanh = mean + std * noise
        return torch.tanh(pre_tanh), tanh_gaussian_log_prob(noise, pre_tanh, std)

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        """A reparameterised action sample (gradients flow to the actor and the latent)."""
        mean, std = self.gaussian(latent)
        return torch.tanh(mean + std * torch.randn_like(mean))

    def mode(self, latent: torch.Tensor) -> torch.Tensor:
        """The most likely of ``samples`` sampled actions (the tanh-Gaussian has no closed-form mode)."""
        candidates, log_prob = self._candidates(*self.gaussian(latent), self.samples)
        best = log_prob.argmax(0)
        return candidates.gather(0, best[None, ..., None].expand(1, *candidates.shape[1:])).squeeze(0)

    def log_prob(self, mean: torch.Tensor, std: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log p(action) under the tanh-Gaussian of :meth:`gaussian`'s ``mean`` and ``std`` (actions within
        1e-6 of +-1 are moved inside, where atanh is finite)."""
        pre_tanh = torch.atanh(action.clamp(-1.0 + 1e-6, 1.0 - 1e-6))
        return tanh_gaussian_log_prob((pre_tanh - mean) / std, pre_tanh, std)

    def entropy(self, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        """Monte-Carlo entropy estimate of the policy of :meth:`gaussian`'s ``mean`` and ``std``, from ``samples`` samples."""
        return -self._candidates(mean, std, self.samples)[1].mean(0)


_LOG_2 = math.log(2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class BoundedNormalActor(nn.Module):
    """DreamerV3's continuous policy (``dreamer_v3.bounded_normal_actor``; dreamerv3-torch's ``actor_dist:
    normal``, HRSSM's): a Gaussian whose mean is tanh-bounded and whose std is (max - min) sigmoid(raw + 2)
    + min, on :class:`Actor`'s network. Samples are not squashed: an action beyond +-1 is scaled back
    onto it by its own magnitude, held constant in the gradient (the reference's RSSM does this to each
    action it reads, and the environment clips). Entropy, log-probability and mode are the Gaussian's."""

    def __init__(self, latent_size: int, hidden_size: int, action_dim: int, min_std: float = 0.1, max_std: float = 1.0) -> None:
        super().__init__()
        self.net = mlp(latent_size, hidden_size, 2 * action_dim, hidden_layers=4)
        self.min_std, self.max_std = min_std, max_std

    def gaussian(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean (within +-1) and std of the Gaussian."""
        mean, raw_std = self.net(latent).float().chunk(2, -1)
        return torch.tanh(mean), (self.max_std - self.min_std) * torch.sigmoid(raw_std + 2.0) + self.min_std

    def sample(self, latent: torch.Tensor) -> torch.Tensor:
        """A reparameterised action sample, each dimension scaled back into [-1, 1] where it left it."""
        mean, std = self.gaussian(latent)
        action = mean + std * torch.randn_like(mean)
        return action / action.abs().clamp(min=1.0).detach()

    def mode(self, latent: torch.Tensor) -> torch.Tensor:
        """The Gaussian's mean."""
        return self.gaussian(latent)[0]

    def log_prob(self, mean: torch.Tensor, std: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log N(action; mean, std), summed over the action dimension."""
        return (-0.5 * ((action - mean) / std).square() - std.log() - _HALF_LOG_2PI).sum(-1)

    def entropy(self, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        """The Gaussian's entropy, summed over the action dimension (bounded below by the min std's)."""
        return (std.log() + 0.5 + _HALF_LOG_2PI).sum(-1)


def tanh_gaussian_log_prob(noise: torch.Tensor, pre_tanh: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log p(tanh(x)) for x = mean + std * noise, summed over the action dimension.

    The same value and gradient as ``torch.distributions``' Normal + TanhTransform, written from
    the noise directly: (x - mean) / std is ``noise`` exactly, and log|d tanh(x)/dx| =
    2 (log 2 - x - softplus(-2x)). Five elementwise passes over the samples instead of a dozen,
    which matters for the 100-sample entropy estimate over every imagined state.
    """
    log_det_jacobian = 2.0 * (_LOG_2 - pre_tanh - F.softplus(-2.0 * pre_tanh))
    return (-0.5 * noise.square() - std.log() - _HALF_LOG_2PI - log_det_jacobian).sum(-1)


@torch.no_grad()
def ema_update_(online: nn.Module, target: nn.Module, tau: float | torch.Tensor) -> None:
    """target <- tau * online + (1 - tau) * target, parameter by parameter (HRSSM's ``soft_update_params``,
    DreamerV3's slow value)."""
    for online_parameter, target_parameter in zip(online.parameters(), target.parameters(), strict=True):
        target_parameter.lerp_(online_parameter, tau)


def init_log_beta(init_beta: float) -> nn.Parameter:
    """The dual variable of RePo's constrained KL, stored as log beta."""
    return nn.Parameter(torch.tensor(math.log(init_beta)))
