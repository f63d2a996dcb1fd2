"""Errors that ``rlrn-train`` turns into one line (``rlrn-train: error: <message>``).

Everything a user can cause raises a subclass of :class:`RlrnModelError`: an unknown model, preset or
setting is a :class:`ConfigError` (exit code 2); a checkpoint or run folder that is missing, damaged,
locked, of another model or BEV size, or trained on inputs other than the dataset's, is a
:class:`CheckpointError`, and a predictions file that is missing, damaged or of another dataset a
:class:`PredictionsError` (exit code 3 both, a problem of the files).
A training run that diverges raises :class:`NonFiniteLossError` (exit code 1): not bad input, but a stop
with a message. The codes are those of :mod:`rlrn_common.cli`. Anything else is a bug and may show a
traceback.
"""

from __future__ import annotations


class RlrnModelError(Exception):
    """A user-facing problem of the trainer: one line, exit code 2."""

    exit_code = 2


class ConfigError(RlrnModelError):
    """A setting, preset or model name is unknown or out of range."""


class CheckpointError(RlrnModelError):
    """A checkpoint or run folder is missing, damaged, locked, or of another model, schema or BEV size."""

    exit_code = 3


class PredictionsError(RlrnModelError):
    """A predictions file (of ``rlrn-train predict``, or a report's cached one) is missing, not a regular
    file, damaged, or of another dataset."""

    exit_code = 3


class NonFiniteLossError(RlrnModelError):
    """The loss became NaN or inf; the run stopped and kept its last good checkpoint."""

    exit_code = 1
