"""density_to_layout on oracle logit maps of known rooms.

The oracle maps are binary (±12 per pixel), so a rendered wall lands on the centre of the
first exterior pixel: on average half a pixel too far. At 256 rows that bias alone costs
≈ 2.5 % IoU on a 5 × 4 room, so the IoU oracles run at 512 × 1024 where it is ≈ 1 %.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import shapely

from seg2reg.service.core.errors import InvalidDensityError, NoValidLayoutError
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.geometry.polygon import points_in_polygon, signed_area
from seg2reg.service.core.layout import Layout, density_to_layout
from seg2reg.service.core.metrics import corner_count, iou_2d
from seg2reg.service.core.options import DEFAULT_SECONDARY_SAMPLES, LayoutOptions

H, W = 512, 1024
LAYOUT_HEIGHT = 2.8  # canonical units, camera 1.6 above the floor
_ANGLES = np.deg2rad(90.0 + 72.0 * np.arange(5))
CONVEX = {
    "cuboid": np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]]),
    "pentagon": np.column_stack([0.3 + 3.0 * np.cos(_ANGLES), 0.2 + 3.0 * np.sin(_ANGLES)]),
    "skewed": np.array([[-2.5, -2.0], [3.0, -1.2], [2.2, 2.8], [-1.8, 2.0]]),
}
# The camera stands in the lower arm; the other arm is hidden behind the inner corner.
OCCLUDED = {
    "L": np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.0], [5.0, 1.0], [5.0, 3.5], [-1.5, 3.5]]),
    "T": np.array(
        [[-1.2, -4.0], [1.2, -4.0], [1.2, 1.0], [4.0, 1.0], [4.0, 3.0], [-4.0, 3.0], [-4.0, 1.0], [-1.2, 1.0]]
    ),
}


@pytest.fixture(scope="module")
def maps() -> dict[str, np.ndarray]:
    rooms = {**CONVEX, **OCCLUDED}
    return {name: density_logits_from_layout(polygon, LAYOUT_HEIGHT, H, W) for name, polygon in rooms.items()}


def _canonical_iou(layout: Layout, truth: np.ndarray) -> float:
    return iou_2d(layout.floor_polygon * (1.6 / layout.camera_height), truth)


@pytest.mark.parametrize("name", sorted(CONVEX))
def test_convex_rooms(maps: dict[str, np.ndarray], name: str) -> None:
    primary_only = density_to_layout(maps[name], LayoutOptions(simplify_m=0.0, secondary=False))
    merged = density_to_layout(maps[name], LayoutOptions(simplify_m=0.0))
    assert _canonical_iou(primary_only, CONVEX[name]) >= 0.98
    assert _canonical_iou(merged, CONVEX[name]) >= 0.98
    assert merged.layout_height == pytest.approx(LAYOUT_HEIGHT, rel=0.01)


@pytest.mark.parametrize("samples", [DEFAULT_SECONDARY_SAMPLES, 1024], ids=["default-K", "paper-K"])
@pytest.mark.parametrize("name", sorted(OCCLUDED))
def test_occluded_rooms_need_secondary_cameras(maps: dict[str, np.ndarray], name: str, samples: int) -> None:
    primary_iou = _canonical_iou(
        density_to_layout(maps[name], LayoutOptions(simplify_m=0.0, secondary=False)), OCCLUDED[name]
    )
    merged = density_to_layout(maps[name], LayoutOptions(simplify_m=0.0, secondary_samples=samples))
    assert primary_iou < 0.9
    assert _canonical_iou(merged, OCCLUDED[name]) >= 0.97
    assert merged.layout_height == pytest.approx(LAYOUT_HEIGHT, rel=0.01)


def test_union_merge_also_recovers_the_hidden_arm(maps: dict[str, np.ndarray]) -> None:
    layout = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, merge="union"))
    assert _canonical_iou(layout, OCCLUDED["L"]) >= 0.96
    assert shapely.Polygon(layout.floor_polygon).is_valid


def test_output_is_a_simple_ccw_polygon_with_inside_cameras(maps: dict[str, np.ndarray]) -> None:
    layout = density_to_layout(maps["T"], LayoutOptions(simplify_m=0.0, n_secondary=12))
    assert layout.floor_polygon.dtype == np.float64 and layout.floor_polygon.shape[1] == 2
    assert shapely.Polygon(layout.floor_polygon).is_valid and signed_area(layout.floor_polygon) > 0
    assert layout.primary_polygon.shape == (W, 2) and layout.ceiling_polygon.shape == (W, 2)
    assert layout.secondary_cameras.shape == (12, 2)
    assert points_in_polygon(layout.secondary_cameras, layout.primary_polygon).all()
    assert set(layout.timings_ms) == {"primary", "height", "secondary", "merge", "walls", "confidence", "total"}
    assert layout.area_m2 == pytest.approx(abs(signed_area(layout.floor_polygon)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        layout.layout_height = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        layout.floor_polygon[0, 0] = 1.0


def test_primary_only_layout(maps: dict[str, np.ndarray]) -> None:
    layout = density_to_layout(maps["cuboid"], LayoutOptions(simplify_m=0.0, secondary=False, polygon="raw"))
    assert layout.secondary_cameras.shape == (0, 2)
    assert layout.n_vertices == W and signed_area(layout.floor_polygon) > 0
    np.testing.assert_array_equal(layout.floor_polygon, layout.primary_polygon[::-1])


def test_camera_height_scales_lengths_exactly(maps: dict[str, np.ndarray]) -> None:
    canonical = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, camera_height_m=1.6))
    tall = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, camera_height_m=2.4))
    np.testing.assert_allclose(tall.floor_polygon, canonical.floor_polygon * 1.5, rtol=1e-12)
    np.testing.assert_allclose(tall.primary_polygon, canonical.primary_polygon * 1.5, rtol=1e-12)
    np.testing.assert_allclose(tall.secondary_cameras, canonical.secondary_cameras * 1.5, rtol=1e-12)
    assert tall.layout_height == pytest.approx(canonical.layout_height * 1.5, rel=1e-12)
    assert tall.camera_height == 2.4


def test_same_seed_same_layout_other_seed_other_cameras(maps: dict[str, np.ndarray]) -> None:
    first = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, seed=5))
    again = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, seed=5))
    other = density_to_layout(maps["L"], LayoutOptions(simplify_m=0.0, seed=6))
    np.testing.assert_array_equal(first.floor_polygon, again.floor_polygon)
    np.testing.assert_array_equal(first.secondary_cameras, again.secondary_cameras)
    assert not np.array_equal(first.secondary_cameras, other.secondary_cameras)


def test_float64_logits_give_the_same_room(maps: dict[str, np.ndarray]) -> None:
    f32 = density_to_layout(maps["pentagon"], LayoutOptions(simplify_m=0.0, secondary=False))
    f64 = density_to_layout(maps["pentagon"].astype(np.float64), LayoutOptions(simplify_m=0.0, secondary=False))
    np.testing.assert_allclose(f64.floor_polygon, f32.floor_polygon, atol=1e-4)


@pytest.mark.parametrize(
    "logits",
    [
        np.zeros((32, 64), dtype=np.int32),
        np.zeros((1, 32, 64), dtype=np.float32),
        np.zeros((32, 60), dtype=np.float32),
        np.zeros((8, 16), dtype=np.float32),
        np.full((32, 64), np.nan, dtype=np.float32),
    ],
    ids=["integer", "3d", "not-2-to-1", "too-small", "nan"],
)
def test_malformed_logits_raise(logits: np.ndarray) -> None:
    with pytest.raises(InvalidDensityError):
        density_to_layout(logits, LayoutOptions(simplify_m=0.0))


def test_camera_lobe_radius_keeps_secondary_cameras_out_of_a_doorway_leak() -> None:
    # A 4 × 4 room with a 0.6-wide lobe 3 long along +x, seen from the camera at the origin.
    leaky = np.array([[-2, -2], [2, -2], [2, -0.3], [5, -0.3], [5, 0.3], [2, 0.3], [2, 2], [-2, 2]], dtype=float)
    logits = density_logits_from_layout(leaky, LAYOUT_HEIGHT, 256, 512)
    everywhere = density_to_layout(
        logits, LayoutOptions(simplify_m=0.0, n_secondary=200, camera_lobe_radius_canonical=0.0)
    ).secondary_cameras
    default = density_to_layout(logits, LayoutOptions(simplify_m=0.0, n_secondary=200)).secondary_cameras
    # Shrunk by 0.9 the lobe spans x ∈ [1.8, 4.5]: ~10 % of uniform cameras stand in it.
    assert np.mean(everywhere[:, 0] > 2.2) > 0.04
    assert default[:, 0].max() < 2.2


@pytest.mark.parametrize("value", [12.0, -12.0], ids=["all-exterior", "all-interior"])
def test_maps_without_a_room_raise(value: float) -> None:
    with pytest.raises(NoValidLayoutError):
        density_to_layout(np.full((64, 128), value, dtype=np.float32), LayoutOptions(simplify_m=0.0))


def test_blurred_noisy_density_still_gives_a_valid_room() -> None:
    logits = density_logits_from_layout(OCCLUDED["L"], LAYOUT_HEIGHT, 256, 512)
    noise = np.random.default_rng(0).normal(0.0, 2.0, logits.shape).astype(np.float32)
    noisy = cv2.GaussianBlur(logits, (0, 0), 2.0) + noise
    for merge in ("mst", "union"):
        layout = density_to_layout(noisy, LayoutOptions(simplify_m=0.0, merge=merge))
        assert shapely.Polygon(layout.floor_polygon).is_valid
        assert _canonical_iou(layout, OCCLUDED["L"]) >= 0.94
        assert layout.layout_height == pytest.approx(LAYOUT_HEIGHT, rel=0.01)


def test_simplification_keeps_the_room_with_few_corners(maps: dict[str, np.ndarray]) -> None:
    layout = density_to_layout(maps["cuboid"], LayoutOptions(simplify_m=0.05))
    assert corner_count(layout.floor_polygon) <= 8
    assert shapely.Polygon(layout.floor_polygon).is_valid and signed_area(layout.floor_polygon) > 0
    assert _canonical_iou(layout, CONVEX["cuboid"]) >= 0.98


@pytest.mark.parametrize("name, corners", [("cuboid", 4), ("skewed", 4), ("L", 6), ("T", 8)])
def test_wall_polygons_have_the_rooms_corners(maps: dict[str, np.ndarray], name: str, corners: int) -> None:
    truth = {**CONVEX, **OCCLUDED}[name]
    walls = density_to_layout(maps[name], LayoutOptions(camera_height_m=2.4))
    assert walls.n_vertices == corners == corner_count(walls.floor_polygon)
    assert shapely.Polygon(walls.floor_polygon).is_valid and signed_area(walls.floor_polygon) > 0
    # Every true corner within 6 canonical cm of a fitted one (the oracle's walls land ≈ ½ pixel out).
    fitted = walls.floor_polygon * (1.6 / 2.4)
    assert np.hypot(*(fitted[None] - truth[:, None]).transpose(2, 0, 1)).min(axis=1).max() < 0.06
    edges = np.hypot(*(np.roll(walls.floor_polygon, -1, axis=0) - walls.floor_polygon).T)
    np.testing.assert_allclose(walls.wall_lengths_m, edges, rtol=1e-12)
    assert walls.timings_ms["walls"] > 0 and _canonical_iou(walls, truth) >= 0.97


def test_raw_polygon_is_the_merged_polygon_with_its_edge_lengths(maps: dict[str, np.ndarray]) -> None:
    options = LayoutOptions(simplify_m=0.0, polygon="raw")
    raw = density_to_layout(maps["L"], options)
    assert raw.n_vertices > 100
    edges = np.hypot(*(np.roll(raw.floor_polygon, -1, axis=0) - raw.floor_polygon).T)
    np.testing.assert_allclose(raw.wall_lengths_m, edges, rtol=1e-12)
    # The wall fit of the same merged polygon is its regularisation; the raw one is untouched by it.
    walls = density_to_layout(maps["L"], options.replace(polygon="walls"))
    np.testing.assert_array_equal(raw.primary_polygon, walls.primary_polygon)
    assert walls.n_vertices == 6 and _canonical_iou(walls, OCCLUDED["L"]) >= _canonical_iou(raw, OCCLUDED["L"]) - 0.005


def test_a_layout_s_arrays_cannot_be_changed_even_by_resetting_their_flag(maps: dict[str, np.ndarray]) -> None:
    given = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    layout = dataclasses.replace(density_to_layout(maps["cuboid"]), floor_polygon=given)
    given[0, 0] = 5.0  # the caller's array is copied
    assert layout.floor_polygon[0, 0] == -1.0
    for name in ("floor_polygon", "primary_polygon", "ceiling_polygon", "secondary_cameras"):
        array = getattr(layout, name)
        with pytest.raises(ValueError):
            array[0, 0] = 0.0
        with pytest.raises(ValueError, match="WRITEABLE"):
            array.setflags(write=True)


@pytest.mark.parametrize("halves", ["floor", "floor and ceiling"])
def test_columns_that_meet_no_wall_are_left_out_of_the_room(maps: dict[str, np.ndarray], halves: str) -> None:
    """A few columns with no density at all (a dark doorway, glass) rendered to the horizon row,
    260 units away: two such floor columns gave a 958 m² room at IoU 0 on the floor fall-back. They
    are put on the chord between their neighbours, so the room is the one with every column."""
    whole = density_to_layout(maps["cuboid"], LayoutOptions(secondary=False))
    for columns in ([300], [300, 301], [100, 101, 102, 103], [50, 300, 600, 900]):
        logits = maps["cuboid"].copy()
        logits[H // 2 :, columns] = -12.0
        if halves != "floor":
            logits[: H // 2, columns] = -12.0
        layout = density_to_layout(logits, LayoutOptions(secondary=False))
        assert layout.plan_source == whole.plan_source == "ceiling"
        assert layout.plane_agreement == pytest.approx(whole.plane_agreement, abs=0.01)
        assert _canonical_iou(layout, CONVEX["cuboid"]) == pytest.approx(
            _canonical_iou(whole, CONVEX["cuboid"]), abs=0.005
        )
        assert layout.layout_height == pytest.approx(whole.layout_height, rel=1e-3)
