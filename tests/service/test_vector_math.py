"""The ray marcher's float32 angles and softplus against float64 NumPy (seg2reg.service.core.geometry.vector_math),
and the rasterised opening of the secondary-camera region against its exact geometry."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry import vector_math
from seg2reg.service.core.geometry.secondary import _OpenedCore

RNG = np.random.default_rng(2024)


def test_azimuth_is_atan2_of_x_over_y_in_its_half_open_range() -> None:
    x, y = (RNG.normal(0, 4, (64, 300)).astype(np.float32) for _ in range(2))
    u = vector_math.azimuth(x, y)
    assert u.shape == x.shape and u.dtype == np.float32
    assert np.abs(u - np.arctan2(x.astype(np.float64), y.astype(np.float64))).max() < 2e-4
    assert u.min() >= -np.pi and u.max() < np.pi
    # The geometry module's axes: +y is u = 0, +x is u = π/2, −y is the seam.
    axes = vector_math.azimuth(np.array([[0, 1, 0, -1]], np.float32), np.array([[1, 0, -1, 0]], np.float32))
    np.testing.assert_allclose(np.abs(axes[0]), [0, np.pi / 2, np.pi, np.pi / 2], atol=2e-4)


@pytest.mark.parametrize("plane_z", [1.6, -1.0])
def test_elevation_is_atan2_of_the_plane_height_over_the_distance(plane_z: float) -> None:
    radius = np.abs(RNG.normal(0, 5, (32, 200))).astype(np.float32)
    v = vector_math.elevation(radius, plane_z)
    assert np.abs(v - np.arctan2(plane_z, radius.astype(np.float64))).max() < 2e-4
    assert np.all(np.sign(v) == np.sign(plane_z))
    # At distance |z| the point is 45° below (floor) or above (ceiling) the horizon.
    np.testing.assert_allclose(
        vector_math.elevation(np.float32([[abs(plane_z)]]), plane_z), np.sign(plane_z) * np.pi / 4, atol=2e-4
    )


@pytest.mark.parametrize("spacing", [0.001, 0.03, 0.2, 0.7])
def test_angle_steps_are_differences_of_arctan_to_float32_rounding(spacing: float) -> None:
    start = RNG.uniform(-3, 3, (1, 500))
    tangents = (start + spacing * np.arange(33)[:, None]).astype(np.float32)
    steps = vector_math.angle_steps(tangents)
    exact = np.diff(np.arctan(tangents.astype(np.float64)), axis=0)
    assert steps is not None and steps.shape == (32, 500)
    assert np.max(np.abs(steps - exact) / exact) < 5e-7


def test_angle_steps_decline_steps_over_a_quarter_turn() -> None:
    # arctan(2) − arctan(−2) = 2.21 rad: beyond the difference formula's branch.
    assert vector_math.angle_steps(np.float32([[-2.0], [2.0]])) is None
    assert vector_math.angle_steps(np.float32([[0.0], [1.0]])) is not None  # exactly π/4


def test_softplus_matches_log_one_plus_exp_and_keeps_the_shape() -> None:
    for shape in [(1000,), (7, 300)]:
        x = RNG.normal(0, 12, shape).astype(np.float32)
        result = vector_math.softplus_in_place(x.copy())
        assert result.shape == shape
        assert np.abs(result - np.logaddexp(0.0, x.astype(np.float64))).max() < 1e-6
    assert vector_math.softplus_in_place(np.float32([0.0]))[0] == pytest.approx(np.log(2.0), abs=1e-7)


def test_raster_opening_of_a_square_rounds_its_corners() -> None:
    # Opening a 4 × 4 square by a disc of 0.5 rounds each corner about a centre 0.5 inside it:
    # area 16 − (4 − π)·0.5² = 15.785, within half a cell (0.5 / 16) along the perimeter.
    square = shapely.Polygon([(-2, -2), (2, -2), (2, 2), (-2, 2)])
    core = _OpenedCore.of(square, 0.5)
    assert core is not None
    assert core.mask.sum() * core.cell**2 == pytest.approx(16 - (4 - np.pi) * 0.25, abs=16 * 0.5 * core.cell)
    # (1.8, 1.8) is 0.42 from the rounding centre (1.5, 1.5), (1.95, 1.95) is 0.64 from it.
    assert core.contains(np.array([[1.8, 1.8], [0.0, 0.0], [1.95, 1.95], [2.5, 0.0]])).tolist() == [
        True,
        True,
        False,
        False,
    ]
