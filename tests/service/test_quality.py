"""Warnings of a layout: computed once (``seg2reg.service.core.quality``), the same in JSON and on the CLI."""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from seg2reg.service.core.geometry.upright import MIN_CONFIDENCE, Alignment
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import DEFAULT_MIN_PLANE_AGREEMENT
from seg2reg.service.core.quality import layout_warnings
from seg2reg.service.outputs.document import LayoutResponse, ModelInfo

SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _alignment(confidence: float) -> Alignment:
    return Alignment(np.eye(3), 0.0, 0.0, 0.0, confidence, 10)


def _layout(plane_agreement: float, alignment: Optional[Alignment] = None) -> Layout:
    return Layout(
        floor_polygon=SQUARE,
        layout_height=2.5,
        camera_height=1.6,
        primary_polygon=SQUARE,
        ceiling_polygon=SQUARE,
        secondary_cameras=np.zeros((0, 2)),
        plan_source="ceiling",
        plane_agreement=plane_agreement,
        alignment=alignment,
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


def test_an_alignment_without_trust_gives_a_warning() -> None:
    (warning,) = layout_warnings(_layout(0.93, _alignment(0.12)))
    assert warning.code == "alignment_uncertain"
    assert "no reliable vertical lines" in warning.message and "0.12" in warning.message
    assert layout_warnings(_layout(0.93, _alignment(MIN_CONFIDENCE))) == ()
    assert layout_warnings(_layout(0.93)) == ()  # align "off": no estimate, no warning
    codes = [w.code for w in layout_warnings(_layout(0.03, _alignment(0.0)))]
    assert codes == ["low_plane_agreement", "alignment_uncertain"]
    document = LayoutResponse.from_layout(
        _layout(0.93, _alignment(0.0)), ModelInfo(name="m", input_height=64, input_width=128)
    )
    assert [w.code for w in document.warnings] == ["alignment_uncertain"]


def test_a_corner_beyond_the_rays_reach_gives_a_warning_at_any_camera_height() -> None:
    # The reach is FAR_CANONICAL = 16 canonical units: 16 m at a 1.6 m camera, 8 m at 0.8 m. At a
    # 256-row map one row spans (r² + z²) / z · π / 256 there: (16.1² + 1.6²) / 1.6 · π / 256 = 2.0 m,
    # (8.1² + 0.8²) / 0.8 · π / 256 = 1.0 m.
    columns = np.zeros((512, 2))
    for camera_m, inside_m, outside_m, row_m in ((1.6, 15.9, 16.1, "2.0"), (0.8, 7.9, 8.1, "1.0")):
        near = np.array([[inside_m, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        far = near * (outside_m / inside_m)
        layout = dataclasses.replace(_layout(0.93), primary_polygon=columns, camera_height=camera_m)
        assert layout_warnings(dataclasses.replace(layout, floor_polygon=near)) == ()
        (warning,) = layout_warnings(dataclasses.replace(layout, floor_polygon=far))
        assert warning.code == "beyond_reach"
        assert f"{outside_m:.1f} m from the camera, beyond the {2 * 8 * camera_m / 1.6:.1f} m" in warning.message
        assert f"one pixel row spans {row_m} m" in warning.message
