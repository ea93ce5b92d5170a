"""Eager against ``torch.compile`` for one RSSM step, unrolled forward and backward as the trainer
unrolls it (the filter: transition, posterior and its sample; imagination: transition and the
prior's sample), alternating the two so the machine's noise falls on both alike.

Prints a markdown table: the median seconds of each, their ratio and the seconds the first
compiled call took (compiling included). The figures of ``docs/benchmarks.md`` came from it:
``.venv/bin/python scripts/bench_compile_rssm.py --threads 2``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import cast

import torch

from minco_cli.trainer.rssm import RSSM, Gaussian

Step = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], tuple[torch.Tensor, ...]]

# (label, imagination, batch, unrolled steps): the DMC check's and the paper's shapes
CASES = [
    ("filter, batch 2 x 16, 32 steps (the DMC check)", False, 32, 32),
    ("filter, batch 2 x 50, 49 steps (the paper)", False, 100, 49),
    ("imagination, batch 16 x 32, 15 steps (the DMC check)", True, 512, 15),
    ("imagination, batch 50 x 49, 15 steps (the paper)", True, 2450, 15),
]


def make_step(rssm: RSSM, imagination: bool) -> Step:
    """One step returning (belief, sampled state, prior mean, prior std, and a mean and std for the loss).

    The second pair is the posterior's in the filter; imagination has none, so it repeats the prior's
    (a log of the sample or the belief, whose entries can be negative, would make the loss NaN).
    """

    def step(belief: torch.Tensor, state: torch.Tensor, action: torch.Tensor, embedding_share: torch.Tensor) -> tuple[torch.Tensor, ...]:
        belief, distribution = rssm.transition(belief, state, action)
        prior = cast(Gaussian, distribution)  # an RSSM without classes has Gaussian latents
        if imagination:
            sample = prior.sample()
            return belief, sample, prior.mean, prior.std, prior.mean, prior.std
        posterior = cast(Gaussian, rssm.posterior_from_share(belief, embedding_share))
        return belief, posterior.sample(), prior.mean, prior.std, posterior.mean, posterior.std

    return step


def unrolled_seconds(rssm: RSSM, step: Step, batch: int, steps: int) -> float:
    """Seconds for ``steps`` unrolled steps at ``batch`` and the backward pass of a loss on all of them."""
    embeddings = torch.randn(steps, batch, 1024)
    actions = torch.rand(steps, batch, 1) * 2 - 1
    start = time.perf_counter()
    belief, state = rssm.initial(batch, embeddings.device)
    loss = torch.zeros(())
    for action, embedding_share in zip(actions.unbind(0), rssm.embedding_share(embeddings).unbind(0)):
        belief, state, prior_mean, prior_std, other_mean, other_std = step(belief, state, action, embedding_share)
        loss = loss + (prior_mean - other_mean).pow(2).mean() + prior_std.log().mean() + other_std.log().mean() + belief.pow(2).mean()
    loss.backward()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--rounds", type=int, default=4, help="timed runs of each, alternated")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rssm = RSSM(action_dim=1, embedding_size=1024)
    print("| unrolled step | eager s | compiled s | ratio | compile s |\n| --- | ---: | ---: | ---: | ---: |")
    for label, imagination, batch, steps in CASES:
        eager = make_step(rssm, imagination)
        compiled = torch.compile(eager, dynamic=False)
        first_call = unrolled_seconds(rssm, compiled, batch, steps)
        times: dict[str, list[float]] = {"eager": [], "compiled": []}
        for _ in range(args.rounds):
            times["eager"].append(unrolled_seconds(rssm, eager, batch, steps))
            times["compiled"].append(unrolled_seconds(rssm, compiled, batch, steps))
        median = {name: statistics.median(values) for name, values in times.items()}
        print(f"| {label} | {median['eager']:.3f} | {median['compiled']:.3f} | {median['eager'] / median['compiled']:.2f} | {first_call:.0f} |", flush=True)
        torch._dynamo.reset()


if __name__ == "__main__":
    main()
