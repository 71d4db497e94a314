"""``LayoutOptions``: one validated, keyword-only, frozen object; metres at the boundary."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import CAMERA_HEIGHT_RANGE_M, MAX_SIMPLIFY_M, POLYGON_KINDS, LayoutOptions


@pytest.mark.parametrize(
    "changes",
    [
        {"camera_height_m": 0.0},
        {"camera_height_m": -1.6},
        {"camera_height_m": float("nan")},
        {"camera_height_m": float("inf")},
        {"camera_height_m": 0.19},
        {"camera_height_m": 10.5},
        {"camera_height_m": 1e300},
        {"merge": "hull"},
        {"n_secondary": -1},
        {"n_secondary": 2.5},
        {"secondary_rays": 2},
        {"secondary_samples": 1},
        {"camera_shrink": 0.0},
        {"camera_lobe_radius_canonical": -0.1},
        {"camera_lobe_radius_canonical": float("nan")},
        {"dedup_grid_canonical": 0.0},
        {"simplify_m": -1.0},
        {"simplify_m": 1e9},
        {"plan_source": "wall"},
        {"polygon": "dense"},
        {"polygon": None},
        {"min_plane_agreement": 1.5},
        {"min_plane_agreement": float("nan")},
        {"test_time_views": 3},
        {"align": "yes"},
        {"align": None},
        {"seed": True},
        {"seed": -1},
        {"camera_height_m": "1.5"},
        {"secondary": "false"},
        {"secondary": 1},
        {"include_primary": "yes"},
        {"test_time_views": True},
        {"test_time_views": 2.0},
    ],
    ids=lambda changes: "-".join(f"{k}={v}" for k, v in changes.items()),
)
def test_out_of_range_values_are_refused_naming_the_field(changes: dict) -> None:
    field = next(iter(changes)).removesuffix("_m")
    with pytest.raises(InvalidParameterError, match=field.split("_canonical")[0]):
        LayoutOptions(**changes)


def test_numpy_numbers_are_taken_as_python_numbers() -> None:
    options = LayoutOptions(camera_height_m=np.float32(1.5), n_secondary=np.int64(16), seed=np.uint8(3))
    assert (options.camera_height_m, options.n_secondary, options.seed) == (1.5, 16, 3)
    assert [type(value) for value in (options.camera_height_m, options.n_secondary, options.seed)] == [float, int, int]
    assert json.loads(json.dumps(dataclasses.asdict(options)))["n_secondary"] == 16
    with pytest.raises(InvalidParameterError, match="secondary must be true or false"):
        LayoutOptions(secondary=np.bool_(True))


def test_range_ends_are_accepted() -> None:
    low, high = CAMERA_HEIGHT_RANGE_M
    assert LayoutOptions(camera_height_m=low).camera_height_m == low
    assert LayoutOptions(camera_height_m=high, simplify_m=MAX_SIMPLIFY_M).simplify_m == MAX_SIMPLIFY_M
    assert LayoutOptions(n_secondary=0, min_plane_agreement=0.0).n_secondary == 0
    assert POLYGON_KINDS == ("walls", "raw") and LayoutOptions().polygon == "walls"
    assert [LayoutOptions(polygon=kind).polygon for kind in POLYGON_KINDS] == ["walls", "raw"]


def test_keyword_only_frozen_and_replace_validates_again() -> None:
    with pytest.raises(TypeError):
        LayoutOptions(1.5)  # type: ignore[misc]
    options = LayoutOptions(camera_height_m=1.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.secondary = False  # type: ignore[misc]
    assert options.replace(secondary=False) == LayoutOptions(camera_height_m=1.5, secondary=False)
    with pytest.raises(InvalidParameterError, match="camera_height"):
        options.replace(camera_height_m=0.0)
    with pytest.raises(InvalidParameterError, match="unknown option 'bogus', 'camera_height'; the options are cam"):
        options.replace(camera_height=1.5, bogus=1)


def test_simplify_is_metres_converted_to_canonical_units_by_the_camera_height() -> None:
    # a 2.4 m camera: 1 canonical unit is 1.5 m, so 0.06 m is 0.04 canonical
    assert LayoutOptions(camera_height_m=2.4, simplify_m=0.06).simplify_canonical == pytest.approx(0.04)
    assert LayoutOptions(camera_height_m=0.8).metres_per_canonical == pytest.approx(0.5)


def test_simplify_in_metres_gives_the_same_plan_shape_at_any_camera_height() -> None:
    """A 5 × 4 box whose walls wobble: simplified with one metric tolerance at two camera
    heights, the plans differ by the scale alone (tolerance scaled with the room)."""
    box = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]])
    logits = density_logits_from_layout(box, 2.8, 128, 256).astype(np.float32)
    options = LayoutOptions(secondary=False, polygon="raw")
    low = density_to_layout(logits, options.replace(camera_height_m=1.6, simplify_m=0.05))
    high = density_to_layout(logits, options.replace(camera_height_m=3.2, simplify_m=0.10))
    np.testing.assert_allclose(high.floor_polygon, 2 * low.floor_polygon, rtol=1e-9, atol=1e-9)
    raw = density_to_layout(logits, options.replace(simplify_m=0.0))
    assert 2 * low.n_vertices < raw.n_vertices
