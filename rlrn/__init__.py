"""The ``rlrn`` distribution: its version, the one place it is written (``pyproject.toml`` reads it).

The code lives in :mod:`rlrn_common`, :mod:`rlrn_data` (the dataset generator; no torch) and
:mod:`rlrn_model` (the trainer; needs the ``[train]`` extra)."""

__version__ = "0.1.0"
