"""Warnings of a layout: computed once (``seg2reg.service.quality``), the same in JSON and on the CLI."""

from __future__ import annotations

import dataclasses

import numpy as np

from seg2reg.service.layout import Layout
from seg2reg.service.options import DEFAULT_MIN_PLANE_AGREEMENT
from seg2reg.service.quality import layout_warnings
from seg2reg.service.schemas import LayoutResponse, ModelInfo

SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _layout(plane_agreement: float) -> Layout:
    return Layout(
        floor_polygon=SQUARE,
        layout_height=2.5,
        camera_height=1.6,
        primary_polygon=SQUARE,
        ceiling_polygon=SQUARE,
        secondary_cameras=np.zeros((0, 2)),
        plan_source="ceiling",
        plane_agreement=plane_agreement,
    )


def test_agreeing_planes_give_no_warning() -> None:
    assert layout_warnings(_layout(0.93)) == ()
    assert layout_warnings(_layout(DEFAULT_MIN_PLANE_AGREEMENT)) == ()


def test_disagreeing_planes_give_one_warning_naming_the_agreement() -> None:
    (warning,) = layout_warnings(_layout(0.03))
    assert warning.code == "low_plane_agreement"
    assert "0.03" in warning.message and "upright" in warning.message


def test_the_json_document_carries_the_same_warnings() -> None:
    layout = _layout(0.03)
    document = LayoutResponse.from_layout(layout, ModelInfo(name="m", input_height=64, input_width=128))
    assert [dataclasses.asdict(w) for w in layout_warnings(layout)] == [w.model_dump() for w in document.warnings]
    ok = LayoutResponse.from_layout(_layout(0.9), ModelInfo(name="m", input_height=64, input_width=128))
    assert ok.model_dump()["warnings"] == []
