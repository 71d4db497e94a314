"""Reproducible secondary camera positions inside the primary polygon (paper §3.1, eq. 6).

Secondary cameras are drawn uniformly (rejection sampling on the bounding box) from the
primary polygon scaled about the camera by ``shrink`` < 1. The primary polygon is
star-shaped around the camera, so the scaled copy lies inside it, and the margin keeps
cameras off the blurred wall band where the density is already high.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.errors import NoValidLayoutError

DEFAULT_SHRINK = 0.9
"""Secondary cameras are drawn inside the primary polygon scaled by this about the camera."""

_MAX_ROUNDS = 64


def sample_secondary_cameras(
    primary_polygon: ArrayLike,
    n_cameras: int,
    rng: np.random.Generator,
    shrink: float = DEFAULT_SHRINK,
) -> NDArray[np.float64]:
    """Draw ``n_cameras`` points uniformly inside the shrunk primary polygon.

    The result depends only on the polygon, ``n_cameras``, ``shrink`` and the generator's
    state, so a seeded generator makes it reproducible.

    Args:
        primary_polygon: (K, 2) polygon star-shaped around the origin (any orientation).
        n_cameras: number of positions N ≥ 0.
        rng: the random source (e.g. ``np.random.default_rng(seed)``).
        shrink: scale factor in (0, 1] applied about the origin before sampling.

    Returns:
        (N, 2) float64 positions, units of the polygon.

    Raises:
        NoValidLayoutError: the polygon has (almost) no area to sample from.
    """
    region = shapely.Polygon(np.asarray(primary_polygon, dtype=np.float64) * shrink)
    if not region.is_valid or region.area <= 0.0:
        raise NoValidLayoutError("the primary layout polygon has no interior to place secondary cameras in")
    shapely.prepare(region)
    x_min, y_min, x_max, y_max = region.bounds
    batch = max(4 * n_cameras, 64)
    accepted: list[NDArray[np.float64]] = []
    n_accepted = 0
    for _ in range(_MAX_ROUNDS):
        if n_accepted >= n_cameras:
            break
        candidates = rng.uniform((x_min, y_min), (x_max, y_max), size=(batch, 2))
        inside = candidates[shapely.contains_xy(region, candidates[:, 0], candidates[:, 1])]
        accepted.append(inside)
        n_accepted += len(inside)
    if n_accepted < n_cameras:
        raise NoValidLayoutError("the primary layout polygon is too thin to place secondary cameras in")
    return np.concatenate(accepted)[:n_cameras] if accepted else np.empty((0, 2))
