"""The paper's gradient-conflict diagnostic (Section V-C, Fig. 5)."""

from __future__ import annotations

import torch
from torch import nn


def encoder_gradient_cosine(kl_term: torch.Tensor, representation_term: torch.Tensor, encoder_parameters: list[nn.Parameter]) -> float | None:
    """Cosine between the encoder gradients of the KL term and of the representation term.

    A negative value means the two terms pull the encoder's parameters in opposing directions
    (an information conflict). None when either gradient is zero (e.g. Dreamer's KL under its free
    nats), where the angle is undefined. The graph is kept, so the caller can still backpropagate.
    """
    gradients = [
        torch.autograd.grad(term, encoder_parameters, retain_graph=True, allow_unused=True)
        for term in (kl_term, representation_term)
    ]
    flat = [
        torch.cat([(g if g is not None else torch.zeros_like(p)).reshape(-1) for g, p in zip(grads, encoder_parameters)])
        for grads in gradients
    ]
    if not (flat[0].any() and flat[1].any()):
        return None
    return float(torch.nn.functional.cosine_similarity(flat[0], flat[1], dim=0))
