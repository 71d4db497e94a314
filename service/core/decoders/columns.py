"""What the column decoders (``horizonnet``, ``led2``) share: per-column floor points, the room
checks of the Seg2Reg engine, and the final polygon and ``Layout``.

Both describe the room by one horizon depth per image column (``geometry.boundary``). Their
per-column points, in column order, form a polygon star-shaped around the camera: the
``Layout.primary_polygon``, as the Seg2Reg engine's primary render is. A room is rejected with
``NoValidLayoutError`` on the engine's own rules (``seg2reg.service.core.layout``): more than half of
the columns see no wall within ``FAR_CANONICAL``, or the median depth is below 0.05.

The polygon then goes the engine's way: Douglas–Peucker at ``LayoutOptions.simplify_m``, and the
wall-line fit (``geometry.walls.regularize_walls``) with ``polygon="walls"``. There are no secondary
cameras: ``secondary``, ``n_secondary``, ``merge`` and the camera options are not read, the
layout's ``secondary_cameras`` is empty, and the ``primary``/``secondary`` scores of
``seg2reg evaluate`` are the same layout twice.
"""

from __future__ import annotations

import time
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import InvalidDensityError, NoValidLayoutError
from seg2reg.service.core.geometry import equirect, raymarch
from seg2reg.service.core.geometry.merge import simplify_polygon
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL
from seg2reg.service.core.geometry.walls import regularize_walls
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions

MAX_OPEN_FRACTION = 0.5
"""The room is rejected when more columns than this see no wall (the Seg2Reg engine's rule)."""

MIN_MEDIAN_DEPTH = 0.05
"""The room is rejected when its median horizon depth is below this, canonical units (likewise)."""

OPEN_DEPTH = raymarch.NO_WALL_FRACTION * FAR_CANONICAL
"""A column whose horizon depth reaches this sees no wall (depths are clamped to ``FAR_CANONICAL``)."""

MIN_DEPTH = 1e-3
"""Depths are clamped to at least this, canonical units (a wall at the camera is no room)."""


def check_columns(array: NDArray, rows: int, name: str) -> NDArray[np.float64]:
    """``array`` as a finite float64 (rows, W) array with W ≥ 16 (a (W,) one when ``rows`` is 0).

    Raises:
        InvalidDensityError: another shape, or NaN/infinite values.
    """
    values = np.asarray(array, dtype=np.float64)
    expected = values.ndim == (1 if rows == 0 else 2) and (rows == 0 or values.shape[0] == rows)
    if not expected or values.shape[-1] < 16:
        wanted = "(W,)" if rows == 0 else f"({rows}, W)"
        raise InvalidDensityError(f"{name} must be a {wanted} array with W ≥ 16, got shape {values.shape}")
    if not np.isfinite(values).all():
        raise InvalidDensityError(f"{name} contains NaN or infinite values")
    return values


def checked_depths(horizon_depth: NDArray[np.float64]) -> NDArray[np.float64]:
    """(W,) horizon depths clamped to [``MIN_DEPTH``, ``FAR_CANONICAL``]; rejects non-rooms (module docstring)."""
    depth = np.clip(horizon_depth, MIN_DEPTH, FAR_CANONICAL)
    if np.mean(depth >= OPEN_DEPTH) > MAX_OPEN_FRACTION:
        raise NoValidLayoutError("the boundary does not enclose the camera (most columns see no wall)")
    if np.median(depth) < MIN_MEDIAN_DEPTH:
        raise NoValidLayoutError("the boundary puts the camera outside the room (no floor around it)")
    return depth


def column_points(horizon_depth: NDArray[np.float64]) -> NDArray[np.float64]:
    """(W, 2) floor-plan points of (W,) horizon depths, in column order (canonical units)."""
    return raymarch.ray_directions(len(horizon_depth)) * horizon_depth[:, None]


def finish_polygon(polygon: NDArray[np.float64], options: LayoutOptions) -> NDArray[np.float64]:
    """The (K, 2) canonical polygon counter-clockwise, simplified at ``simplify_m`` and, with
    ``polygon="walls"``, fitted with straight walls (``regularize_walls``)."""
    floor = simplify_polygon(orient_counterclockwise(polygon), options.simplify_canonical)
    return regularize_walls(floor).corners if options.polygon == "walls" else floor


def build_layout(
    floor: NDArray[np.float64],
    height: float,
    primary: NDArray[np.float64],
    ceiling: NDArray[np.float64],
    agreement: float | None,
    options: LayoutOptions,
    timings: dict[str, float],
    decoder: str,
) -> Layout:
    """The ``Layout`` in metres of canonical geometry (``ceiling`` stays canonical on z = −1, as
    ``Layout`` documents); the plan is on the floor plane, there are no secondary cameras."""

    def to_metres(lengths: NDArray[np.float64] | float) -> NDArray[np.float64]:
        return equirect.canonical_to_metres(lengths, options.camera_height_m)

    return Layout(
        floor_polygon=to_metres(floor),
        layout_height=float(to_metres(height)),
        camera_height=float(options.camera_height_m),
        primary_polygon=to_metres(primary),
        ceiling_polygon=ceiling,
        secondary_cameras=np.empty((0, 2)),
        plan_source="floor",
        plane_agreement=agreement,
        timings_ms=MappingProxyType(timings),
        decoder=decoder,
    )


def elapsed_ms(since: float) -> float:
    """Milliseconds since the ``time.perf_counter()`` reading ``since``."""
    return (time.perf_counter() - since) * 1e3
