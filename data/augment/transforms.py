"""Layout transformations T_v (polygon vertices) and T_h (layout height) for LayoutWarp.

Every geometric augmentation of the Seg2Reg paper (supplementary D, Table 8) has the form

    p'_k = s_k · M · p_k        (vertex k of the (K, 2) floor polygon, canonical units)
    h'   = s_h · h              (layout height)

with one 2×2 matrix M shared by all vertices, optional per-vertex scales s_k and a height
scale s_h. Scalars commute with M, so compositions stay in this form and
``LayoutTransform`` stores exactly (M, s_k, s_h): inspectable, exact and cheap to compose.

Vertex correspondence matters: LayoutWarp aligns destination edge k with source edge k,
so ``transform_vertices`` keeps the input order even when M mirrors the plane.
``transform_polygon`` is the layout a warped sample carries: the same vertices, reordered
counter-clockwise when M is a reflection.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise


@dataclass(frozen=True)
class LayoutTransform:
    """p'_k = s_k · M · p_k and h' = s_h · h (see the module docstring).

    Attributes:
        matrix: (2, 2) float64 M acting on floor-plan column vectors (x, y); invertible.
        vertex_scales: (K,) float64 positive per-vertex scales s_k, or None (all 1).
        height_scale: s_h > 0.
    """

    matrix: NDArray[np.float64] = field(default_factory=lambda: np.eye(2))
    vertex_scales: Optional[NDArray[np.float64]] = None
    height_scale: float = 1.0

    def __post_init__(self) -> None:
        matrix = np.asarray(self.matrix, dtype=np.float64)
        if matrix.shape != (2, 2) or not np.all(np.isfinite(matrix)) or abs(np.linalg.det(matrix)) < 1e-12:
            raise InvalidParameterError(f"transform matrix must be a finite invertible 2×2, got {self.matrix!r}")
        object.__setattr__(self, "matrix", matrix)
        if self.vertex_scales is not None:
            scales = np.asarray(self.vertex_scales, dtype=np.float64)
            if scales.ndim != 1 or not np.all(np.isfinite(scales)) or not np.all(scales > 0):
                raise InvalidParameterError(f"vertex scales must be a 1-D array of positive numbers, got {scales!r}")
            object.__setattr__(self, "vertex_scales", scales)
        if not (np.isfinite(self.height_scale) and self.height_scale > 0):
            raise InvalidParameterError(f"height scale must be positive, got {self.height_scale}")

    @property
    def mirrors(self) -> bool:
        """True when M reverses orientation (an odd number of flips)."""
        return bool(np.linalg.det(self.matrix) < 0)

    def transform_vertices(self, polygon: ArrayLike) -> NDArray[np.float64]:
        """T_v in vertex correspondence: row k of the result is the image of vertex k.

        Args:
            polygon: (K, 2) canonical units.

        Returns:
            (K, 2) float64.
        """
        points = np.asarray(polygon, dtype=np.float64)
        moved = points @ self.matrix.T
        if self.vertex_scales is None:
            return moved
        if len(self.vertex_scales) != len(points):
            raise InvalidParameterError(
                f"transform has {len(self.vertex_scales)} vertex scales but the polygon has {len(points)} vertices"
            )
        return moved * self.vertex_scales[:, None]

    def transform_polygon(self, polygon: ArrayLike) -> NDArray[np.float64]:
        """The transformed layout polygon, counter-clockwise: (K, 2) float64."""
        return orient_counterclockwise(self.transform_vertices(polygon))

    def transform_height(self, layout_height: float) -> float:
        """T_h: h' = s_h · h (canonical units)."""
        return float(layout_height) * self.height_scale

    def then(self, other: LayoutTransform) -> LayoutTransform:
        """The transform that applies ``self`` first and ``other`` second."""
        if self.vertex_scales is None:
            scales = other.vertex_scales
        elif other.vertex_scales is None:
            scales = self.vertex_scales
        else:
            if len(self.vertex_scales) != len(other.vertex_scales):
                raise InvalidParameterError("cannot compose per-vertex scales for different vertex counts")
            scales = self.vertex_scales * other.vertex_scales
        return LayoutTransform(other.matrix @ self.matrix, scales, self.height_scale * other.height_scale)


def compose(*transforms: LayoutTransform) -> LayoutTransform:
    """Compose transforms left to right: ``compose(a, b)`` applies a, then b."""
    result = identity()
    for transform in transforms:
        result = result.then(transform)
    return result


def identity() -> LayoutTransform:
    """The transform that changes nothing."""
    return LayoutTransform()


def rotation(theta_rad: float) -> LayoutTransform:
    """Left-right circular shift: rotate the floor plan counter-clockwise by ``theta_rad``.

    The azimuth u = atan2(x, y) of every point decreases by θ, so image content moves left
    by θ·W/(2π) columns: for θ = k·2π/W the warp equals ``np.roll(image, -k, axis=1)``.
    """
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return LayoutTransform(np.array([[c, -s], [s, c]]))


def flip() -> LayoutTransform:
    """Left-right flip x → −x: column j of the image goes to column W − 1 − j."""
    return LayoutTransform(np.diag([-1.0, 1.0]))


def pano_stretch(scale_x: float, scale_y: float) -> LayoutTransform:
    """PanoStretch (HorizonNet): scale the floor plan by s_x along x and s_y along y."""
    _require_positive(scale_x=scale_x, scale_y=scale_y)
    return LayoutTransform(np.diag([float(scale_x), float(scale_y)]))


def camera_height_adjustment(scale: float) -> LayoutTransform:
    """Scale the room by s horizontally and vertically: the camera height becomes 1/s of the room's."""
    _require_positive(scale=scale)
    return LayoutTransform(np.eye(2) * float(scale), height_scale=float(scale))


def vertex_perturbation(scales: ArrayLike) -> LayoutTransform:
    """Random perturbation: vertex k moves radially, p'_k = s_k · p_k (scales: (K,) positive)."""
    return LayoutTransform(np.eye(2), np.asarray(scales, dtype=np.float64))


def _require_positive(**values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise InvalidParameterError(f"{name} must be a positive number, got {value}")
