"""Errors that ``rlrn-train`` turns into one line (``rlrn-train: error: <message>``).

Everything a user can cause (an unknown model or setting, a checkpoint of another model, a BEV size
the model was not built for) raises a subclass of :class:`RlrnModelError`, exit code 2. A training
run that diverges raises :class:`NonFiniteLossError` (exit code 1): not bad input, but a stop with
a message. Anything else is a bug and may show a traceback.
"""

from __future__ import annotations


class RlrnModelError(Exception):
    """A user-facing problem of the trainer: one line, exit code 2."""

    exit_code = 2


class ConfigError(RlrnModelError):
    """A setting, preset or model name is unknown or out of range."""


class CheckpointError(RlrnModelError):
    """A checkpoint or run folder is missing, damaged, or of another model, schema or BEV size."""


class NonFiniteLossError(RlrnModelError):
    """The loss became NaN or inf; the run stopped and kept its last good checkpoint."""

    exit_code = 1
