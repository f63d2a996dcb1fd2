"""Checkpoints without pickle: tensors in safetensors, everything else in a JSON file beside them.

A checkpoint ``NAME`` is two files: ``NAME.safetensors`` (every tensor of the state dict, keyed by its
path in the dict) and ``NAME.json`` (metadata, the non-tensor rest of the state, and the sha256 of
the tensor file). Both are written to a temporary name in the same folder and moved into place with
``os.replace``, tensors first, so a JSON file exists only beside a complete tensor file. Loading
checks the hash and reads with ``safetensors.torch.load_file``; ``torch.load`` is never called.
:func:`latest_good` walks the checkpoints newest first and falls back past torn or damaged ones.
"""

from __future__ import annotations

import json
import logging
import pathlib
from typing import Any, Callable

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from rlrn_common.files import atomic_path, read_json, sha256_file, write_atomic

from .errors import CheckpointError

FORMAT_VERSION = 1  # bump when changing the layout of the files
MAX_META_BYTES = 16 * 2**20  # the JSON half: settings and a skeleton of names, KiB in practice
logger = logging.getLogger("rlrn_model")


def flatten(obj: Any, tensors: dict[str, torch.Tensor], path: str = "") -> Any:
    """A JSON skeleton of ``obj`` with every tensor (and numpy array) moved into ``tensors``."""
    if isinstance(obj, torch.Tensor):
        tensors[path] = obj.detach().to("cpu").contiguous().clone()
        return {"__tensor__": path}
    if isinstance(obj, np.ndarray):
        tensors[path] = torch.from_numpy(np.ascontiguousarray(obj)).clone()
        return {"__ndarray__": path}
    if isinstance(obj, dict):
        return {"__dict__": [[k, flatten(v, tensors, f"{path}/{k}")] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        items = [flatten(v, tensors, f"{path}/{i}") for i, v in enumerate(obj)]
        return {"__tuple__": items} if isinstance(obj, tuple) else items
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, (np.integer, np.floating, np.bool_)):
        return obj.item()
    raise TypeError(f"cannot store {type(obj).__name__} at {path!r} in a checkpoint")


def unflatten(skeleton: Any, tensors: dict[str, torch.Tensor]) -> Any:
    """Inverse of :func:`flatten`."""
    if isinstance(skeleton, list):
        return [unflatten(v, tensors) for v in skeleton]
    if isinstance(skeleton, dict):
        if "__tensor__" in skeleton:
            return tensors[skeleton["__tensor__"]]
        if "__ndarray__" in skeleton:
            return tensors[skeleton["__ndarray__"]].numpy()
        if "__tuple__" in skeleton:
            return tuple(unflatten(v, tensors) for v in skeleton["__tuple__"])
        return {k: unflatten(v, tensors) for k, v in skeleton["__dict__"]}
    return skeleton


def save_checkpoint(directory: pathlib.Path, name: str, state: dict[str, Any], meta: dict[str, Any]
                    ) -> pathlib.Path:
    """Write ``NAME.safetensors`` + ``NAME.json`` atomically; returns the JSON path."""
    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, torch.Tensor] = {}
    skeleton = flatten(state, tensors)
    tensor_path = directory / f"{name}.safetensors"
    with atomic_path(tensor_path) as tmp:
        save_file(tensors, str(tmp), metadata={"rlrn.checkpoint_format": str(FORMAT_VERSION)})
        digest = sha256_file(tmp)
    doc = {"format_version": FORMAT_VERSION, **meta, "tensor_file": tensor_path.name, "sha256": digest,
           "state": skeleton}
    json_path = directory / f"{name}.json"
    write_atomic(json_path, json.dumps(doc, indent=1).encode())
    return json_path


def read_meta(json_path: pathlib.Path) -> dict[str, Any]:
    """The JSON half of a checkpoint (CheckpointError if missing or not JSON)."""
    if not pathlib.Path(json_path).exists():
        raise CheckpointError(f"{json_path}: no such checkpoint")
    doc = read_json(json_path, lambda m: CheckpointError(f"damaged checkpoint metadata: {m}"), MAX_META_BYTES)
    if not isinstance(doc, dict) or doc.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{json_path}: not an rlrn checkpoint of format {FORMAT_VERSION}")
    name = doc.get("tensor_file")
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise CheckpointError(f"{json_path}: tensor_file = {name!r} is not a file name beside it (damaged or forged)")
    return doc


def load_checkpoint(json_path: pathlib.Path, map_location: str | torch.device = "cpu"
                    ) -> tuple[dict[str, Any], dict[str, Any]]:
    """(state, meta) of a checkpoint; CheckpointError when torn, damaged or tampered with."""
    json_path = pathlib.Path(json_path)
    meta = read_meta(json_path)
    tensor_path = json_path.with_name(meta["tensor_file"])  # a plain name: read_meta checked it
    if not tensor_path.is_file():
        raise CheckpointError(f"{json_path}: its tensor file {tensor_path.name} is missing")
    if sha256_file(tensor_path) != meta.get("sha256"):
        raise CheckpointError(f"{tensor_path}: content does not match the hash in {json_path.name} (torn write?)")
    try:
        tensors = load_file(str(tensor_path), device=str(map_location))
    except Exception as e:  # safetensors raises its own error types
        raise CheckpointError(f"{tensor_path}: not a readable safetensors file ({e})") from None
    try:
        state = unflatten(meta.pop("state"), tensors)
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{json_path}: state does not match its tensors ({e})") from None
    return state, meta


def checkpoint_names(directory: pathlib.Path, prefix: str = "ckpt-") -> list[pathlib.Path]:
    """JSON files of the checkpoints in ``directory``, oldest first (names sort by epoch)."""
    return sorted(pathlib.Path(directory).glob(f"{prefix}*.json"))


def latest_good(directory: pathlib.Path, prefix: str = "ckpt-", map_location: str = "cpu",
                warn: Callable[[str], None] = logger.warning
                ) -> tuple[dict[str, Any], dict[str, Any], pathlib.Path] | None:
    """The newest checkpoint that loads; damaged ones are reported through ``warn`` and skipped."""
    for json_path in reversed(checkpoint_names(directory, prefix)):
        try:
            state, meta = load_checkpoint(json_path, map_location)
        except CheckpointError as e:
            warn(f"skipping damaged checkpoint: {e}")
            continue
        return state, meta, json_path
    return None


def prune(directory: pathlib.Path, keep: int, prefix: str = "ckpt-") -> None:
    """Delete all but the newest ``keep`` checkpoints (and stray temporary files)."""
    for json_path in checkpoint_names(directory, prefix)[:-keep]:
        json_path.with_suffix(".safetensors").unlink(missing_ok=True)
        json_path.unlink(missing_ok=True)
    for tmp in pathlib.Path(directory).glob(f".{prefix}*.tmp"):
        tmp.unlink(missing_ok=True)
