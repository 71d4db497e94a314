"""Layout accuracy metrics: 2D IoU, 3D IoU, corner count and corner error.

Polygons are (K, 2) floor-plan vertex arrays (any orientation, no closing vertex), lengths in
any one unit (metres or canonical); heights in the same unit.

* 2D IoU — area of intersection over area of union of the floor polygons (shapely).
* 3D IoU — the rooms as prisms standing on the same floor (HorizonNet's evaluation)::

      3DIoU = I·min(h₁, h₂) / (A₁h₁ + A₂h₂ − I·min(h₁, h₂)),   I = area(P₁ ∩ P₂)

* corner count — vertices that turn by more than ``angle_tolerance_deg`` (collinear and
  repeated vertices are not corners).
* corner error — where both corner counts match: the mean distance between corresponding
  corners, both counter-clockwise, under the cyclic correspondence that minimises it.
* visible IoU — a property of the ground truth alone: the 2D IoU of the room with the part of
  its floor the camera (at the origin) sees past the walls (``visibility_polygon``). It is the
  score of a prediction that recovers every visible wall exactly and closes hidden parts along
  the sight lines, so 1 − visible IoU is the share of the task that needs inferring hidden walls.

A self-intersecting or degenerate polygon is never scored 0: ``check_polygon`` names what is
wrong, the metric functions raise ``InvalidPolygonError``, and ``score_layout`` reports an
invalid prediction in ``LayoutScore.invalid_reason``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.geometry.polygon import (
    DEFAULT_VISIBILITY_RAYS,
    orient_counterclockwise,
    points_in_polygon,
    visibility_polygon,
)

DEFAULT_ANGLE_TOLERANCE_DEG = 1.0
"""Vertices turning by less than this are not corners (``corner_count``)."""

_RELATIVE_SPREAD_EPS = 1e-9


class InvalidPolygonError(ValueError):
    """A polygon cannot be scored; ``reason`` is one of ``check_polygon``'s reasons."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class PolygonCheck:
    """Result of ``check_polygon``.

    Attributes:
        reason: None when valid, else "malformed" (not (K ≥ 3, 2)), "non_finite",
            "degenerate" (zero area) or "self_intersecting".
        detail: human-readable explanation ("" when valid).
    """

    reason: str | None
    detail: str = ""

    @property
    def valid(self) -> bool:
        return self.reason is None


@dataclass(frozen=True)
class LayoutScore:
    """Scores of a predicted layout against the ground truth (see the module docstring).

    All score fields are None when the prediction is invalid; ``invalid_reason`` then says
    why. ``corner_error`` is also None when the corner counts differ.
    """

    iou_2d: float | None
    iou_3d: float | None
    corner_count_pred: int | None
    corner_count_true: int
    corner_error: float | None
    invalid_reason: str | None = None

    @property
    def valid(self) -> bool:
        return self.invalid_reason is None


def check_polygon(polygon: ArrayLike) -> PolygonCheck:
    """Say whether a polygon is simple with positive area, and if not, why."""
    p = np.asarray(polygon, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        return PolygonCheck("malformed", f"expected a (K ≥ 3, 2) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        return PolygonCheck("non_finite", "vertices contain NaN or infinity")
    spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    if spread[1] <= _RELATIVE_SPREAD_EPS * spread[0]:
        return PolygonCheck("degenerate", "the vertices are collinear or coincide (zero area)")
    shape = shapely.Polygon(p)
    if not shape.is_valid:
        return PolygonCheck("self_intersecting", shapely.is_valid_reason(shape))
    return PolygonCheck(None)


def _valid_shape(polygon: ArrayLike) -> shapely.Polygon:
    check = check_polygon(polygon)
    if not check.valid:
        raise InvalidPolygonError(str(check.reason), check.detail)
    return shapely.Polygon(np.asarray(polygon, dtype=np.float64))


def _areas(a: ArrayLike, b: ArrayLike) -> tuple[float, float, float]:
    """(area a, area b, area of a ∩ b)."""
    shape_a, shape_b = _valid_shape(a), _valid_shape(b)
    return shape_a.area, shape_b.area, shape_a.intersection(shape_b).area


def iou_2d(pred: ArrayLike, true: ArrayLike) -> float:
    """Floor-plan intersection over union.

    Raises:
        InvalidPolygonError: either polygon is malformed, degenerate or self-intersecting.
    """
    area_a, area_b, inter = _areas(pred, true)
    return inter / (area_a + area_b - inter)


def iou_3d(pred: ArrayLike, pred_height: float, true: ArrayLike, true_height: float) -> float:
    """Prism IoU of two rooms sharing the floor: I·min(h₁,h₂) / (A₁h₁ + A₂h₂ − I·min(h₁,h₂)).

    Raises:
        InvalidPolygonError: either polygon is invalid.
        ValueError: a height is not positive and finite.
    """
    for h in (pred_height, true_height):
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"layout heights must be positive and finite, got {h}")
    area_a, area_b, inter = _areas(pred, true)
    shared = inter * min(pred_height, true_height)
    return shared / (area_a * pred_height + area_b * true_height - shared)


def visible_iou_2d(polygon: ArrayLike, n_rays: int = DEFAULT_VISIBILITY_RAYS) -> float | None:
    """2D IoU of a room with the part of it seen from the origin (module docstring).

    Returns:
        In (0, 1]; None when the origin is not inside the polygon.

    Raises:
        InvalidPolygonError: the polygon is invalid.
    """
    _valid_shape(polygon)
    if not points_in_polygon(np.zeros(2), polygon):
        return None
    return iou_2d(visibility_polygon(polygon, n_rays=n_rays), polygon)


def corners(polygon: ArrayLike, angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG) -> NDArray[np.float64]:
    """The polygon's corners, counter-clockwise: repeated and near-collinear vertices dropped.

    Returns:
        (C, 2) float64.
    """
    p = orient_counterclockwise(polygon)
    p = p[np.any(p != np.roll(p, 1, axis=0), axis=1)]
    incoming, outgoing = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
    cross = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    dot = np.einsum("ij,ij->i", incoming, outgoing)
    turn = np.abs(np.arctan2(cross, dot))
    return p[turn > np.deg2rad(angle_tolerance_deg)]


def corner_count(polygon: ArrayLike, angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG) -> int:
    """Number of ``corners`` of the polygon."""
    return int(len(corners(polygon, angle_tolerance_deg)))


def corner_error(
    pred: ArrayLike, true: ArrayLike, angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG
) -> float | None:
    """Mean corner distance under the best cyclic correspondence; None if the counts differ.

    Returns:
        Mean Euclidean distance in the polygons' unit, or None.
    """
    a, b = corners(pred, angle_tolerance_deg), corners(true, angle_tolerance_deg)
    if len(a) != len(b) or len(a) == 0:
        return None
    shifts = np.arange(len(b))[:, None] + np.arange(len(b))[None, :]
    distances = np.linalg.norm(a[None, :, :] - b[shifts % len(b)], axis=2)  # (shift, corner)
    return float(distances.mean(axis=1).min())


def score_layout(
    pred_polygon: ArrayLike,
    pred_height: float,
    true_polygon: ArrayLike,
    true_height: float,
    angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG,
) -> LayoutScore:
    """All metrics of a prediction; an invalid prediction is reported, not scored.

    Raises:
        InvalidPolygonError: the ground-truth polygon is invalid.
    """
    _valid_shape(true_polygon)
    true_corners = corner_count(true_polygon, angle_tolerance_deg)
    check = check_polygon(pred_polygon)
    if not check.valid:
        return LayoutScore(None, None, None, true_corners, None, invalid_reason=f"{check.reason}: {check.detail}")
    return LayoutScore(
        iou_2d=iou_2d(pred_polygon, true_polygon),
        iou_3d=iou_3d(pred_polygon, pred_height, true_polygon, true_height),
        corner_count_pred=corner_count(pred_polygon, angle_tolerance_deg),
        corner_count_true=true_corners,
        corner_error=corner_error(pred_polygon, true_polygon, angle_tolerance_deg),
    )
