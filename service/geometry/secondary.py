"""Reproducible secondary camera positions inside the primary polygon (paper §3.1, eq. 6).

Secondary cameras are drawn uniformly (rejection sampling on the bounding box) from the
primary polygon scaled about the camera by ``shrink`` < 1. The primary polygon is
star-shaped around the camera, so the scaled copy lies inside it, and the margin keeps
cameras off the blurred wall band where the density is already high.

The scaled polygon is then opened (eroded and dilated by ``lobe_radius``): lobes narrower
than twice the radius — the rays that leak through a doorway into the next room — are cut
off, and of what remains only the part holding the camera is kept, so no camera stands in the
doorway or past it and renders the next room as this one. When that leaves too little (a
corridor narrower than the lobes), the scaled polygon is used.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.errors import NoValidLayoutError

DEFAULT_SHRINK = 0.9
"""Secondary cameras are drawn inside the primary polygon scaled by this about the camera."""

DEFAULT_LOBE_RADIUS = 0.5
"""Opening radius (canonical units): lobes narrower than twice this get no secondary camera."""

_MIN_OPENED_FRACTION = 0.3
"""The opened region is used only if it keeps at least this fraction of the scaled area."""

_MAX_ROUNDS = 64


def sample_secondary_cameras(
    primary_polygon: ArrayLike,
    n_cameras: int,
    rng: np.random.Generator,
    shrink: float = DEFAULT_SHRINK,
    lobe_radius: float = DEFAULT_LOBE_RADIUS,
) -> NDArray[np.float64]:
    """Draw ``n_cameras`` points uniformly inside the shrunk, opened primary polygon.

    The result depends only on the polygon, ``n_cameras``, ``shrink``, ``lobe_radius`` and
    the generator's state, so a seeded generator makes it reproducible.

    Args:
        primary_polygon: (K, 2) polygon star-shaped around the origin (any orientation).
        n_cameras: number of positions N ≥ 0.
        rng: the random source (e.g. ``np.random.default_rng(seed)``).
        shrink: scale factor in (0, 1] applied about the origin before sampling.
        lobe_radius: opening radius, units of the polygon (≥ 0; 0 samples the whole scaled
            polygon, as training does on ground-truth rooms).

    Returns:
        (N, 2) float64 positions, units of the polygon.

    Raises:
        NoValidLayoutError: the polygon has (almost) no area to sample from.
    """
    region = shapely.Polygon(np.asarray(primary_polygon, dtype=np.float64) * shrink)
    if not region.is_valid or region.area <= 0.0:
        raise NoValidLayoutError("the primary layout polygon has no interior to place secondary cameras in")
    region = _without_narrow_lobes(region, lobe_radius)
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


def _without_narrow_lobes(region: shapely.Polygon, radius: float) -> shapely.Geometry:
    """The part of the morphological opening of ``region`` (by a disc of ``radius``) that holds
    the camera (else its largest part), or ``region`` itself when that part keeps less than
    ``_MIN_OPENED_FRACTION`` of its area.

    Keeping one part drops what lies past a narrow neck, e.g. the floor of the next room seen
    through a doorway, even where that floor is wider than the lobes."""
    if radius <= 0.0:
        return region
    opened = region.buffer(-radius).buffer(radius)
    parts = list(getattr(opened, "geoms", [opened]))
    holding_camera = [part for part in parts if part.contains(shapely.Point(0.0, 0.0))]
    core = holding_camera[0] if holding_camera else max(parts, key=lambda part: part.area)
    if core.is_empty or core.area < _MIN_OPENED_FRACTION * region.area:
        return region
    return core
