"""Errors the trainer raises; each message names the setting or the step."""

from minco_cli.trainer.config import ConfigError


class TrainingError(ValueError):
    """A run that cannot go on; its directory stays resumable from the last checkpoint."""


class NonFiniteLossError(TrainingError):
    """A loss became NaN or infinite."""


class ConfigMismatchError(ConfigError):
    """The run directory holds a run whose config differs from the one asked for."""
