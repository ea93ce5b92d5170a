"""Which config keys make two runs comparable, and how to name what differs between them.

Two runs of one method on one task are samples of the same experiment only when their fully
resolved configs agree in every key except the seed and the keys that cannot change results:
where files are (video paths), how the run is executed (device, CPU threads, replay storage and
prefetching, what is kept on disk, checkpoint cadence) and what is logged (diagnostics,
logging/tracking sections), and the keys the run's policy never reads (a uniformly random policy
reads the environment, the budget and the evaluation cadence only; ``trainer.config.reads_setting``).
Everything else, budget and episode length included, is a *setting*; runs that differ in one are
reported apart.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from minco_cli.trainer.config import read_settings

# Keys that identify a run (the cell it belongs to, its sample index) rather than its settings.
IDENTITY_KEYS = ("method", "env.task", "seed")
# Keys that cannot change results: paths, execution, logging.
NON_RESULT_KEYS = (
    "device",
    "threads",
    "env.videos",
    "env.eval_videos",
    "replay.storage",
    "replay.prefetch",
    "replay.keep",
    "schedule.checkpoint_every_env_steps",
)
NON_RESULT_PREFIXES = ("diagnostics.", "logging.", "tracking.", "wandb.")
# Keys named first when a variant is described: the protocol behind a number, then the rest.
PROTOCOL_KEYS = ("schedule.total_env_steps", "env.time_limit", "schedule.eval_episodes", "env.options.protocol")

Settings = dict[str, Any]
Signature = tuple[tuple[str, str], ...]


def flatten_config(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Leaves of a nested config as dotted keys (``{"kl": {"a": 1}}`` -> ``{"kl.a": 1}``)."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten_config(value, f"{dotted}."))
        else:
            flat[dotted] = value
    return flat


def is_result_key(dotted_key: str) -> bool:
    """Whether a key can change a run's results (and so must agree between pooled runs)."""
    if dotted_key in IDENTITY_KEYS or dotted_key in NON_RESULT_KEYS:
        return False
    return not dotted_key.startswith(NON_RESULT_PREFIXES)


def result_settings(config: Mapping[str, Any]) -> Settings:
    """The flattened config less identity and non-result keys and the keys its policy never reads:
    what pooled runs must share."""
    return {key: value for key, value in flatten_config(read_settings(config)).items() if is_result_key(key)}


def signature(settings: Settings) -> Signature:
    """A hashable, order-free form of settings (values as canonical JSON text)."""
    return tuple(sorted((key, json.dumps(value, sort_keys=True)) for key, value in settings.items()))


def differing_keys(all_settings: Sequence[Settings]) -> list[str]:
    """Keys whose value is not the same in every one of ``all_settings`` (absent counts as a value)."""
    keys = sorted({key for settings in all_settings for key in settings})
    differing = [
        key for key in keys if len({json.dumps(settings.get(key), sort_keys=True) for settings in all_settings}) > 1
    ]
    return order_keys(differing)


def order_keys(keys: Iterable[str]) -> list[str]:
    """Protocol keys first (budget, episode length, eval episodes, video protocol), then alphabetical."""
    unique = set(keys)
    return [key for key in PROTOCOL_KEYS if key in unique] + sorted(unique - set(PROTOCOL_KEYS))


def describe_value(key: str, value: Any) -> str:
    """``kl.a=8e-05``: floats in their shortest form, absent values as ``-``."""
    return f"{key}={format_value(value)}"


def format_value(value: Any) -> str:
    """A config value as a reader writes it: ``8e-05``, ``1600``, ``repo``, ``-`` when absent."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def parse_value(text: str) -> Any:
    """A command-line value: JSON when it parses (numbers, true/false, null), else the text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def same_value(actual: Any, wanted: Any) -> bool:
    """Equality that treats ``8e-5`` and ``8.0e-05`` (and 1 and 1.0) as equal, bools apart."""
    numbers = (int, float)
    if isinstance(actual, bool) or isinstance(wanted, bool):
        return actual is wanted
    if isinstance(actual, numbers) and isinstance(wanted, numbers):
        return math.isclose(actual, wanted, rel_tol=1e-9, abs_tol=0.0)
    return bool(actual == wanted)
