"""Per-column layout boundaries: what the column decoders (HorizonNet, LED²-Net) predict and are trained on.

A column decoder (``seg2reg.service.core.decoders``) describes a room by one value per image column:
its *horizon depth* r, the horizontal distance from the camera to the first wall the column
sees (canonical units, the floor at z = +1.6: ``equirect``), and one layout height h (the
ceiling is the plane z = 1.6 − h); or, equivalently, by the latitudes of the column's
ceiling–wall and floor–wall boundaries (radians, positive downward)::

    floor boundary    v_f = atan2(1.6, r)          (> 0: below the horizon)
    ceiling boundary  v_c = atan2(1.6 − h, r)      (< 0 when h > 1.6)

The *layout depth* of LED²-Net (Wang et al., CVPR 2021) is the distance along the ray of
elevation v in that column to the first surface of the room it meets (wall, floor or ceiling)::

    d(v) = min(r / cos v,  1.6 / sin v  if v > 0,  (h − 1.6) / (−sin v)  if v < 0)

``boundary_latitudes`` and ``column_layout_depth`` have torch twins of the same name in
``seg2reg.model.render`` (parity: ``tests/model/test_decoders.py``).

The corner target of HorizonNet (Sun et al., CVPR 2019) marks the columns of the corners the
camera sees: 0.96^d at d columns of a 1024-wide panorama from the nearest one (its
``dataset.py``; occluded corners are left out there too).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection

HORIZONNET_CORNER_DECAY = 0.96
"""Per-column decay of HorizonNet's corner target, at ``HORIZONNET_WIDTH`` columns."""

HORIZONNET_WIDTH = 1024
"""The panorama width HorizonNet's decay is defined at; other widths scale the distance to it."""

_VISIBLE_TOLERANCE = 1e-9
"""Relative slack of the visibility test of a corner (a ray toward it meets it first)."""

_STRAIGHT_SINE = 1e-6
"""A vertex whose walls turn by less than this (sine of the angle) is no corner."""


def boundary_latitudes(horizon_depth: ArrayLike, layout_height: ArrayLike) -> tuple[NDArray, NDArray]:
    """Ceiling and floor boundary latitudes of columns with horizon depth r in a room of height h.

    Args:
        horizon_depth: (..., W) r > 0, canonical units (``inf`` gives the horizon, v = 0).
        layout_height: (...) or scalar h, canonical units (broadcast against r without its W axis).

    Returns:
        (ceiling_v, floor_v), each (..., W) float64 radians: v_c = atan2(1.6 − h, r), v_f = atan2(1.6, r).
    """
    r = np.asarray(horizon_depth, dtype=np.float64)
    h = np.asarray(layout_height, dtype=np.float64)[..., None]
    floor_v = np.arctan2(np.full_like(r, equirect.CANONICAL_CAMERA_HEIGHT), r)
    ceiling_v = np.arctan2(equirect.CANONICAL_CAMERA_HEIGHT - h + np.zeros_like(r), r)
    return ceiling_v, floor_v


def column_layout_depth(horizon_depth: ArrayLike, layout_height: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """LED²-Net's layout depth along the rays of elevations ``v`` in every column (module docstring).

    Args:
        horizon_depth: (..., W) r > 0, canonical units.
        layout_height: (...) or scalar h > 1.6, canonical units.
        v: (R,) ray elevations, radians, none exactly 0 (row centres never are).

    Returns:
        (..., R, W) float64 distances from the camera, canonical units.
    """
    r = np.asarray(horizon_depth, dtype=np.float64)[..., None, :]
    above = (np.asarray(layout_height, dtype=np.float64) - equirect.CANONICAL_CAMERA_HEIGHT)[..., None, None]
    v = np.asarray(v, dtype=np.float64)[:, None]
    sin_v, cos_v = np.sin(v), np.cos(v)
    with np.errstate(divide="ignore"):
        floor = np.where(sin_v > 0, equirect.CANONICAL_CAMERA_HEIGHT / np.abs(sin_v), np.inf)
        ceiling = np.where(sin_v < 0, above / np.abs(sin_v), np.inf)
    return np.minimum(r / cos_v, np.minimum(floor, ceiling))


def visible_corner_azimuths(polygon: ArrayLike) -> NDArray[np.float64]:
    """Azimuths u of the polygon's corners that the camera at the origin sees.

    A corner is a vertex where the walls turn; it is seen when the ray toward it meets no wall
    before it. Corners hidden behind a wall are left out, as HorizonNet leaves out occluded ones.

    Args:
        polygon: (K, 2) room vertices, canonical units, the origin inside.

    Returns:
        (K',) float64 radians, in polygon order.
    """
    vertices = np.asarray(polygon, dtype=np.float64)
    before, after = vertices - np.roll(vertices, 1, axis=0), np.roll(vertices, -1, axis=0) - vertices
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    turn = cross / np.maximum(np.linalg.norm(before, axis=1) * np.linalg.norm(after, axis=1), np.finfo(float).tiny)
    distance = np.linalg.norm(vertices, axis=1)
    hit, _ = ray_polygon_intersection(vertices / distance[:, None], vertices)
    visible = hit >= distance * (1.0 - _VISIBLE_TOLERANCE)
    return equirect.xy_to_u(vertices[visible & (np.abs(turn) > _STRAIGHT_SINE)])


def corner_probability_map(polygon: ArrayLike, width: int) -> NDArray[np.float64]:
    """HorizonNet's corner target of a room: 0.96^d per column, d its distance to the nearest seen corner.

    The distance is measured between column centres and the corners' fractional columns, around
    the panorama (circularly), in columns of a ``HORIZONNET_WIDTH``-wide panorama, so the target
    marks the same angular width at any resolution.

    Args:
        polygon: (K, 2) room vertices, canonical units, the origin inside.
        width: W, columns.

    Returns:
        (W,) float64 in (0, 1]; zeros when the camera sees no corner.
    """
    corners = equirect.u_to_col(visible_corner_azimuths(polygon), width)
    if corners.size == 0:
        return np.zeros(width)
    offset = np.abs(np.arange(width, dtype=np.float64)[:, None] - corners[None, :]) % width
    distance = np.minimum(offset, width - offset).min(axis=1) * (HORIZONNET_WIDTH / width)
    return HORIZONNET_CORNER_DECAY**distance
