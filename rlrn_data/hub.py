"""Reading rlrn datasets with other tools: decoding ``bev`` wherever it comes from.

``bev`` is stored as raw bytes (``n_agents`` x H x W x 3 uint8, C order) in a binary column: the
fastest layout to read and the smallest to store. Most tools hand those bytes back intact (pyarrow,
pandas, polars, DuckDB, ``datasets`` without a format). ``datasets``' ``with_format('numpy')`` and
``'torch'`` turn them into numpy byte strings, which drop *trailing zero bytes* (black pixels at the
end of the last image). Only zeros are dropped and the true length is known, so padding back with
zeros restores the exact bytes: :func:`decode_bev` does that.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

BEV_CHANNELS = 3


def _one(value, n_agents: int, height: int, width: int) -> np.ndarray:
    blob = bytes(value)
    size = n_agents * height * width * BEV_CHANNELS
    if len(blob) > size:
        raise ValueError(f"bev value of {len(blob)} bytes is longer than n_agents x height x width x 3 = {size}: "
                         f"wrong n_agents ({n_agents}) or image size ({height}x{width})?")
    return np.frombuffer(blob.ljust(size, b"\0"), np.uint8).reshape(n_agents, height, width, BEV_CHANNELS)


def decode_bev(value, n_agents: int | Sequence[int], height: int, width: int) -> np.ndarray:
    """The BEV images of one sample, uint8 [n_agents, H, W, 3], or of a batch, uint8 [B, n_agents, H, W, 3].

    ``value``: one value (``bytes``, ``np.bytes_``) or a batch of them (a list, or a numpy byte-string
    array as ``with_format('numpy')`` gives). A batch must share one ``n_agents`` (one partition, or pass
    its value per row as a sequence of equal values); rows of different sizes are decoded one by one."""
    if isinstance(value, (bytes, bytearray, memoryview, np.bytes_)) or (
            isinstance(value, np.ndarray) and value.ndim == 0):
        return _one(value.item() if isinstance(value, np.ndarray) else value, int(np.asarray(n_agents).flat[0]),
                    height, width)
    values = list(value)
    counts = np.broadcast_to(np.asarray(n_agents, dtype=np.int64), (len(values),))
    if len(set(counts.tolist())) > 1:
        raise ValueError(f"a batch of different n_agents {sorted(set(counts.tolist()))}: decode its rows one by one")
    if not values:
        return np.zeros((0, int(counts[0]) if len(counts) else 0, height, width, BEV_CHANNELS), np.uint8)
    return np.stack([_one(v, int(c), height, width) for v, c in zip(values, counts)])
