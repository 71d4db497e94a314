"""Polygon primitives against hand computation and a polygon library."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry.polygon import star_polygon_iou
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
