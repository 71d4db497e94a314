"""Choosing the answer format of ``POST /layout`` from ``format`` and ``Accept`` (RFC 9110 §12.5.1)."""

from __future__ import annotations

from typing import Optional

import pytest

from seg2reg.service.core.errors import NotAcceptableError
from seg2reg.service.rest.negotiation import OUTPUT_FORMATS, choose_output


@pytest.mark.parametrize(
    ("accept", "expected"),
    [
        (None, "json"),
        ("*/*", "json"),
        ("application/json", "json"),
        ("image/png", "overlay"),
        ("image/svg+xml", "plan"),
        ("model/gltf-binary", "mesh"),
        ("image/*", "overlay"),
        ("Image/SVG+XML", "plan"),
        ("image/png;q=0.5, image/svg+xml", "plan"),
        ("image/png, image/svg+xml;q=0.9, */*;q=0.1", "overlay"),
        ("text/html, */*;q=0.8", "json"),
        ("application/json;q=0, image/svg+xml;q=0.2", "plan"),
        ("image/png;q=oops", "overlay"),
    ],
)
def test_accept_picks_the_offered_type_of_highest_weight(accept: Optional[str], expected: str) -> None:
    assert choose_output(accept, None).name == expected


@pytest.mark.parametrize("accept", ["text/html", "image/jpeg", "application/json;q=0", "*/*;q=0"])
def test_nothing_acceptable_is_refused(accept: str) -> None:
    with pytest.raises(NotAcceptableError, match="offered"):
        choose_output(accept, None)


def test_the_format_field_wins_and_is_the_only_way_to_horizonnet() -> None:
    assert choose_output("image/png", "plan").name == "plan"
    assert choose_output(None, "horizonnet").media_type == "application/json"
    assert not OUTPUT_FORMATS["horizonnet"].negotiable
    with pytest.raises(NotAcceptableError, match="unknown format"):
        choose_output(None, "pdf")


def test_only_the_overlay_and_mesh_need_the_full_panorama() -> None:
    assert {f.name for f in OUTPUT_FORMATS.values() if f.needs_panorama} == {"overlay", "mesh"}
