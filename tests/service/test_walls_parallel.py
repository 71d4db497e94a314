"""``regularize_walls``: a wall continued across a gap has no corner on its line; a Manhattan room's
walls are parallel even where the boundary leans; the demo panoramas' wall polygons."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.geometry.wall_lines import MAX_EXTENSION
from seg2reg.service.core.geometry.wall_runs import SNAP_ANGLE_DEG
from seg2reg.service.core.geometry.walls import MANHATTAN_ROOM_FRACTION, MIN_RUN, WallPolygon, regularize_walls
from tests.service.test_walls import ATLANTA, RECTANGLE, assert_same_corners, dense_ring


def _turns_deg(corners: np.ndarray) -> np.ndarray:
    """(K,) absolute turn at each corner, degrees."""
    incoming, outgoing = corners - np.roll(corners, 1, axis=0), np.roll(corners, -1, axis=0) - corners
    cross = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    return np.rad2deg(np.abs(np.arctan2(cross, np.einsum("ij,ij->i", incoming, outgoing))))


def _off_axis_deg(fitted: WallPolygon) -> np.ndarray:
    """(K,) each wall's angle from the nearest axis of the fitted frame, degrees."""
    vectors = np.roll(fitted.corners, -1, axis=0) - fitted.corners
    deviation = np.rad2deg(np.arctan2(vectors[:, 1], vectors[:, 0]) - fitted.dominant_angle_rad) % 90.0
    return np.minimum(deviation, 90.0 - deviation)


def _toothed_rectangle(start: float, stop: float, seed: int = 0) -> np.ndarray:
    """``RECTANGLE``'s dense ring with its bottom wall (y = −1.5) between x = start and stop made of
    0.12 × 0.12 teeth: runs shorter than ``MIN_RUN``, dropped, so the wall's run stops at ``start``."""
    ring = dense_ring(RECTANGLE, seed=seed)
    bottom = np.flatnonzero((np.abs(ring[:, 1] + 1.5) < 0.05) & (ring[:, 0] > start) & (ring[:, 0] < stop))
    ring[bottom, 1] = -1.5 + 0.12 * (np.floor((ring[bottom, 0] - start) / 0.12) % 2)
    return ring


def test_a_wall_continued_across_a_gap_meets_the_next_at_their_crossing() -> None:
    # The bottom run ends 2.5 before the corner (x = 3), so the corner is 1.25 from where the runs
    # meet, farther than MAX_EXTENSION; the connector would lie along the bottom wall.
    assert 0.12 * np.sqrt(2) < MIN_RUN and (3.0 - 0.5) / 2 > MAX_EXTENSION
    fitted = regularize_walls(_toothed_rectangle(0.5, 3.0))
    assert_same_corners(fitted, RECTANGLE, tolerance=0.06)
    assert fitted.manhattan
    assert _turns_deg(fitted.corners).min() == pytest.approx(90.0, abs=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_no_corner_of_a_toothed_wall_is_straight(seed: int) -> None:
    fitted = regularize_walls(_toothed_rectangle(-1.0 + 0.3 * seed, 3.0, seed=seed))
    assert _turns_deg(fitted.corners).min() > 45.0


def test_a_leaning_wall_of_a_manhattan_room_is_made_parallel() -> None:
    # The right wall leans 5° (0.35 at its top, more than a tolerance): a rectangular room whose
    # boundary a network drew slightly skewed. Every wall is within SNAP_ANGLE_DEG of the axes.
    leaning = RECTANGLE.copy()
    leaning[2, 0] += 4.0 * np.tan(np.deg2rad(5.0))
    assert 5.0 < SNAP_ANGLE_DEG
    fitted = regularize_walls(dense_ring(leaning, seed=7))
    assert len(fitted.corners) == 4 and fitted.manhattan
    np.testing.assert_allclose(_off_axis_deg(fitted), 0.0, atol=1e-6)
    # The snapped wall goes through the leaning run's middle: x = 3 + 0.35 / 2.
    right = fitted.corners[np.argmax(fitted.corners[:, 0])]
    assert right[0] == pytest.approx(3.0 + 2.0 * np.tan(np.deg2rad(5.0)), abs=0.03)


def test_a_leaning_wall_is_kept_where_the_room_is_not_manhattan() -> None:
    # ATLANTA's 45° wall is 15 % of its length: below MANHATTAN_ROOM_FRACTION, so a wall leaning
    # 4.6° (0.4 over 5) keeps its direction, as before.
    leaning = ATLANTA.copy()
    leaning[4, 0] -= 0.4
    lengths = np.hypot(*(np.roll(leaning, -1, axis=0) - leaning).T)
    assert lengths[2] / lengths.sum() > 1.0 - MANHATTAN_ROOM_FRACTION
    fitted = regularize_walls(dense_ring(leaning, seed=8))
    assert_same_corners(fitted, leaning, tolerance=0.06)
    assert sorted(_off_axis_deg(fitted))[-2] == pytest.approx(np.rad2deg(np.arctan2(0.4, 5.0)), abs=0.7)


def test_the_demo_panoramas_walls_have_no_straight_corner(demo_layouts: dict) -> None:
    for name, layout in demo_layouts.items():
        assert _turns_deg(np.asarray(layout.floor_polygon)).min() > 1.0, name  # dulanet_fig_004 had 0.06°


def test_the_rectangular_demo_room_has_parallel_walls(demo_layouts: dict) -> None:
    corners = np.asarray(demo_layouts["layoutnet_demo_aligned"].floor_polygon)
    vectors = np.roll(corners, -1, axis=0) - corners
    lengths = np.hypot(*vectors.T)
    angles = np.rad2deg(np.arctan2(vectors[:, 1], vectors[:, 0]))
    long_walls = angles[lengths > 2.0]
    assert len(long_walls) == 4
    folded = (long_walls - long_walls[0]) % 90.0
    np.testing.assert_allclose(np.minimum(folded, 90.0 - folded), 0.0, atol=1e-6)
