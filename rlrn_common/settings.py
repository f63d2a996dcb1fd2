"""The one config toolkit: frozen dataclasses to and from JSON, driven by their type hints.

* :func:`from_dict` builds a dataclass from a JSON object, checking every value against its field's
  type hint (``bool``, ``int``, ``float``, ``str``, nested dataclasses, ``tuple[X, ...]`` and fixed
  tuples like ``tuple[str, float]``, tuples of dataclasses) and rejecting unknown keys with the list of
  the valid ones; the dataclass's own ``__post_init__`` then checks the ranges.
* :func:`to_dict` is its inverse (tuples become lists); :func:`settings_hash` names content by it.
* :func:`with_overrides` replaces dotted keys (``sampling.obs_range``); in a list of objects that have
  a ``name`` the element is addressed by its name (``splits.train.seeds``).

Every error is a :class:`SettingsError` (a ``ValueError``) with a one-line message naming the key; the
packages turn it into their own error class (``rlrn_data.errors.ConfigError``,
``rlrn_model.errors.ConfigError``) with :func:`catching`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import typing
from typing import Any, Iterator, Mapping


class SettingsError(ValueError):
    """A setting is unknown or of the wrong kind."""


@contextlib.contextmanager
def catching(error: type[Exception]) -> Iterator[None]:
    """Re-raise :class:`SettingsError` as ``error`` (same message, no chained traceback)."""
    try:
        yield
    except SettingsError as e:
        raise error(str(e)) from None


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain JSON-able dict of a dataclass (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def first_difference(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """The first place where two JSON-like values differ: (dotted path, a's value, b's value), or None.
    Dicts are compared key by key (sorted), lists of equal length item by item (``path[i]``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            found = first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            found = first_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (path, a, b)


def settings_hash(payload: Any) -> str:
    """sha256 (16 hex digits) of the canonical JSON of ``payload``: names outputs by their content."""
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def from_dict(cls: type, data: Any, where: str = "config") -> Any:
    """Build ``cls`` from a JSON object, rejecting unknown keys and values of the wrong kind."""
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise SettingsError(f"{where} must be a JSON object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(valid))
    if unknown:
        raise SettingsError(f"unknown setting {where}.{unknown[0]} (valid: {', '.join(valid)})")
    return cls(**{name: _coerce(hints[name], value, f"{where}.{name}") for name, value in data.items()})


def _coerce(tp: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise SettingsError(f"{where} = {value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(f"{where} = {value!r} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SettingsError(f"{where} = {value!r} must be a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SettingsError(f"{where} = {value!r} must be a string")
        return value
    if typing.get_origin(tp) is tuple:
        if not isinstance(value, (list, tuple)):
            raise SettingsError(f"{where} = {value!r} must be a list")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise SettingsError(f"{where} = {value!r} must be a list of {len(args)} items")
        return tuple(_coerce(t, v, f"{where}[{i}]") for i, (t, v) in enumerate(zip(args, value)))
    return value


def with_overrides(cfg: Any, overrides: Mapping[str, Any], where: str = "config") -> Any:
    """A copy of the dataclass ``cfg`` with dotted keys replaced by JSON values, e.g.
    ``{"sampling.obs_range": 50}``; in a list of named objects an element is addressed by its name."""
    data = to_dict(cfg)
    for dotted, value in overrides.items():
        node: Any = data
        parts = dotted.split(".")
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(node, list) and all(isinstance(x, dict) and "name" in x for x in node):
                named = [x for x in node if x["name"] == part]
                if not named:
                    raise SettingsError(f"unknown {'.'.join(parts[:i]) or where} {part!r} in {dotted!r} "
                                        f"(valid: {', '.join(x['name'] for x in node)})")
                if last:
                    raise SettingsError(f"{dotted!r} names a whole entry; set one of its fields, e.g. "
                                        f"{dotted}.{next(iter(named[0]))}")
                node = named[0]
                continue
            if not isinstance(node, dict) or part not in node or (not last and not isinstance(node[part], (dict, list))):
                valid = ", ".join(sorted(node)) if isinstance(node, dict) else "none"
                raise SettingsError(f"unknown setting {dotted!r} (valid at this level: {valid})")
            if last:
                node[part] = value
            else:
                node = node[part]
    return from_dict(type(cfg), data, where)


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested JSON object as dotted keys (lists are values), e.g. a partial config file."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``3``, ``1e-3``, ``[8, 16]``, ``true``); bare words are strings."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise SettingsError(f"--set {text!r}: expected KEY=VALUE, e.g. sampling.obs_range=50")
    try:
        json.loads(raw)
    except json.JSONDecodeError:
        return key.strip(), raw
    except (ValueError, RecursionError):  # a 5,000-digit number, brackets nested 10,000 deep: said below
        pass
    from .files import parse_json

    return key.strip(), parse_json(raw, f"--set {key.strip()}", SettingsError)
