"""Checks and unit conversions shared by the output writers."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import InvalidImageError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.layout import Layout


def check_panorama(panorama: NDArray) -> NDArray[np.uint8]:
    """Return ``panorama`` if it is an (H, W, 3) uint8 RGB array with W ≥ H ≥ 2.

    Raises:
        InvalidImageError: another shape or dtype.
    """
    array = np.asarray(panorama)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8 or min(array.shape[:2]) < 2:
        raise InvalidImageError(f"the panorama must be an (H, W, 3) uint8 RGB array, got {array.shape} {array.dtype}")
    return array


def canonical_layout(layout: Layout) -> tuple[NDArray[np.float64], float]:
    """The layout's floor polygon (K, 2) and floor-to-ceiling height in canonical units (camera 1.6 high)."""
    polygon = equirect.metres_to_canonical(layout.floor_polygon, layout.camera_height)
    return polygon, float(equirect.metres_to_canonical(layout.layout_height, layout.camera_height))
