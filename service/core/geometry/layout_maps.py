"""Exact per-pixel maps of a known layout: boundaries, surface labels, exterior masks.

A layout is a floor polygon (K, 2) in canonical units (camera at the origin, floor at
z = +1.6) and a floor-to-ceiling height ``layout_height`` in the same units, so the
ceiling is the plane z = 1.6 − layout_height. Conventions: ``equirect``.

These are the ground truths of seg2reg: the density target of training (``exterior_mask``),
the oracle logit maps of the engine tests, the label images of LayoutWarp tests, and the
boundaries drawn on panoramas.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import points_in_polygon, ray_polygon_intersection

CEILING, WALL, FLOOR = 0, 1, 2
"""Surface label values of ``surface_labels``."""


def column_wall_distances(polygon: ArrayLike, width: int) -> NDArray[np.float64]:
    """Horizontal distance from the camera to the first wall seen by each image column.

    Returns:
        (W,) float64, canonical units (``inf`` where a column sees no wall).
    """
    u = equirect.col_to_u(np.arange(width), width)
    distance, _ = ray_polygon_intersection(equirect.u_to_direction(u), polygon)
    return distance


def boundary_rows(
    polygon: ArrayLike, layout_height: float, height: int, width: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Fractional image rows of the ceiling–wall and floor–wall boundaries per column.

    Returns:
        (ceiling_rows (W,), floor_rows (W,)) float64, fractional row indices.
    """
    r = column_wall_distances(polygon, width)
    floor_v = equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT)
    ceiling_v = equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT - layout_height)
    return equirect.v_to_row(ceiling_v, height), equirect.v_to_row(floor_v, height)


def surface_labels(polygon: ArrayLike, layout_height: float, height: int, width: int) -> NDArray[np.uint8]:
    """Which surface each pixel centre sees: ``CEILING``, ``WALL`` or ``FLOOR``.

    Returns:
        (H, W) uint8.
    """
    ceiling_rows, floor_rows = boundary_rows(polygon, layout_height, height, width)
    rows = np.arange(height, dtype=np.float64)[:, None]
    labels = np.full((height, width), WALL, dtype=np.uint8)
    labels[rows < ceiling_rows[None, :]] = CEILING
    labels[rows > floor_rows[None, :]] = FLOOR
    return labels


def pixel_plane_points(layout_height: float, height: int, width: int) -> NDArray[np.float64]:
    """Floor-plan points of every pixel centre: lower half on the floor, upper on the ceiling.

    Returns:
        (H, W, 2) float64 canonical units.
    """
    u, v = equirect.pixel_to_uv(np.arange(height)[:, None], np.arange(width)[None, :], height, width)
    upper = np.arange(height)[:, None] < height // 2
    plane_z = np.where(upper, equirect.CANONICAL_CAMERA_HEIGHT - layout_height, equirect.CANONICAL_CAMERA_HEIGHT)
    r = plane_z / np.tan(v)
    return equirect.u_to_direction(u) * r[..., None]


def exterior_mask(polygon: ArrayLike, layout_height: float, height: int, width: int) -> NDArray[np.bool_]:
    """True where a pixel's projection (upper half → ceiling, lower half → floor) is outside.

    This is the segmentation target of Seg2Reg's density map (paper §3.1).

    Returns:
        (H, W) bool.
    """
    return ~points_in_polygon(pixel_plane_points(layout_height, height, width), polygon)


def density_logits_from_layout(
    polygon: ArrayLike, layout_height: float, height: int, width: int, magnitude: float = 12.0
) -> NDArray[np.float32]:
    """Ideal density logit map of a layout: +magnitude outside, −magnitude inside.

    Returns:
        (H, W) float32.
    """
    outside = exterior_mask(polygon, layout_height, height, width)
    return np.where(outside, magnitude, -magnitude).astype(np.float32)
