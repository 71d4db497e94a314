"""Rotations of the viewing sphere: remapping a panorama and mapping its pixels between frames.

A rotation ``R`` (3, 3) float64 maps a ray of the *input* camera frame to the *aligned* frame,
``p_aligned = R @ p_input``; both frames follow ``equirect`` (z down). The upright alignment
(``upright.estimate_alignment``) produces such a rotation; any other works the same way.

``rectify_panorama`` draws the aligned panorama (one ``cv2.remap``): each output pixel's ray in
the aligned frame is taken back to the input frame (``R.T @ p``) and the input is sampled there.
``aligned_to_input_pixels`` / ``input_to_aligned_pixels`` map points (e.g. a boundary drawn on
the aligned panorama) between the two images, so overlays can go on the original photo.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import pixel_to_xyz, xyz_to_pixel

DOWN = np.array([0.0, 0.0, 1.0])
"""Gravity (the direction to the floor) in an upright frame: +z."""


def yaw_rotation(angle: float) -> NDArray[np.float64]:
    """The rotation about +z that adds ``angle`` (radians) to every azimuth u.

    Applied to a panorama (``rectify_panorama``) it moves content ``angle / 2π · W`` columns to
    the right (towards larger j). (3, 3) float64.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def gravity_to_rotation(gravity: ArrayLike) -> NDArray[np.float64]:
    """The smallest rotation taking ``gravity`` (3,) (any length > 0, input frame) to +z.

    Its axis is gravity × z, which is horizontal, so it levels the camera without turning it:
    the heading of the centre column changes only by the tilt's second-order effect.
    (3, 3) float64, ``R @ gravity ∥ +z``.
    """
    g = np.asarray(gravity, dtype=np.float64).reshape(3)
    norm = np.linalg.norm(g)
    if not np.isfinite(norm) or norm == 0.0:
        raise InvalidParameterError(f"gravity must be a finite non-zero 3-vector, got {g.tolist()}")
    g = g / norm
    axis = np.cross(g, DOWN)
    sin_angle, cos_angle = np.linalg.norm(axis), float(g @ DOWN)
    if sin_angle < 1e-15:
        return np.eye(3) if cos_angle > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / sin_angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin_angle * skew + (1.0 - cos_angle) * (skew @ skew)


def tilt_to_rotation(pitch_deg: float, roll_deg: float) -> NDArray[np.float64]:
    """The levelling rotation of ``upright.Alignment`` rebuilt from its reported angles.

    ``pitch_deg = asin(−g_y)`` and ``roll_deg = asin(−g_x)`` of the unit gravity g in the input
    frame (``upright.Alignment``); the rotation is the smallest taking g to +z
    (``gravity_to_rotation``). (3, 3) float64.

    Raises:
        InvalidParameterError: angles that leave gravity no vertical component.
    """
    g_x, g_y = -np.sin(np.radians(roll_deg)), -np.sin(np.radians(pitch_deg))
    vertical = 1.0 - g_x**2 - g_y**2
    if not vertical > 0.0:
        raise InvalidParameterError(f"pitch {pitch_deg}° and roll {roll_deg}° leave gravity no vertical component")
    return gravity_to_rotation([g_x, g_y, np.sqrt(vertical)])


@lru_cache(maxsize=4)
def _pixel_rays(height: int, width: int) -> NDArray[np.float32]:
    """Unit rays of all pixel centres as (3, H·W) float32 planes (cached per size)."""
    i, j = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    rays = pixel_to_xyz(i, j, height, width).reshape(-1, 3).T.astype(np.float32)
    rays.setflags(write=False)
    return rays


def remap_tables(rotation: ArrayLike, height: int, width: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` tables of ``rectify_panorama``: (map_cols, map_rows), each (H, W) float32.

    Entry (i, j) is the input pixel (fractional) seen by aligned pixel (i, j). Rows are clipped
    to [0, H − 1] (the half pixel at each pole); columns lie in [−0.5, W − 0.5] and need
    ``cv2.BORDER_WRAP``.
    """
    rot = _check_rotation(rotation)
    # Input rays are R.T @ aligned rays; as (3, N) planes that is R.T @ planes.
    input_rays = rot.T.astype(np.float32) @ _pixel_rays(height, width)
    rows, cols = xyz_to_pixel(input_rays.T, height, width)
    np.clip(rows, 0.0, height - 1.0, out=rows)
    return cols.reshape(height, width), rows.reshape(height, width)


def rectify_panorama(image: NDArray, rotation: ArrayLike, interpolation: int = cv2.INTER_LINEAR) -> NDArray:
    """The panorama seen from the aligned frame: out(p) = image(R.T @ p), same size and dtype.

    Args:
        image: (H, W) or (H, W, C) equirectangular array, W = 2H, any dtype ``cv2.remap`` takes
            (uint8, uint16, int16, float32, float64).
        rotation: (3, 3) rotation from the input frame to the aligned frame.
        interpolation: a ``cv2.INTER_*`` flag (``INTER_NEAREST`` for label maps).

    Returns:
        The rectified (H, W[, C]) array; u wraps around, the poles are clamped.
    """
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.shape[1] != 2 * image.shape[0] or image.shape[0] < 2:
        raise InvalidParameterError(f"panorama must be H × 2H (× C), got shape {image.shape}")
    map_cols, map_rows = remap_tables(rotation, image.shape[0], image.shape[1])
    out = cv2.remap(image, map_cols, map_rows, interpolation, borderMode=cv2.BORDER_WRAP)
    return out.reshape(image.shape)  # cv2 drops a single channel axis


def aligned_to_input_pixels(points_ij: ArrayLike, rotation: ArrayLike, height: int, width: int) -> NDArray[np.float64]:
    """Pixels of the aligned panorama → the input pixels showing the same rays.

    Args:
        points_ij: (..., 2) fractional (row, column) in the aligned H × W panorama (e.g. the
            floor boundary: ``np.stack([rows, np.arange(W)], -1)``).
        rotation: (3, 3) rotation from the input frame to the aligned frame.
        height, width: the panorama size (both images have it).

    Returns:
        (..., 2) float64 (row, column) in the input panorama, columns in [−0.5, W − 0.5].
    """
    return _rotate_pixels(points_ij, _check_rotation(rotation).T, height, width)


def input_to_aligned_pixels(points_ij: ArrayLike, rotation: ArrayLike, height: int, width: int) -> NDArray[np.float64]:
    """Pixels of the input panorama → the aligned pixels; the inverse of ``aligned_to_input_pixels``.

    Shapes and units as there: (..., 2) (row, column) in, (..., 2) float64 (row, column) out.
    """
    return _rotate_pixels(points_ij, _check_rotation(rotation), height, width)


def _rotate_pixels(points_ij: ArrayLike, rotation: NDArray, height: int, width: int) -> NDArray[np.float64]:
    points = np.asarray(points_ij, dtype=np.float64)
    if points.shape[-1:] != (2,):
        raise InvalidParameterError(f"points must have shape (..., 2) as (row, column), got {points.shape}")
    rays = pixel_to_xyz(points[..., 0], points[..., 1], height, width) @ rotation.T
    rows, cols = xyz_to_pixel(rays, height, width)
    return np.stack([rows, cols], axis=-1)


def _check_rotation(rotation: ArrayLike) -> NDArray[np.float64]:
    rot = np.asarray(rotation, dtype=np.float64)
    if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
        raise InvalidParameterError(f"rotation must be a finite (3, 3) matrix, got shape {rot.shape}")
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise InvalidParameterError("rotation must be orthonormal with determinant +1")
    return rot
