"""Errors that the command line turns into one line and an exit code (those of :mod:`rlrn_common.cli`).

Every problem a user can cause (bad settings, a bad folder, a damaged shard) raises one of these
with a message that names the file, column, value and allowed range: settings and scenarios exit
with 2, datasets and output folders with 3. Anything else is a bug and is allowed to show a traceback.
"""

from __future__ import annotations


class RlrnDataError(Exception):
    """A user-facing problem: printed as ``rlrn-data: error: <message>``, exit code 2."""

    exit_code = 2


class ConfigError(RlrnDataError):
    """A setting is unknown or out of its allowed range."""


class ScenarioError(RlrnDataError):
    """A SUMO scenario is missing, malformed or has no usable vehicles."""


class DatasetError(RlrnDataError):
    """A dataset or output folder is missing, locked, damaged, not ours, or of another schema version."""

    exit_code = 3
