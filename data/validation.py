"""Checks shared by the dataset loaders; each failure raises ``DatasetError`` naming the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Union

import numpy as np
import shapely
from numpy.typing import NDArray

from seg2reg.data.errors import DatasetError
from seg2reg.service.core.geometry.polygon import points_in_polygon

PathLike = Union[str, Path]


def as_float_polygon(vertices: Any, path: PathLike, what: str) -> NDArray[np.float64]:
    """Parse ``vertices`` as a (K, 2) finite float polygon with K ≥ 3.

    Args:
        vertices: nested sequence of (x, y) pairs.
        path: file the vertices came from (for the error message).
        what: which polygon this is (for the error message).

    Returns:
        (K, 2) float64.
    """
    try:
        polygon = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetError(path, f"{what}: vertices are not numbers ({exc})") from None
    if polygon.ndim != 2 or polygon.shape[1] != 2:
        raise DatasetError(path, f"{what}: expected a list of (x, y) vertices, got shape {polygon.shape}")
    if len(polygon) < 3:
        raise DatasetError(path, f"{what}: polygon has {len(polygon)} vertices, needs at least 3")
    if not np.all(np.isfinite(polygon)):
        raise DatasetError(path, f"{what}: vertices contain NaN or infinity")
    return polygon


def check_floor_polygon(
    polygon: NDArray[np.float64], path: PathLike, what: str, *, require_camera_inside: bool
) -> None:
    """Raise ``DatasetError`` unless the polygon is simple, has area and (optionally) holds the camera.

    Args:
        polygon: (K, 2) float64, finite, K ≥ 3 (see ``as_float_polygon``).
        path: file the polygon came from.
        what: which polygon this is.
        require_camera_inside: also require the camera (the origin) strictly inside.
    """
    shape = shapely.Polygon(polygon)
    if not shape.is_valid:
        reason = shapely.is_valid_reason(shape)
        raise DatasetError(path, f"{what}: polygon is not simple ({reason})")
    if shape.area <= 0.0:
        raise DatasetError(path, f"{what}: polygon has zero area")
    if require_camera_inside and not bool(points_in_polygon(np.zeros(2), polygon)):
        raise DatasetError(path, f"{what}: the camera (origin) lies outside the polygon")


def positive_number(value: Any, path: PathLike, what: str) -> float:
    """Parse ``value`` as a finite number > 0, else raise ``DatasetError``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise DatasetError(path, f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(number) or number <= 0.0:
        raise DatasetError(path, f"{what} must be a finite number > 0, got {value!r}")
    return number


def require_key(mapping: Any, key: str, path: PathLike, where: str) -> Any:
    """``mapping[key]``, or ``DatasetError`` saying which key is missing where."""
    if not isinstance(mapping, dict):
        raise DatasetError(path, f"{where}: expected an object, got {type(mapping).__name__}")
    if key not in mapping:
        raise DatasetError(path, f"{where}: missing key '{key}'")
    return mapping[key]
