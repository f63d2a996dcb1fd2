"""Errors that the command line turns into one line and exit code 2.

Every problem a user can cause (bad settings, a bad folder, a damaged shard) raises one of these
with a message that names the file, column, value and allowed range. Anything else is a bug and is
allowed to show a traceback.
"""

from __future__ import annotations


class RlrnDataError(Exception):
    """A user-facing problem: printed as ``rlrn-data: error: <message>``, exit code 2."""


class ConfigError(RlrnDataError):
    """A setting is unknown or out of its allowed range."""


class ScenarioError(RlrnDataError):
    """A SUMO scenario is missing, malformed or has no usable vehicles."""


class DatasetError(RlrnDataError):
    """A dataset folder is missing, locked, damaged or of another schema version."""
