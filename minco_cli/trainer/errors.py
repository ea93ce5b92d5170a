"""Errors the trainer raises; each message names the setting or the step."""


class TrainingError(ValueError):
    """A run that cannot go on; its directory stays resumable from the last checkpoint."""


class NonFiniteLossError(TrainingError):
    """A loss became NaN or infinite."""
