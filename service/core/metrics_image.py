"""Image-space layout metrics: corner error (CE) and pixel error (PE), in percent.

Both come from the cuboid-room evaluations of LayoutNet (Zou et al., "LayoutNet: Reconstructing
the 3D Room Layout from a Single RGB Image", CVPR 2018, §4) and HorizonNet (Sun et al.,
"HorizonNet: Learning Room Layout with 1D Representation and Pano Stretch Data Augmentation",
CVPR 2019, §4.1, ``eval_cuboid.py``), which render both layouts into the equirectangular image:

* **corner error** — the L2 distance in pixels between the ground-truth and predicted layout
  corners (each wall–wall corner seen twice: where it meets the ceiling and the floor),
  averaged and normalised by the image diagonal √(H² + W²). A cuboid has 4 corners in both
  layouts, matched in order; a general room's counts differ, so here each ground-truth
  corner point is matched to the **nearest** predicted corner point of the same kind
  (ceiling to ceiling, floor to floor), the horizontal distance measured across the seam.
* **pixel error** — the share of pixels whose surface class (ceiling, wall, floor) differs
  between the two layouts, each rendered as seen from the camera
  (``geometry.layout_maps.surface_labels``).

Layouts are a floor polygon (K, 2) and a floor-to-ceiling height in **canonical units**
(camera at the origin, 1.6 above the floor; a metres layout taken at camera height h is
multiplied by 1.6 / h first). The default image is HorizonNet's 512 × 1024.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import surface_labels
from seg2reg.service.core.metrics import corners

IMAGE_HEIGHT = 512
"""Rows of the image the metrics are computed in (HorizonNet's and LayoutNet's evaluation size)."""

IMAGE_WIDTH = 2 * IMAGE_HEIGHT
"""Columns of that image (equirectangular: twice the rows)."""


def corner_pixels(
    polygon: ArrayLike, layout_height: float, height: int = IMAGE_HEIGHT, width: int = IMAGE_WIDTH
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image positions of a layout's corners where they meet the ceiling and the floor.

    Args:
        polygon: (K, 2) floor polygon, canonical units; its ``metrics.corners`` are used
            (collinear and repeated vertices are not corners).
        layout_height: floor-to-ceiling height, canonical units (> 1.6, the camera's height).
        height, width: image size in pixels.

    Returns:
        (ceiling (C, 2), floor (C, 2)) float64 fractional (row, column) per corner.
    """
    points = corners(polygon)
    u = equirect.xy_to_u(points)
    distance = np.hypot(points[:, 0], points[:, 1])
    column = equirect.u_to_col(u, width)
    rows = [
        equirect.v_to_row(equirect.plane_distance_to_v(distance, plane_z), height)
        for plane_z in (equirect.CANONICAL_CAMERA_HEIGHT - layout_height, equirect.CANONICAL_CAMERA_HEIGHT)
    ]
    return np.column_stack([rows[0], column]), np.column_stack([rows[1], column])


def _nearest_distances(true: NDArray[np.float64], pred: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """(T,) pixel distance of each (row, column) in ``true`` to its nearest in ``pred`` (seam wraps)."""
    rows = true[:, None, 0] - pred[None, :, 0]
    columns = np.abs(true[:, None, 1] - pred[None, :, 1]) % width
    columns = np.minimum(columns, width - columns)
    return np.hypot(rows, columns).min(axis=1)


@dataclass(frozen=True)
class ImageErrors:
    """A predicted layout's image-space errors against the true one (module docstring).

    Attributes:
        corner_error_pct: CE, mean distance from each true corner point to the nearest
            predicted one of its kind, % of the image diagonal; ≥ 0, 0 for identical layouts.
        pixel_error_pct: PE, % of pixels whose surface class differs, in [0, 100].
    """

    corner_error_pct: float
    pixel_error_pct: float


def image_errors_pct(
    pred_polygon: ArrayLike,
    pred_height: float,
    true_polygon: ArrayLike,
    true_height: float,
    height: int = IMAGE_HEIGHT,
    width: int = IMAGE_WIDTH,
) -> ImageErrors:
    """Corner error and pixel error of a predicted layout, rendered into a ``height × width`` image.

    Args:
        pred_polygon, true_polygon: (K, 2) floor polygons around the camera, canonical units.
        pred_height, true_height: floor-to-ceiling heights, canonical units.
        height, width: image size in pixels.
    """
    true_points = corner_pixels(true_polygon, true_height, height, width)
    pred_points = corner_pixels(pred_polygon, pred_height, height, width)
    distances = np.concatenate([_nearest_distances(t, p, width) for t, p in zip(true_points, pred_points)])
    predicted = surface_labels(pred_polygon, pred_height, height, width)
    true = surface_labels(true_polygon, true_height, height, width)
    return ImageErrors(
        corner_error_pct=float(100.0 * distances.mean() / np.hypot(height, width)),
        pixel_error_pct=float(100.0 * np.mean(predicted != true)),
    )
