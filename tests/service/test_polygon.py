"""Polygon primitives against hand computation and a polygon library."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry.polygon import fill_star_gaps, star_polygon_iou
from seg2reg.service.core.geometry.raymarch import ray_directions


def test_star_polygon_iou_of_nested_regular_polygons_is_the_squared_ratio() -> None:
    directions = ray_directions(12)
    assert star_polygon_iou(directions, np.full(12, 1.0), np.full(12, 2.0)) == pytest.approx(0.25, abs=1e-15)


def test_star_polygon_iou_of_two_crossing_squares_by_hand() -> None:
    """Rays at 45°, 135°, …: radii 1, 2, 1, 2 against 2, 1, 2, 1 are two rhombi whose edges cross.

    Each wedge (a right angle) holds triangles of area ½·1·2 = 1 for both, and their edges cross at
    X with p/1 + q/2 = 1 = p/2 + q/1, p = q = 2/3: the intersection is ½(1·q + p·1) = 2/3 per
    wedge, so IoU = (8/3) / (8 − 8/3) = 1/2.
    """
    directions = ray_directions(4)
    a, b = np.array([1.0, 2.0, 1.0, 2.0]), np.array([2.0, 1.0, 2.0, 1.0])
    assert star_polygon_iou(directions, a, b) == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("n_rays", [5, 64, 1024])
def test_star_polygon_iou_matches_shapely(n_rays: int) -> None:
    rng = np.random.default_rng(n_rays)
    directions = ray_directions(n_rays)
    for _ in range(10):
        a, b = rng.uniform(0.3, 4.0, n_rays), rng.uniform(0.3, 4.0, n_rays)
        shape_a, shape_b = shapely.Polygon(directions * a[:, None]), shapely.Polygon(directions * b[:, None])
        expected = shape_a.intersection(shape_b).area / shape_a.union(shape_b).area
        assert star_polygon_iou(directions, a, b) == pytest.approx(expected, abs=1e-12)


def _square_radii(directions: np.ndarray, half_side: float) -> np.ndarray:
    """Distance from the centre to a square's boundary along each direction, by hand."""
    return half_side / np.max(np.abs(directions), axis=1)


def test_missing_rays_of_a_square_land_on_its_walls() -> None:
    """Gaps within one wall are put back on that wall exactly; a gap across a corner on the chord
    between its ends, inside the square by the corner's triangle."""
    directions = ray_directions(512)
    square = _square_radii(directions, 2.0)
    within = np.zeros(512, bool)
    within[[3, 4, 5, 200, 300]] = True
    filled = fill_star_gaps(directions, np.where(within, 260.0, square), within)
    np.testing.assert_allclose(filled, square, rtol=1e-12)
    corner = (np.arange(512) >= 56) & (np.arange(512) < 72)  # columns 56-71 lie about the corner at 45°
    filled = fill_star_gaps(directions, np.where(corner, 260.0, square), corner)
    np.testing.assert_array_equal(filled[~corner], square[~corner])
    chord_start, chord_end = directions[55] * square[55], directions[72] * square[72]
    on_chord = filled[corner, None] * directions[corner] - chord_start
    cross = on_chord[:, 0] * (chord_end - chord_start)[1] - on_chord[:, 1] * (chord_end - chord_start)[0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    assert np.all(filled[corner] < square[corner] + 1e-12) and filled[corner].min() < square[corner].min()


def test_a_gap_of_half_a_turn_or_none_keeps_the_radii() -> None:
    directions = ray_directions(64)
    radii = _square_radii(directions, 1.0)
    half = np.arange(64) < 33
    np.testing.assert_array_equal(fill_star_gaps(directions, np.where(half, 9.0, radii), half)[half], 9.0)
    np.testing.assert_array_equal(fill_star_gaps(directions, radii, np.zeros(64, bool)), radii)
    np.testing.assert_array_equal(fill_star_gaps(directions, radii, np.ones(64, bool)), radii)
