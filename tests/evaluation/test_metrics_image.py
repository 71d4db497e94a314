"""Corner error and pixel error (``seg2reg.service.core.metrics_image``) on layouts computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry.layout_maps import CEILING, FLOOR, WALL
from seg2reg.service.core.metrics_image import IMAGE_HEIGHT, IMAGE_WIDTH, image_errors_pct

SQUARE = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
HEIGHT = 2.8
"""Floor-to-ceiling, canonical units: the ceiling is 1.2 above the camera, the floor 1.6 below."""


def _pixel(x: float, y: float, plane_z: float) -> tuple[float, float]:
    """(row, column) of a floor-plan point on the plane z = plane_z, from the formulas of
    ``equirect`` written out: u = atan2(x, y), v = atan2(z, r), pixel centres at +0.5."""
    u, v = math.atan2(x, y), math.atan2(plane_z, math.hypot(x, y))
    column = (u / (2 * math.pi) + 0.5) * IMAGE_WIDTH - 0.5
    row = (v / math.pi + 0.5) * IMAGE_HEIGHT - 0.5
    return row, column


def test_identical_layouts_have_no_error() -> None:
    assert image_errors_pct(SQUARE, HEIGHT, SQUARE, HEIGHT).corner_error_pct == 0.0
    assert image_errors_pct(SQUARE, HEIGHT, SQUARE, HEIGHT).pixel_error_pct == 0.0
    # Corner order, orientation and collinear extra vertices do not matter.
    dense = np.vstack([SQUARE[::-1], [[-2.0, 0.0]]])
    assert image_errors_pct(dense, HEIGHT, SQUARE, HEIGHT).corner_error_pct == pytest.approx(0.0, abs=1e-12)


def test_corner_error_of_one_moved_corner_by_hand() -> None:
    moved = SQUARE.copy()
    moved[2] = [2.5, 2.0]
    distance = 0.0
    for plane_z in (1.6 - HEIGHT, 1.6):
        (row_true, col_true), (row_pred, col_pred) = _pixel(2.0, 2.0, plane_z), _pixel(2.5, 2.0, plane_z)
        distance += math.hypot(row_true - row_pred, col_true - col_pred)
    # Eight true corner points (4 corners × ceiling and floor); seven are matched exactly.
    expected = 100.0 * distance / 8 / math.hypot(IMAGE_HEIGHT, IMAGE_WIDTH)
    assert image_errors_pct(moved, HEIGHT, SQUARE, HEIGHT).corner_error_pct == pytest.approx(expected, rel=1e-9)
    assert expected > 0.1


def test_corner_error_measures_across_the_seam() -> None:
    # Corners just left and right of the camera's back (u = ±π): columns 0.5 and W − 1.5 apart.
    true = np.array([[0.05, -3.0], [2.0, -2.5], [2.0, 2.0], [-2.0, 2.0], [-2.0, -2.5]])
    pred = true.copy()
    pred[0] = [-0.05, -3.0]
    shift = 2 * IMAGE_WIDTH * math.atan2(0.05, 3.0) / (2 * math.pi)  # columns between the two
    error = image_errors_pct(pred, HEIGHT, true, HEIGHT).corner_error_pct
    assert error == pytest.approx(100.0 * 2 * shift / 10 / math.hypot(IMAGE_HEIGHT, IMAGE_WIDTH), rel=1e-6)


def _labels_by_projection(polygon: np.ndarray, layout_height: float, height: int, width: int) -> np.ndarray:
    """Surface labels by a second method: a pixel above the horizon sees the ceiling where its ray
    meets the ceiling plane inside the (convex) room, else a wall; below likewise with the floor."""
    rows, columns = np.mgrid[0:height, 0:width] + 0.5
    u = (columns / width - 0.5) * 2 * np.pi
    v = (rows / height - 0.5) * np.pi
    plane_z = np.where(v < 0, 1.6 - layout_height, 1.6)
    r = plane_z / np.tan(v)
    inside = shapely.contains_xy(shapely.Polygon(polygon), r * np.sin(u), r * np.cos(u))
    return np.where(inside, np.where(v < 0, CEILING, FLOOR), WALL)


def test_pixel_error_matches_a_second_method() -> None:
    height, width = 128, 256
    pred = np.array([[-1.5, -2.5], [2.5, -2.5], [2.5, 1.5], [-1.5, 1.5]])
    pred_height = 3.1
    method_two = np.mean(
        _labels_by_projection(pred, pred_height, height, width) != _labels_by_projection(SQUARE, HEIGHT, height, width)
    )
    pe = image_errors_pct(pred, pred_height, SQUARE, HEIGHT, height, width).pixel_error_pct
    assert pe == pytest.approx(100.0 * method_two, abs=100.0 / (height * width) * 4)
    assert pe > 1.0


def test_pixel_error_of_a_taller_room_is_the_ceiling_band() -> None:
    # Same walls, ceiling 0.4 higher: only pixels between the two ceiling lines change class.
    pe = image_errors_pct(SQUARE, HEIGHT + 0.4, SQUARE, HEIGHT).pixel_error_pct
    band = _labels_by_projection(SQUARE, HEIGHT + 0.4, 256, 512) != _labels_by_projection(SQUARE, HEIGHT, 256, 512)
    assert not band[128:].any()
    assert pe == pytest.approx(100.0 * band.mean(), abs=0.05)
