"""The floor plan traced from the ceiling line (default) or the floor line, on oracle maps.

The maps stitch the ceiling half of one room's oracle map onto the floor half of another's: a
floor line that stops at furniture in front of a wall, or a ceiling half that describes a
different room altogether.
"""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.core.options import DEFAULT_MIN_PLANE_AGREEMENT, LayoutOptions

H, W = 512, 1024
LAYOUT_HEIGHT = 2.8  # canonical units: the ceiling is 1.2 above the camera
ROOM = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]])
# A 1-deep sideboard along the whole x = 3 wall: the floor line stops at x = 2 there.
FURNISHED_FLOOR = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 2.5], [-2.0, 2.5]])


def _stitched(ceiling_room: np.ndarray, floor_room: np.ndarray) -> np.ndarray:
    """Upper half (ceiling) from one room's map, lower half (floor) from another's."""
    ceiling = density_logits_from_layout(ceiling_room, LAYOUT_HEIGHT, H, W)
    floor = density_logits_from_layout(floor_room, LAYOUT_HEIGHT, H, W)
    return np.concatenate([ceiling[: H // 2], floor[H // 2 :]])


def test_the_ceiling_plan_sees_past_furniture_that_hides_the_floor_line() -> None:
    logits = _stitched(ROOM, FURNISHED_FLOOR)
    from_ceiling = density_to_layout(logits, LayoutOptions(simplify_m=0.0))
    from_floor = density_to_layout(logits, LayoutOptions(simplify_m=0.0, plan_source="floor"))
    assert from_ceiling.plan_source == "ceiling" and from_floor.plan_source == "floor"
    assert iou_2d(from_ceiling.floor_polygon, ROOM) >= 0.97
    # The floor plan is the furnished room: 16 of the room's 20 m² (IoU 0.8).
    assert iou_2d(from_floor.floor_polygon, ROOM) == pytest.approx(0.8, abs=0.02)
    assert iou_2d(from_floor.floor_polygon, FURNISHED_FLOOR) >= 0.97
    # The sideboard is seen by ~18 % of the rays; the median scale ignores them, eq. 7 does not.
    assert from_ceiling.layout_height == pytest.approx(LAYOUT_HEIGHT, rel=0.01)
    assert from_floor.layout_height < LAYOUT_HEIGHT - 0.05
    assert from_ceiling.plane_agreement == pytest.approx(from_floor.plane_agreement)
    assert from_ceiling.plane_agreement == pytest.approx(0.8, abs=0.02)


def test_a_ceiling_that_disagrees_with_the_floor_falls_back_to_the_floor_plan() -> None:
    # The ceiling half shows a room a quarter the size, beside the camera: no scale maps it onto the floor.
    elsewhere = np.array([[-0.6, -0.4], [0.4, -0.4], [0.4, 2.4], [-0.6, 2.4]])
    logits = _stitched(elsewhere, ROOM)
    default = density_to_layout(logits, LayoutOptions(simplify_m=0.0))
    assert default.plane_agreement < DEFAULT_MIN_PLANE_AGREEMENT
    assert default.plan_source == "floor"
    floor = density_to_layout(logits, LayoutOptions(simplify_m=0.0, plan_source="floor"))
    # OpenCV's threaded remap may round a bilinear sample differently between runs (~1e-8).
    np.testing.assert_allclose(default.floor_polygon, floor.floor_polygon, atol=1e-6)
    assert default.layout_height == floor.layout_height
    assert iou_2d(default.floor_polygon, ROOM) >= 0.97
    forced = density_to_layout(logits, LayoutOptions(simplify_m=0.0, min_plane_agreement=0.0))
    assert forced.plan_source == "ceiling"
    assert iou_2d(forced.floor_polygon, ROOM) < 0.8


def test_on_a_consistent_map_both_sources_give_the_room() -> None:
    logits = density_logits_from_layout(ROOM, LAYOUT_HEIGHT, H, W)
    for source in ("ceiling", "floor"):
        layout = density_to_layout(logits, LayoutOptions(simplify_m=0.0, plan_source=source))
        assert layout.plan_source == source
        assert iou_2d(layout.floor_polygon, ROOM) >= 0.97
        assert layout.layout_height == pytest.approx(LAYOUT_HEIGHT, rel=0.01)
        assert layout.plane_agreement >= 0.97
