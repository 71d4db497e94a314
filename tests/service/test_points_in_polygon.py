"""``points_in_polygon`` (shapely's ``contains_xy``) against a direct ray-casting reference.

Convention: True strictly inside; a point exactly on an edge or a vertex is outside; a
self-crossing polygon is read by the even-odd rule; fewer than 3 vertices contain nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.geometry.polygon import points_in_polygon


def _ray_casting(x: float, y: float, polygon: np.ndarray) -> bool:
    """Crossing number of the ray from (x, y) towards +x, one edge at a time (even-odd rule)."""
    inside = False
    for i in range(len(polygon)):
        (x0, y0), (x1, y1) = polygon[i], polygon[(i + 1) % len(polygon)]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _star(rng: np.random.Generator, k: int) -> np.ndarray:
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
    radii = rng.uniform(0.5, 3.0, k)
    return np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)


POLYGONS = {
    "square": np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]),
    "l_shape_clockwise": np.array([[0.0, 0.0], [0.0, 3.0], [1.0, 3.0], [1.0, 1.0], [3.0, 1.0], [3.0, 0.0]]),
    "star_12": _star(np.random.default_rng(1), 12),
    "star_40": _star(np.random.default_rng(2), 40),
    "bow_tie": np.array([[-2.0, -2.0], [2.0, 2.0], [2.0, -2.0], [-2.0, 2.0]]),
    "random_self_crossing": np.random.default_rng(3).uniform(-3.0, 3.0, (9, 2)),
}


@pytest.mark.parametrize("name", sorted(POLYGONS))
def test_the_mask_on_random_points_is_the_ray_casting_one(name: str) -> None:
    polygon = POLYGONS[name]
    points = np.random.default_rng(len(name)).uniform(-4.0, 4.0, (1500, 2))
    expected = np.array([_ray_casting(x, y, polygon) for x, y in points])
    mask = points_in_polygon(points, polygon)
    assert mask.dtype == bool and mask.shape == (1500,)
    assert 0 < expected.sum() < len(points)  # both sides are exercised
    np.testing.assert_array_equal(mask, expected)


def test_the_leading_shape_is_kept() -> None:
    polygon = POLYGONS["star_12"]
    grid = np.random.default_rng(4).uniform(-4.0, 4.0, (6, 7, 2))
    mask = points_in_polygon(grid, polygon)
    assert mask.shape == (6, 7)
    np.testing.assert_array_equal(mask.ravel(), points_in_polygon(grid.reshape(-1, 2), polygon))
    single = points_in_polygon(np.zeros(2), POLYGONS["square"])
    assert single.shape == () and bool(single)


def test_points_on_an_edge_or_a_vertex_are_outside() -> None:
    square = POLYGONS["square"]
    on_edges = np.array([[0.0, -2.0], [2.0, 0.5], [-1.0, 2.0], [-2.0, 1.5]])
    assert not points_in_polygon(on_edges, square).any()
    assert not points_in_polygon(square, square).any()  # the vertices themselves
    just_inside = on_edges * (1.0 - 1e-9)
    assert points_in_polygon(just_inside, square).all()


def test_a_degenerate_polygon_contains_nothing() -> None:
    points = np.random.default_rng(5).uniform(-1.0, 1.0, (20, 2))
    assert not points_in_polygon(points, np.array([[0.0, 0.0], [1.0, 1.0]])).any()
    assert points_in_polygon(points, np.zeros((0, 2))).shape == (20,)
