"""The one home of seg2reg's coordinate conventions (Seg2Reg paper, supplementary A).

Every other module converts between image and world through these functions; none
re-derives a formula.

Image
    An equirectangular image is H rows × W columns with W = 2H. Pixel (i, j) is row i,
    column j; its centre sits at (i + 0.5, j + 0.5). Angles are radians::

        u = ((j + 0.5) / W − 0.5) · 2π      azimuth, in (−π, π); 0 at the centre column
        v = ((i + 0.5) / H − 0.5) · π       elevation from the xy-plane, in (−π/2, π/2);
                                            positive **downward** (toward the floor)

World (camera at the origin)
    z points **down**. A point at depth d along (u, v) is::

        x = d · cos v · sin u
        y = d · cos v · cos u
        z = d · sin v

    and the inverse is u = atan2(x, y), v = atan2(z, √(x² + y²)).

    So the centre column (u = 0) looks along +y, column W/4 (u = −π/2) along −x and
    column 3W/4 (u = +π/2) along +x. Viewed from above with x to the right and y up,
    increasing column sweeps clockwise.

Planes and units
    Layouts live in *canonical units*: the camera is ``CANONICAL_CAMERA_HEIGHT`` = 1.6
    above the floor, so the floor is the plane z = +1.6. While rendering, the ceiling is
    the temporary plane z = ``TEMPORARY_CEILING_Z`` = −1. A floor-plan point (x, y) on a
    plane z = c has horizontal distance r = c / tan v, x = r · sin u, y = r · cos u.
    Metres follow by scaling canonical lengths by ``camera_height_m / 1.6``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

CONVENTION_VERSION = "1"
"""Version of these conventions; ONNX models record it and the predictor checks it."""

CANONICAL_CAMERA_HEIGHT = 1.6
"""Camera-to-floor distance in canonical units; the floor plane is z = +1.6."""

TEMPORARY_CEILING_Z = -1.0
"""The ceiling plane used while rendering the ceiling polygon (canonical units)."""

FloatArray = NDArray[np.floating]


def col_to_u(j: ArrayLike, width: int) -> FloatArray:
    """Column index (may be fractional) → azimuth u, radians."""
    return ((np.asarray(j, dtype=np.float64) + 0.5) / width - 0.5) * (2.0 * np.pi)


def row_to_v(i: ArrayLike, height: int) -> FloatArray:
    """Row index (may be fractional) → elevation v, radians, positive downward."""
    return ((np.asarray(i, dtype=np.float64) + 0.5) / height - 0.5) * np.pi


def u_to_col(u: ArrayLike, width: int) -> FloatArray:
    """Azimuth u (radians) → fractional column index, the inverse of ``col_to_u``."""
    return (np.asarray(u, dtype=np.float64) / (2.0 * np.pi) + 0.5) * width - 0.5


def v_to_row(v: ArrayLike, height: int) -> FloatArray:
    """Elevation v (radians) → fractional row index, the inverse of ``row_to_v``."""
    return (np.asarray(v, dtype=np.float64) / np.pi + 0.5) * height - 0.5


def pixel_to_uv(i: ArrayLike, j: ArrayLike, height: int, width: int) -> tuple[FloatArray, FloatArray]:
    """Pixel (row i, column j) → (u, v) radians. Broadcasts i against j."""
    return col_to_u(j, width), row_to_v(i, height)


def uv_to_pixel(u: ArrayLike, v: ArrayLike, height: int, width: int) -> tuple[FloatArray, FloatArray]:
    """(u, v) radians → fractional (row, column); the inverse of ``pixel_to_uv``."""
    return v_to_row(v, height), u_to_col(u, width)


def uv_to_xyz(u: ArrayLike, v: ArrayLike, depth: ArrayLike = 1.0) -> FloatArray:
    """(u, v) radians and depth → points (..., 3) as (x, y, z), z down."""
    u, v, depth = np.broadcast_arrays(
        np.asarray(u, np.float64), np.asarray(v, np.float64), np.asarray(depth, np.float64)
    )
    cos_v = np.cos(v)
    return np.stack([depth * cos_v * np.sin(u), depth * cos_v * np.cos(u), depth * np.sin(v)], axis=-1)


def xyz_to_uv(xyz: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Points (..., 3) as (x, y, z) → (u, v) radians."""
    xyz = np.asarray(xyz, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    return np.arctan2(x, y), np.arctan2(z, np.hypot(x, y))


def pixel_to_xyz(i: ArrayLike, j: ArrayLike, height: int, width: int) -> FloatArray:
    """Pixel (row i, column j), fractional allowed → unit rays (..., 3) as (x, y, z), z down."""
    u, v = pixel_to_uv(i, j, height, width)
    return uv_to_xyz(u, v)


def xyz_to_pixel(xyz: ArrayLike, height: int, width: int) -> tuple[FloatArray, FloatArray]:
    """Directions (..., 3) (any length > 0) → fractional (row, column); the inverse of ``pixel_to_xyz``.

    The formulas are ``xyz_to_uv`` then ``uv_to_pixel``. float32 input is computed and returned
    in float32 (remap tables of a whole panorama); any other input in float64. Columns lie in
    [−0.5, W − 0.5], rows in [−0.5, H − 0.5].
    """
    xyz = np.asarray(xyz)
    dtype = np.float32 if xyz.dtype == np.float32 else np.float64
    xyz = xyz.astype(dtype, copy=False)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    u, v = np.arctan2(x, y), np.arctan2(z, np.hypot(x, y))
    rows = v * dtype(height / np.pi) + dtype(height / 2 - 0.5)
    cols = u * dtype(width / (2.0 * np.pi)) + dtype(width / 2 - 0.5)
    return rows, cols


def u_to_direction(u: ArrayLike) -> FloatArray:
    """Azimuth u (radians) → unit floor-plan direction (..., 2) = (sin u, cos u)."""
    u = np.asarray(u, dtype=np.float64)
    return np.stack([np.sin(u), np.cos(u)], axis=-1)


def xy_to_u(xy: ArrayLike) -> FloatArray:
    """Floor-plan points (..., 2) → their azimuth u = atan2(x, y), radians."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.arctan2(xy[..., 0], xy[..., 1])


def v_to_plane_distance(v: ArrayLike, plane_z: float) -> FloatArray:
    """Horizontal distance r at which the ray of elevation v meets the plane z = plane_z.

    r = plane_z / tan v. Only meaningful where v and plane_z share a sign (floor rows
    for the floor plane, ceiling rows for a ceiling plane); elsewhere the result is
    negative and callers must not use it.
    """
    return plane_z / np.tan(np.asarray(v, dtype=np.float64))


def plane_distance_to_v(distance: ArrayLike, plane_z: float) -> FloatArray:
    """Horizontal distance r ≥ 0 on the plane z = plane_z → elevation v = atan2(plane_z, r)."""
    return np.arctan2(plane_z, np.asarray(distance, dtype=np.float64))


def uv_to_plane_xy(u: ArrayLike, v: ArrayLike, plane_z: float) -> FloatArray:
    """(u, v) radians → floor-plan point (..., 2) where the ray meets the plane z = plane_z."""
    r = v_to_plane_distance(v, plane_z)
    return u_to_direction(u) * r[..., None]


def plane_xy_to_uv(xy: ArrayLike, plane_z: float) -> tuple[FloatArray, FloatArray]:
    """Floor-plan points (..., 2) on the plane z = plane_z → (u, v) radians."""
    xy = np.asarray(xy, dtype=np.float64)
    return xy_to_u(xy), plane_distance_to_v(np.hypot(xy[..., 0], xy[..., 1]), plane_z)


def canonical_to_metres(length: ArrayLike, camera_height_m: float) -> FloatArray:
    """Canonical lengths (camera 1.6 above the floor) → metres for a camera ``camera_height_m`` high."""
    return np.asarray(length, dtype=np.float64) * (camera_height_m / CANONICAL_CAMERA_HEIGHT)


def metres_to_canonical(length: ArrayLike, camera_height_m: float) -> FloatArray:
    """Metres → canonical lengths; the inverse of ``canonical_to_metres``."""
    return np.asarray(length, dtype=np.float64) * (CANONICAL_CAMERA_HEIGHT / camera_height_m)


def mirror_columns(panorama: NDArray) -> NDArray:
    """The panorama mirrored left–right: column j → W − 1 − j, i.e. u → −u and x → −x.

    Args:
        panorama: (H, W, ...) array of any dtype (an image or a logit map).

    Returns:
        A (H, W, ...) view; the mirror is its own inverse.
    """
    return panorama[:, ::-1]


def rotate_half_turn(panorama: NDArray) -> NDArray:
    """The panorama of the camera turned by π about z: column j → (j + W/2) mod W.

    Args:
        panorama: (H, W, ...) array with even W (an image or a logit map).

    Returns:
        A (H, W, ...) copy; the half turn is its own inverse and commutes with
        ``mirror_columns``.
    """
    return np.roll(panorama, panorama.shape[1] // 2, axis=1)
