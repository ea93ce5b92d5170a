"""The floor of ``minco bench trainer``: counted GFLOP of a step and the machine's matmul rate."""

import pytest
import torch

from minco_cli.trainer.agent import Agent
from minco_cli.trainer.bench_floor import MatmulRates, MatmulRateSampler, counted_gflop, matmul_gflop_per_second


def test_counted_gflop_includes_the_backward_pass():
    rows, inputs, outputs = 64, 128, 32
    layer = torch.nn.Linear(inputs, outputs, bias=False)
    features = torch.randn(rows, inputs, requires_grad=True)
    forward = counted_gflop(lambda: layer(features))
    both = counted_gflop(lambda: layer(features).sum().backward())
    assert forward == pytest.approx(2 * rows * inputs * outputs / 1e9)
    # the backward pass multiplies twice more: the gradient of the input and of the weight
    assert both == pytest.approx(3 * forward)


def test_counting_a_gradient_step_changes_nothing_it_computes(tiny_config, make_batch):
    config = tiny_config("minco")
    batch = make_batch(steps=6, batch=3)
    trained = []
    for counted in (False, True):
        torch.manual_seed(0)
        agent = Agent(config, 2, torch.device("cpu"))
        step = lambda agent=agent: agent.train_step(batch, agent_step=0)  # noqa: E731
        gflop = counted_gflop(step) if counted else step()
        trained.append(torch.cat([parameter.detach().flatten() for parameter in agent.parameters()]))
    assert gflop > 0
    assert torch.equal(trained[0], trained[1])


def test_matmul_rate_is_measured_and_the_thread_count_restored():
    threads = torch.get_num_threads()
    rate = matmul_gflop_per_second(torch.device("cpu"), threads=1, min_seconds=0.01)
    assert 0 < rate < float("inf")
    assert torch.get_num_threads() == threads


def _rates(bfloat16: float) -> MatmulRates:
    return MatmulRates(
        machine="cpu", threads=2, by_precision={"fp32": 50.0, "bf16": bfloat16}, dtype_names={"fp32": "float32", "bf16": "bfloat16"},
        float32=50.0, single_thread=None,
    )


def test_the_floor_takes_the_faster_of_the_rows_dtype_and_float32():
    assert _rates(bfloat16=2.0).floor_seconds(100.0, "fp32") == pytest.approx(2.0)
    # bfloat16 slower than float32 (no hardware for it): the same work could have run in float32
    assert _rates(bfloat16=2.0).floor_seconds(100.0, "bf16") == pytest.approx(2.0)
    assert _rates(bfloat16=200.0).floor_seconds(100.0, "bf16") == pytest.approx(0.5)


def test_the_sampler_reports_the_median_of_its_samples_at_the_threads_asked_for():
    threads = torch.get_num_threads()
    sampler = MatmulRateSampler("cpu", ["fp32", "fp32"], threads=1)
    for _ in range(3):
        sampler.sample()
    assert torch.get_num_threads() == threads
    rates = sampler.rates()
    samples = sampler.measured[torch.float32]
    assert rates.samples == 3 and rates.float32 == sorted(samples)[1]
    assert rates.float32_range == (min(samples), max(samples))
    assert rates.single_thread is None  # already one thread: nothing more to compare
    assert "1 thread" in rates.machine and "over 3 samples" in rates.summary
