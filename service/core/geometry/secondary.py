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

from typing import Optional

import cv2
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import NoValidLayoutError

DEFAULT_SHRINK = 0.9
"""Secondary cameras are drawn inside the primary polygon scaled by this about the camera."""

DEFAULT_LOBE_RADIUS = 0.5
"""Opening radius (canonical units): lobes narrower than twice this get no secondary camera."""

_MIN_OPENED_FRACTION = 0.3
"""The opened region is used only if it keeps at least this fraction of the scaled area."""

_MAX_ROUNDS = 64

_CELLS_PER_RADIUS = 16
"""Raster cells per opening radius: cells of 0.03 canonical units at the default radius."""

_MAX_CELLS = 1 << 20
"""Most raster cells of the opening's bounding box; a larger region gets coarser cells. Its arrays
hold about 12 bytes a cell at once (12 MiB here): the rooms of the ZInD sample and the demo
panoramas need at most 0.14 M cells, while a noise panorama's jagged primary polygon (walls at the
horizon row, 250 canonical units away) needed 82 M cells, 971 MiB and 24 s at the fixed cell."""

_SHIFT = 4
_SUBCELL = 1 << _SHIFT
"""``cv2.fillPoly`` takes vertices in fixed point with ``_SHIFT`` fractional bits."""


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
    shapely.prepare(region)
    core = _OpenedCore.of(region, lobe_radius)
    x_min, y_min, x_max, y_max = core.bounds if core else region.bounds
    batch = max(4 * n_cameras, 64)
    accepted: list[NDArray[np.float64]] = []
    n_accepted = 0
    for _ in range(_MAX_ROUNDS):
        if n_accepted >= n_cameras:
            break
        candidates = rng.uniform((x_min, y_min), (x_max, y_max), size=(batch, 2))
        inside = shapely.contains_xy(region, candidates[:, 0], candidates[:, 1])
        if core:
            inside &= core.contains(candidates)
        accepted.append(candidates[inside])
        n_accepted += int(inside.sum())
    if n_accepted < n_cameras:
        raise NoValidLayoutError("the primary layout polygon is too thin to place secondary cameras in")
    return np.concatenate(accepted)[:n_cameras] if accepted else np.empty((0, 2))


class _OpenedCore:
    """The part of the morphological opening of a region (by a disc) that holds the camera (else
    its largest part), rasterised on cells of ``radius / _CELLS_PER_RADIUS``, or coarser ones where
    the region's bounding box would need more than ``_MAX_CELLS`` of them.

    Keeping one part drops what lies past a narrow neck, e.g. the floor of the next room seen
    through a doorway, even where that floor is wider than the lobes. The opening is two
    thresholded Euclidean distance transforms of the rasterised region (points farther than the
    radius from its outside, then everything within the radius of those), linear in the cells:
    GEOS's buffers of the 1,024-vertex primary polygon took 20–200 ms and varied with its shape.
    """

    def __init__(self, mask: NDArray[np.bool_], origin: NDArray[np.float64], cell: float) -> None:
        self.mask, self.origin, self.cell = mask, origin, cell
        rows, cols = np.nonzero(mask)
        low = origin + cell * np.array([cols.min(), rows.min()])
        high = origin + cell * np.array([cols.max() + 1, rows.max() + 1])
        self.bounds = (*low, *high)

    @classmethod
    def of(cls, region: shapely.Polygon, radius: float) -> Optional[_OpenedCore]:
        """The opened core of ``region``, or None when ``radius`` ≤ 0 or the core keeps less than
        ``_MIN_OPENED_FRACTION`` of the region's area (then the region itself is sampled)."""
        if radius <= 0.0:
            return None
        x_min, y_min, x_max, y_max = region.bounds
        cells_per_radius = min(_CELLS_PER_RADIUS, radius * np.sqrt(_MAX_CELLS / ((x_max - x_min) * (y_max - y_min))))
        cell = radius / cells_per_radius
        origin = np.array([x_min, y_min]) - cell
        shape = (int(np.ceil((y_max - y_min) / cell)) + 3, int(np.ceil((x_max - x_min) / cell)) + 3)
        inside = np.zeros(shape, dtype=np.uint8)
        vertices = np.round((np.asarray(region.exterior.coords) - origin) / cell * _SUBCELL - _SUBCELL / 2)
        cv2.fillPoly(inside, [vertices.astype(np.int32)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        # Distances run between cell centres; cv2.fillPoly fills the cells whose centres lie within
        # about half a cell of the polygon, so the opening is exact to about a cell.
        eroded = cv2.distanceTransform(inside, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) > cells_per_radius
        outside_eroded = (~eroded).astype(np.uint8)
        opened = cv2.distanceTransform(outside_eroded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) <= cells_per_radius
        core = _part_holding(opened, (-origin / cell).astype(int))
        if core is None or core.sum() * cell**2 < _MIN_OPENED_FRACTION * region.area:
            return None
        return cls(core, origin, cell)

    def contains(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(N,) whether each (N, 2) point lies in a cell of the core."""
        cols, rows = np.floor((points - self.origin) / self.cell).astype(np.intp).T
        height, width = self.mask.shape
        valid = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
        result = np.zeros(len(points), dtype=bool)
        result[valid] = self.mask[rows[valid], cols[valid]]
        return result


def _part_holding(mask: NDArray[np.bool_], camera_cell: NDArray[np.intp]) -> Optional[NDArray[np.bool_]]:
    """The 8-connected part of ``mask`` holding cell (col, row) ``camera_cell``, else its largest
    part; None when ``mask`` is empty."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count < 2:
        return None
    col, row = camera_cell
    label = labels[row, col] if 0 <= row < mask.shape[0] and 0 <= col < mask.shape[1] else 0
    if label == 0:
        label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == label
