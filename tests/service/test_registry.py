"""The generic registry of named records (``seg2reg.service.core.registry``) and the runtime's decoders in it."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from seg2reg.service.core.decoders import DECODERS
from seg2reg.service.core.errors import InvalidModelError, InvalidParameterError, NotAcceptableError
from seg2reg.service.core.registry import Registry


@dataclass(frozen=True)
class _Record:
    name: str
    value: int


def test_a_registry_maps_names_to_records_in_registration_order() -> None:
    registry = Registry("widget", (_Record("b", 1), _Record("a", 2)), InvalidParameterError)
    assert list(registry) == ["b", "a"] and len(registry) == 2
    assert registry["a"].value == 2 and registry.lookup("b").value == 1
    assert "c" not in registry and registry.get("c") is None
    with pytest.raises(InvalidParameterError, match=r"^unknown widget 'c'; known: b, a$"):
        registry.lookup("c")
    with pytest.raises(NotAcceptableError, match="unknown widget 'c'"):
        registry.lookup("c", NotAcceptableError)


def test_two_records_of_one_name_are_refused() -> None:
    with pytest.raises(ValueError, match="two widgets are named 'a'"):
        Registry("widget", (_Record("a", 1), _Record("a", 2)), InvalidParameterError)


def test_the_runtime_decoders_name_their_outputs_once() -> None:
    assert list(DECODERS) == ["seg2reg", "horizonnet", "led2"]
    assert DECODERS["seg2reg"].output_names == ("logits",)
    assert DECODERS["horizonnet"].output_names == ("boundaries", "corners")
    assert DECODERS["led2"].output_names == ("horizon_depth", "layout_height")
    for decoder in DECODERS.values():
        assert len(set(decoder.output_names)) == len(decoder.outputs)
    with pytest.raises(InvalidModelError, match="unknown decoder 'lstm'; known: seg2reg, horizonnet, led2"):
        DECODERS.lookup("lstm")
