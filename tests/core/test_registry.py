"""Method registries: one record per method, calls filtered to each method's own arguments."""

from dataclasses import dataclass

import pytest

from station.core.errors import StationError
from station.core.registry import Method, Registry


def _plain(x: int) -> int:
    return x


def _buffered(x: int, workspace: list[int] | None = None) -> int:
    return x + len(workspace or [])


@dataclass(frozen=True)
class _Options:
    scale: float = 1.0


def _scaled(x: int, options: _Options | None = None) -> float:
    return x * (options or _Options()).scale


FAMILY = Registry(
    "toy method",
    Method("plain", _plain, "no options"),
    Method("buffered", _buffered, "keeps buffers"),
    Method("scaled", _scaled, "has options", _Options),
)


def test_a_call_hands_each_method_only_what_its_signature_takes():
    assert FAMILY.call("plain", 2, workspace=[1, 2]) == 2
    assert FAMILY.call("buffered", 2, workspace=[1, 2]) == 4


def test_options_are_the_methods_own_and_a_key_no_method_knows_is_refused():
    assert FAMILY.options("scaled", {"scale": 3.0}) == _Options(3.0)
    assert FAMILY.options("plain", {"scale": 3.0}) is None  # another method's option: left out
    with pytest.raises(StationError, match="no toy method takes the option 'colour'; they take scale"):
        FAMILY.options("scaled", {"colour": 1})


def test_unknown_names_get_one_sentence_with_the_choices():
    assert FAMILY.names == ("plain", "buffered", "scaled") and "plain" in FAMILY
    with pytest.raises(StationError, match="unknown toy method 'other'; choose one of plain, buffered"):
        FAMILY.check("other")
