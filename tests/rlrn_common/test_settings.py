"""rlrn_common.settings: type-hint-driven configs, dotted overrides, named list entries."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from rlrn_common.settings import SettingsError, flatten, from_dict, parse_override, to_dict, with_overrides


@dataclass(frozen=True)
class Part:
    name: str = "a"
    size: int = 1
    weights: tuple[tuple[str, float], ...] = (("x", 1.0),)


@dataclass(frozen=True)
class Whole:
    rate: float = 0.5
    on: bool = True
    tags: tuple[str, ...] = ("t",)
    part: Part = field(default_factory=Part)
    parts: tuple[Part, ...] = (Part("a"), Part("b", 2))


def test_round_trip_and_types():
    w = Whole()
    assert from_dict(Whole, to_dict(w)) == w
    assert to_dict(w)["parts"][1] == {"name": "b", "size": 2, "weights": [["x", 1.0]]}
    assert from_dict(Whole, {"rate": 1}).rate == 1.0 and from_dict(Whole, {"part": {"size": 3.0}}).part.size == 3


@pytest.mark.parametrize("data, match", [
    ({"rate": "fast"}, r"config.rate = 'fast' must be a finite number"),
    ({"on": 1}, r"config.on = 1 must be true or false"),
    ({"part": {"size": 1.5}}, r"config.part.size = 1.5 must be an integer"),
    ({"tags": "t"}, r"config.tags = 't' must be a list"),
    ({"part": {"weights": [["x", 1.0, 2.0]]}}, r"config.part.weights\[0\] = .* must be a list of 2 items"),
    ({"part": {"weights": [[1, 1.0]]}}, r"config.part.weights\[0\]\[0\] = 1 must be a string"),
    ({"speed": 1}, r"unknown setting config.speed \(valid: rate, on, tags, part, parts\)"),
    ([1], r"config must be a JSON object, got list"),
])
def test_bad_values_name_the_key(data, match):
    with pytest.raises(SettingsError, match=match):
        from_dict(Whole, data)


def test_overrides_and_named_entries():
    w = with_overrides(Whole(), {"part.size": 5, "parts.b.size": 7, "tags": ["u", "v"]})
    assert w.part.size == 5 and w.parts[1].size == 7 and w.parts[0].size == 1 and w.tags == ("u", "v")
    with pytest.raises(SettingsError, match=r"unknown parts 'c' in 'parts.c.size' \(valid: a, b\)"):
        with_overrides(Whole(), {"parts.c.size": 1})
    with pytest.raises(SettingsError, match=r"unknown setting 'part.colour' \(valid at this level: name, size"):
        with_overrides(Whole(), {"part.colour": 1})
    assert flatten({"a": {"b": 1, "c": [1, {"d": 2}]}}) == {"a.b": 1, "a.c": [1, {"d": 2}]}
    assert parse_override("x.y=[1, 2]") == ("x.y", [1, 2]) and parse_override("x=word") == ("x", "word")
    with pytest.raises(SettingsError, match="expected KEY=VALUE"):
        parse_override("novalue")


def test_first_difference_names_the_path_and_both_values():
    from rlrn_common.settings import first_difference

    a = {"sim": {"step": 0.1}, "splits": [{"seeds": [1]}, {"seeds": [2]}]}
    assert first_difference(a, a) is None
    assert first_difference(a, {**a, "sim": {"step": 0.2}}) == ("sim.step", 0.1, 0.2)
    assert first_difference(a, {**a, "splits": [{"seeds": [1]}, {"seeds": [3]}]}) == ("splits[1].seeds[0]", 2, 3)
    assert first_difference({"x": [1]}, {"x": [1, 2]}) == ("x", [1], [1, 2])  # lists of other lengths as a whole
    assert first_difference({"x": 1}, {}) == ("x", 1, None)


@pytest.mark.parametrize("text, match", [("a=" + "1" * 5000, "--set a: a number too long to read"),
                                         ("a=" + "[" * 5000 + "]" * 5000, "--set a: JSON nested more than 64 deep")])
def test_an_override_too_long_or_too_deep_is_one_line(text, match):
    with pytest.raises(SettingsError, match=match):
        parse_override(text)
    assert parse_override("a=[") == ("a", "[")  # not JSON: a bare word, as before
