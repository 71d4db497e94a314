"""``regularize_walls`` on dense, noisy renderings of rooms whose walls are known exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely

from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.geometry.polygon import edge_lengths, signed_area
from seg2reg.service.core.geometry.walls import (
    MIN_RUN,
    SPIKE_AREA_FRACTION,
    WallPolygon,
    dominant_angle,
    regularize_walls,
)

RECTANGLE = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]])
"""5 × 4, the camera at the origin; walls 5, 4, 5, 4 counter-clockwise from (−2, −1.5)."""

L_ROOM = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.0], [4.0, 1.0], [4.0, 3.5], [-1.5, 3.5]])
"""An L: walls 3, 2.5, 2.5, 2.5, 5.5, 5 counter-clockwise from (−1.5, −1.5)."""

ATLANTA = np.array([[-2.0, -2.0], [3.0, -2.0], [3.0, 1.0], [1.0, 3.0], [-2.0, 3.0]])
"""A rectangle with one corner cut by a 45° wall of length 2√2."""

CORNER_TOLERANCE = 0.04
"""Corners of a 1 cm-noise rendering land within this of the truth (canonical units)."""


def dense_ring(
    corners: np.ndarray, step: float = 0.03, noise: float = 0.008, seed: int = 0, spikes: tuple = ()
) -> np.ndarray:
    """The polygon sampled every ``step`` along its walls, each vertex moved by N(0, noise²).

    ``spikes``: (edge, start, width, depth) doorway spikes: on edge ``edge`` at arc length
    ``start`` the boundary leaves the wall outward for ``width`` at ``depth``.
    """
    rng = np.random.default_rng(seed)
    pieces = []
    for index, (a, b) in enumerate(zip(corners, np.roll(corners, -1, axis=0))):
        length = float(np.hypot(*(b - a)))
        along, outward = (b - a) / length, np.array([(b - a)[1], -(b - a)[0]]) / length
        t = np.arange(0.0, length, step)
        offset = np.zeros_like(t)
        for edge, start, width, depth in spikes:
            if edge == index:
                offset[(t >= start) & (t <= start + width)] = depth
        pieces.append(a + t[:, None] * along + offset[:, None] * outward)
    ring = np.vstack(pieces)
    return ring + rng.normal(0.0, noise, ring.shape)


def assert_same_corners(fitted: WallPolygon, truth: np.ndarray, tolerance: float = CORNER_TOLERANCE) -> None:
    """Same corner count, each true corner within ``tolerance`` of a fitted one, same cyclic order."""
    assert len(fitted.corners) == len(truth)
    distance = np.hypot(*(fitted.corners[None, :, :] - truth[:, None, :]).transpose(2, 0, 1))
    nearest = distance.argmin(axis=1)
    assert distance.min(axis=1).max() < tolerance
    shift = nearest[0]
    np.testing.assert_array_equal(nearest, (shift + np.arange(len(truth))) % len(truth))


def test_noisy_rectangle_with_doorway_spikes_gives_its_four_walls() -> None:
    # A 0.9-wide doorway seen 0.5 deep (2.2 % of the area) and a 0.3-wide one 1 m deep (1.5 %).
    spikes = ((0, 1.0, 0.9, 0.5), (2, 2.0, 0.3, 1.0))
    ring = dense_ring(RECTANGLE, spikes=spikes)
    assert 0.9 * 0.5 / 20.0 < SPIKE_AREA_FRACTION
    fitted = regularize_walls(ring)
    assert_same_corners(fitted, RECTANGLE)
    assert not fitted.fallback and fitted.manhattan
    start = int(np.argmin(np.hypot(*(fitted.corners - RECTANGLE[0]).T)))
    np.testing.assert_allclose(np.roll(fitted.wall_lengths, -start), [5.0, 4.0, 5.0, 4.0], atol=0.03)
    assert min(abs(fitted.dominant_angle_rad), abs(fitted.dominant_angle_rad - np.pi / 2)) < np.deg2rad(0.5)


def test_noisy_l_room_gives_six_corners_and_its_wall_lengths() -> None:
    fitted = regularize_walls(dense_ring(L_ROOM, seed=1, spikes=((4, 1.0, 0.9, 0.3),)))
    assert_same_corners(fitted, L_ROOM)
    start = int(np.argmin(np.hypot(*(fitted.corners - L_ROOM[0]).T)))
    np.testing.assert_allclose(np.roll(fitted.wall_lengths, -start), [3.0, 2.5, 2.5, 2.5, 5.5, 5.0], atol=0.03)
    np.testing.assert_allclose(fitted.wall_lengths, edge_lengths(fitted.corners))


def test_clockwise_input_gives_a_valid_counter_clockwise_polygon() -> None:
    fitted = regularize_walls(dense_ring(L_ROOM, seed=2)[::-1])
    assert signed_area(fitted.corners) > 0 and shapely.Polygon(fitted.corners).is_valid
    assert_same_corners(fitted, L_ROOM)


@pytest.mark.parametrize("degrees", [25.0, 62.0])
def test_rotated_room_recovers_the_dominant_angle(degrees: float) -> None:
    angle = np.deg2rad(degrees)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    truth = L_ROOM @ rotation.T
    fitted = regularize_walls(dense_ring(truth, seed=3))
    assert fitted.dominant_angle_rad == pytest.approx(angle % (np.pi / 2), abs=np.deg2rad(0.5))
    assert fitted.manhattan
    assert_same_corners(fitted, truth)


def test_a_45_degree_wall_is_kept_beside_manhattan_walls() -> None:
    fitted = regularize_walls(dense_ring(ATLANTA, seed=4))
    assert_same_corners(fitted, ATLANTA)
    assert not fitted.manhattan
    vectors = np.roll(fitted.corners, -1, axis=0) - fitted.corners
    deviation = np.rad2deg(np.arctan2(vectors[:, 1], vectors[:, 0]) - fitted.dominant_angle_rad) % 90.0
    off_axis = np.minimum(deviation, 90.0 - deviation)
    # Four walls snapped exactly onto the axes, the cut wall 45° from them.
    assert np.sort(off_axis)[:4] == pytest.approx(np.zeros(4), abs=1e-6)
    assert np.sort(off_axis)[4] == pytest.approx(45.0, abs=1.5)
    assert np.sort(fitted.wall_lengths)[0] == pytest.approx(2 * np.sqrt(2), abs=0.05)


def test_a_missing_step_between_parallel_walls_gets_a_perpendicular_wall() -> None:
    # The step (0.2 long, 1.6 from the camera) is shorter than a run, so its run is dropped and
    # the wall re-inserted between the parallel walls.
    stepped = np.array([[-2.0, -1.2], [3.0, -1.2], [3.0, 1.5], [0.5, 1.5], [0.5, 1.7], [-2.0, 1.7]])
    assert 0.2 < MIN_RUN
    fitted = regularize_walls(dense_ring(stepped, seed=5, noise=0.004))
    assert_same_corners(fitted, stepped)
    assert fitted.manhattan and np.sort(fitted.wall_lengths)[0] == pytest.approx(0.2, abs=0.03)


def test_a_room_smaller_than_the_tolerance_falls_back_to_douglas_peucker() -> None:
    tiny = dense_ring(RECTANGLE * 0.02, step=0.002, noise=0.0)
    fitted = regularize_walls(tiny)
    assert fitted.fallback and not fitted.manhattan
    assert shapely.Polygon(fitted.corners).is_valid and signed_area(fitted.corners) > 0
    np.testing.assert_allclose(fitted.wall_lengths, edge_lengths(fitted.corners))


def test_a_circle_is_not_a_failure_but_never_manhattan() -> None:
    angles = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    fitted = regularize_walls(np.column_stack([3 * np.cos(angles), 3 * np.sin(angles)]))
    assert shapely.Polygon(fitted.corners).is_valid and signed_area(fitted.corners) > 0
    assert shapely.Polygon(fitted.corners).area == pytest.approx(np.pi * 9, rel=0.05)
    assert not fitted.manhattan


def test_malformed_or_empty_polygons_raise() -> None:
    with pytest.raises(ValueError):
        regularize_walls(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        regularize_walls(np.full((4, 2), np.nan))
    with pytest.raises(ValueError):
        regularize_walls(RECTANGLE, tolerance=0.0)
    with pytest.raises(NoValidLayoutError):
        regularize_walls(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))


def test_result_is_immutable() -> None:
    fitted = regularize_walls(dense_ring(RECTANGLE))
    with pytest.raises(dataclasses.FrozenInstanceError):
        fitted.manhattan = False  # type: ignore[misc]
    with pytest.raises(ValueError):
        fitted.corners[0, 0] = 0.0
    assert fitted.corners.dtype == np.float64 and fitted.wall_lengths.shape == (4,)


def test_dominant_angle_is_robust_to_a_minority_of_other_directions() -> None:
    angles = np.deg2rad([10.0, 100.0, -80.0, 190.0, 55.0, 33.0])
    weights = np.array([4.0, 3.0, 4.0, 3.0, 1.0, 1.0])
    alpha, aligned = dominant_angle(angles, weights)
    assert alpha == pytest.approx(np.deg2rad(10.0), abs=1e-9)
    assert aligned == pytest.approx(14.0 / 16.0)


def test_random_noisy_rooms_always_give_a_simple_counter_clockwise_polygon() -> None:
    rng = np.random.default_rng(11)
    for _ in range(40):
        # Star-shaped rooms around the camera with radial noise: spikes, notches, jagged walls.
        angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(8, 300)))
        radius = rng.uniform(1.0, 5.0) * (1 + rng.normal(0, rng.uniform(0.0, 0.2), len(angles)))
        ring = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
        if not shapely.Polygon(ring).is_valid:
            continue
        fitted = regularize_walls(ring)
        assert len(fitted.corners) >= 3 and np.isfinite(fitted.corners).all()
        assert shapely.Polygon(fitted.corners).is_valid and signed_area(fitted.corners) > 0
        np.testing.assert_allclose(fitted.wall_lengths, edge_lengths(fitted.corners))


def test_lines_carried_over_by_take_and_join_equal_lines_fitted_afresh() -> None:
    """``Runs.take`` and the join of two walls carry the per-wall lines over instead of fitting them
    again: they must equal a fresh fit of the walls they keep (a line that depended on another
    wall would differ)."""
    from seg2reg.service.core.geometry import wall_lines
    from seg2reg.service.core.geometry import walls as w
    from seg2reg.service.core.geometry.wall_runs import Runs, runs_between, split_breaks

    ring = dense_ring(L_ROOM, seed=3, spikes=((4, 1.0, 0.9, 0.4),))
    runs = runs_between(ring, split_breaks(ring, w.DEFAULT_TOLERANCE))
    frame = wall_lines.WallFrame(0.0, True, w.DEFAULT_TOLERANCE)
    wall_lines.wall_lines(runs, frame)
    kept, joined = runs.take(np.array([0, 2, 3, 5])), w._join(runs, 1, 4, keep_between=False)
    for carried in (kept, joined):
        fresh = wall_lines._fit_lines(Runs(*carried.arrays()), frame)
        assert len(carried) < len(runs)
        for a, b in zip(carried.memo[frame], fresh):
            np.testing.assert_array_equal(a, b)


def test_corners_without_a_wall_and_batched_collinearity_equal_their_direct_computation() -> None:
    """The excursion search takes the corners of the walls less one wall from the walls' own corners
    and tests every spike width in one batch: both must equal computing each case afresh (the same
    arithmetic per corner, so exactly)."""
    from seg2reg.service.core.geometry import wall_lines
    from seg2reg.service.core.geometry import walls as w
    from seg2reg.service.core.geometry.wall_runs import runs_between, split_breaks

    ring = dense_ring(L_ROOM, seed=5, spikes=((4, 1.0, 0.9, 0.4), (1, 0.5, 0.6, 0.3)))
    runs = runs_between(ring, split_breaks(ring, w.DEFAULT_TOLERANCE))
    frame = wall_lines.WallFrame(0.0, True, w.DEFAULT_TOLERANCE)
    removed = np.arange(len(runs))
    for wall, corners in zip(removed, wall_lines.corners_without(runs, frame, removed)):
        expected = wall_lines.wall_corners(runs.take(np.delete(np.arange(len(runs)), wall)), frame)[0]
        np.testing.assert_array_equal(corners, expected)
    shifts = np.array([1, 2, 3, 4])
    batched = w._collinear_shifts(runs, frame, shifts)
    for shift, row in zip(shifts, batched):
        np.testing.assert_array_equal(row, w._collinear(runs.take(np.arange(len(runs))), frame, int(shift)))
