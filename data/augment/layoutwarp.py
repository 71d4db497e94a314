"""LayoutWarp: geometric augmentation of a panorama through its 3D layout (Seg2Reg §3.3).

Backward warping, supplementary D, eqs. 11–15. For every destination pixel (i', j'):

1. (u', v') from the pixel (``equirect``); the 2D ray at azimuth u' hits the transformed
   polygon {p'_k} at p̂ on edge k, at horizontal distance r' = ‖p̂‖.
2. The pixel is floor below the column's floor boundary, ceiling above its ceiling
   boundary, wall otherwise; eq. 12 gives its depth, which lifts it to (x', y', z').
   Equivalently the point has height z' = clip(r' tan v', z_floor − h', z_floor) and
   horizontal distance ρ' = z' / tan v' (ρ' = r' on the wall).
3. Eqs. 13–15: (x, y) = A_k (x', y') with the 2×2 matrix A_k that maps p'_k → p_k and
   p'_{k+1} → p_{k+1}; z = z_floor − (h / h') (z_floor − z').
4. (x, y, z) projects to the source pixel, which is sampled (bilinear by default).

Floor and ceiling pixels use the A_k of the wall their column sees, as the paper does. A_k is
linear, so it maps the visible wedge (camera, p'_k, p'_{k+1}) of the destination floor onto
the wedge (camera, p_k, p_{k+1}) of the source floor, and neighbouring wedges agree along
their shared ray: the floor map is continuous wherever the visible wall is. Walls depend
only on the column, so steps 1 and 3 run once per column (W rays) and the per-pixel work
is a few float32 array operations and one ``cv2.remap``. Because A_k is linear, the source
azimuth of a column is that of A_k·(sin u', cos u'), independent of the row.

An edge whose 2×2 system is singular (a zero-length edge, or one pointing at the camera)
is never hit by a column ray; it gets the similarity transform mapping its farther
destination endpoint onto the matching source endpoint so that every A_k stays finite.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, NamedTuple

import cv2
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.data.augment.transforms import LayoutTransform
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidImageError, InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import points_in_polygon, ray_polygon_intersection

Interpolation = Literal["bilinear", "nearest"]
_CV2_INTERPOLATION = {"bilinear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST}
_SINGULAR_SINE = 1e-9
"""|sin| of the angle an edge subtends at the camera below which its 2×2 system is singular."""


class WarpedLayout(NamedTuple):
    """Result of ``layout_warp``.

    Attributes:
        image: (H, W[, C]) uint8, same shape as the input.
        floor_polygon: (K, 2) float64 T_v(polygon), counter-clockwise, canonical units.
        layout_height: T_h(h), canonical units.
    """

    image: NDArray[np.uint8]
    floor_polygon: NDArray[np.float64]
    layout_height: float


def layout_warp(
    image: NDArray[np.uint8],
    polygon: ArrayLike,
    layout_height: float,
    transform: LayoutTransform,
    interpolation: Interpolation = "bilinear",
) -> WarpedLayout:
    """Warp an equirectangular image so that its layout becomes T(layout).

    Args:
        image: (H, W) or (H, W, C≤4) uint8, W = 2H.
        polygon: (K, 2) source floor polygon, canonical units, around the camera.
        layout_height: source floor-to-ceiling height, canonical units (> 1.6).
        transform: T_v and T_h.
        interpolation: "bilinear" for photos, "nearest" for label images.

    Returns:
        The warped image, the transformed (counter-clockwise) polygon and height.

    Raises:
        InvalidImageError: bad image shape or dtype.
        InvalidParameterError: bad layout, or a transform that moves a wall onto or behind
            the camera or the ceiling below it.
    """
    if interpolation not in _CV2_INTERPOLATION:
        raise InvalidParameterError(f"interpolation must be one of {sorted(_CV2_INTERPOLATION)}, got {interpolation!r}")
    height, width = _check_image(image)
    map_x, map_y = backward_maps(polygon, layout_height, transform, height, width)
    warped = cv2.remap(image, map_x, map_y, _CV2_INTERPOLATION[interpolation], borderMode=cv2.BORDER_WRAP)
    return WarpedLayout(warped, transform.transform_polygon(polygon), transform.transform_height(layout_height))


def warp_sample(
    sample: LayoutSample, transform: LayoutTransform, interpolation: Interpolation = "bilinear"
) -> LayoutSample:
    """LayoutWarp of a whole sample.

    The camera height in metres becomes ``camera_height_m / s_h`` so that the room keeps its
    metric height (camera-height adjustment moves the camera, not the ceiling). The visible
    polygon follows the shared matrix M; per-vertex perturbation has no meaning for it, so a
    perturbed sample drops it.
    """
    warped = layout_warp(sample.image, sample.floor_polygon, sample.layout_height, transform, interpolation)
    camera_height_m = None if sample.camera_height_m is None else sample.camera_height_m / transform.height_scale
    visible = sample.visible_polygon
    if visible is not None:
        shared_matrix_only = LayoutTransform(transform.matrix)
        visible = None if transform.vertex_scales is not None else shared_matrix_only.transform_polygon(visible)
    return dataclasses.replace(
        sample,
        image=warped.image,
        floor_polygon=warped.floor_polygon,
        layout_height=warped.layout_height,
        camera_height_m=camera_height_m,
        visible_polygon=visible,
    )


def backward_maps(
    polygon: ArrayLike, layout_height: float, transform: LayoutTransform, height: int, width: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Source pixel coordinates of every destination pixel (the ``cv2.remap`` maps).

    Returns:
        (map_x, map_y): (H, W) float32 fractional source column and row.
    """
    source, target, target_height = _checked_layouts(polygon, layout_height, transform)
    directions = equirect.u_to_direction(equirect.col_to_u(np.arange(width), width))
    wall_distance, edge = ray_polygon_intersection(directions, target)
    if np.any(edge < 0) or not np.all(wall_distance > 0):
        raise InvalidParameterError("the transformed layout does not surround the camera")
    source_directions = np.einsum("wij,wj->wi", edge_backward_matrices(source, target)[edge], directions)
    map_x = equirect.u_to_col(equirect.xy_to_u(source_directions), width).astype(np.float32)
    source_wall_distance = wall_distance * np.hypot(source_directions[:, 0], source_directions[:, 1])
    map_y = _source_rows(wall_distance, source_wall_distance, layout_height, target_height, height)
    return np.ascontiguousarray(np.broadcast_to(map_x, (height, width))), map_y


def edge_backward_matrices(source: ArrayLike, target: ArrayLike) -> NDArray[np.float64]:
    """A_k of eq. 14: the linear map taking target edge k onto source edge k.

    Solves A_k [p'_k p'_{k+1}] = [p_k p_{k+1}] for all edges at once (eq. 15); singular
    systems get the similarity fallback described in the module docstring.

    Args:
        source: (K, 2) source vertices p_k.
        target: (K, 2) transformed vertices p'_k, in correspondence with ``source``.

    Returns:
        (K, 2, 2) float64, A_k acting on column vectors (x', y').
    """
    src = np.asarray(source, dtype=np.float64)
    dst = np.asarray(target, dtype=np.float64)
    src_next, dst_next = np.roll(src, -1, axis=0), np.roll(dst, -1, axis=0)
    source_columns = np.stack([src, src_next], axis=2)
    det = dst[:, 0] * dst_next[:, 1] - dst[:, 1] * dst_next[:, 0]
    scale = np.linalg.norm(dst, axis=1) * np.linalg.norm(dst_next, axis=1)
    regular = np.abs(det) > _SINGULAR_SINE * scale
    inverse = (
        np.stack([np.stack([dst_next[:, 1], -dst_next[:, 0]], 1), np.stack([-dst[:, 1], dst[:, 0]], 1)], axis=1)
        / np.where(regular, det, 1.0)[:, None, None]
    )
    matrices = source_columns @ inverse
    if not np.all(regular):
        matrices[~regular] = _similarities(src, dst, src_next, dst_next)[~regular]
    return matrices


def _similarities(
    src: NDArray[np.float64], dst: NDArray[np.float64], src_next: NDArray[np.float64], dst_next: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(K, 2, 2) rotation-and-scale maps taking each edge's farther target endpoint to its source."""
    use_next = np.linalg.norm(dst_next, axis=1) > np.linalg.norm(dst, axis=1)
    to = np.where(use_next[:, None], src_next, src)
    frm = np.where(use_next[:, None], dst_next, dst)
    ratio = (to[:, 0] + 1j * to[:, 1]) / (frm[:, 0] + 1j * frm[:, 1])
    return np.stack([np.stack([ratio.real, -ratio.imag], 1), np.stack([ratio.imag, ratio.real], 1)], axis=1)


def _source_rows(
    wall_distance: NDArray[np.float64],
    source_wall_distance: NDArray[np.float64],
    layout_height: float,
    target_height: float,
    height: int,
) -> NDArray[np.float32]:
    """Per-pixel source rows (H, W) float32: eq. 12 lift, eq. 14 height rule, projection.

    ``wall_distance`` (W,) is r' = ‖p̂‖ and ``source_wall_distance`` (W,) is ‖A_k p̂‖.
    """
    z_floor = equirect.CANONICAL_CAMERA_HEIGHT
    tan_v = np.tan(equirect.row_to_v(np.arange(height), height)).astype(np.float32)[:, None]
    tan_v[tan_v == 0] = np.float32(1e-12)  # the horizon row of an odd H: a wall pixel, ratio 1 below
    wall_z = wall_distance.astype(np.float32)[None, :] * tan_v  # z' if the pixel were on the wall
    z_target = np.clip(wall_z, np.float32(z_floor - target_height), np.float32(z_floor))
    # ρ / r' = z' / wall_z: 1 on the wall, the plane's distance ratio on floor and ceiling.
    source_horizontal = (z_target / wall_z) * source_wall_distance.astype(np.float32)[None, :]
    ratio = layout_height / target_height
    z_source = z_target * np.float32(ratio) + np.float32(z_floor * (1.0 - ratio))
    source_v = np.arctan2(z_source, source_horizontal)
    rows = source_v * np.float32(height / np.pi) + np.float32(height / 2.0 - 0.5)  # equirect.v_to_row
    return np.clip(rows, np.float32(0.0), np.float32(height - 1), out=rows)


def _check_image(image: NDArray[np.uint8]) -> tuple[int, int]:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise InvalidImageError("LayoutWarp needs an (H, W) or (H, W, C) uint8 array")
    if image.ndim == 3 and not 1 <= image.shape[2] <= 4:
        raise InvalidImageError(f"LayoutWarp supports 1–4 channels, got {image.shape[2]}")
    height, width = image.shape[:2]
    if width != 2 * height or height < 2:
        raise InvalidImageError(f"equirectangular images are H×2H, got {height}×{width}")
    return height, width


def _checked_layouts(
    polygon: ArrayLike, layout_height: float, transform: LayoutTransform
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Validate the source layout and its transform; return (source, target, target height)."""
    source = np.asarray(polygon, dtype=np.float64)
    if source.ndim != 2 or source.shape[1] != 2 or len(source) < 3 or not np.all(np.isfinite(source)):
        raise InvalidParameterError(f"floor polygon must be a finite (K≥3, 2) array, got shape {source.shape}")
    target = transform.transform_vertices(source)
    target_height = transform.transform_height(layout_height)
    z_floor = equirect.CANONICAL_CAMERA_HEIGHT
    if not (layout_height > z_floor and target_height > z_floor):
        raise InvalidParameterError(
            f"layout heights must exceed the canonical camera height {z_floor}: "
            f"source {layout_height}, transformed {target_height}"
        )
    if not (shapely.LinearRing(source).is_simple and shapely.LinearRing(target).is_simple):
        raise InvalidParameterError("the source and the transformed floor polygons must not self-intersect")
    origin = np.zeros((1, 2))
    if not (points_in_polygon(origin, source)[0] and points_in_polygon(origin, target)[0]):
        raise InvalidParameterError("the camera must lie inside the source and the transformed floor polygons")
    return source, target, target_height
