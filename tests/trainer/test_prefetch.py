"""round_batches: the same calls in the same order, one step ahead in a worker thread, and nothing left running."""

import threading
import time

import numpy as np
import pytest
import torch

from minco_cli.trainer.prefetch import prefetch_enabled, round_batches


def recording_draws(seed=0):
    """A ``make`` that draws from a generator and records the thread of each call."""
    rng = np.random.default_rng(seed)
    threads: list[str] = []

    def make():
        threads.append(threading.current_thread().name)
        return rng.integers(0, 1_000_000, 4).tolist()

    return make, threads


def never():
    return False


@pytest.mark.parametrize("count", [1, 2, 7])
def test_ahead_gives_the_same_draws_in_order_from_a_worker_thread(count):
    plain_make, plain_threads = recording_draws()
    ahead_make, ahead_threads = recording_draws()
    plain = list(round_batches(plain_make, count, never, ahead=False))
    ahead = list(round_batches(ahead_make, count, never, ahead=True))
    assert ahead == plain and len(plain) == count
    assert set(plain_threads) == {threading.current_thread().name}
    assert len(ahead_threads) == count and all(name.startswith("minco-prefetch") for name in ahead_threads)


def test_the_next_call_runs_while_the_caller_works_on_the_item_before():
    calls: list[int] = []
    second_started = threading.Event()

    def make():
        calls.append(len(calls))
        if len(calls) == 2:
            second_started.set()
        return len(calls)

    batches = round_batches(make, 2, never, ahead=True)
    assert next(batches) == 1
    # the caller has not asked for the second item yet, and it is already being made
    assert second_started.wait(timeout=5)
    assert list(batches) == [2]


@pytest.mark.parametrize("stop_after", [0, 1, 3])
def test_stop_ends_the_round_and_ahead_has_made_one_call_more_after_the_first_item(stop_after):
    def stopper():
        state = {"asked": 0}

        def stop():
            state["asked"] += 1
            return state["asked"] > stop_after

        return stop

    plain_make, plain_calls = recording_draws()
    ahead_make, ahead_calls = recording_draws()
    plain = list(round_batches(plain_make, 10, stopper(), ahead=False))
    ahead = list(round_batches(ahead_make, 10, stopper(), ahead=True))
    assert ahead == plain and len(plain) == stop_after
    assert len(plain_calls) == stop_after
    assert len(ahead_calls) == (stop_after + 1 if stop_after else 0)


def test_an_error_in_the_worker_reaches_the_caller():
    calls = {"n": 0}

    def make():
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("replay file gone")
        return calls["n"]

    batches = round_batches(make, 5, never, ahead=True)
    assert next(batches) == 1
    with pytest.raises(OSError, match="replay file gone"):
        next(batches)


def test_closing_the_round_early_waits_for_the_call_in_flight():
    finished: list[int] = []

    def make():
        time.sleep(0.05)
        finished.append(len(finished))
        return len(finished)

    batches = round_batches(make, 5, never, ahead=True)
    next(batches)
    batches.close()  # what a caller's loop that breaks or raises does
    assert finished == [0, 1]  # the second call, started ahead, had ended before close returned
    time.sleep(0.1)
    assert finished == [0, 1]


def test_auto_prefetches_on_cuda_only():
    assert prefetch_enabled("auto", torch.device("cuda")) and not prefetch_enabled("auto", torch.device("cpu"))
    assert prefetch_enabled("on", torch.device("cpu")) and not prefetch_enabled("off", torch.device("cuda"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_a_batch_copied_to_cuda_through_pinned_memory_holds_the_sampled_values(tiny_config, make_batch):
    from minco_cli.trainer.agent import Agent

    agent = Agent(tiny_config("minco"), 2, torch.device("cuda"))
    arrays = {name: value.numpy() for name, value in vars(make_batch()).items()}
    batch = agent.batch_to_device(arrays)
    for name, value in arrays.items():
        on_device = getattr(batch, name)
        assert on_device.device.type == "cuda" and torch.equal(on_device.cpu(), torch.from_numpy(value))
