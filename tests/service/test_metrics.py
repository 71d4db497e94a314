"""Metrics on hand-computed polygons."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.metrics import (
    InvalidPolygonError,
    check_polygon,
    corner_count,
    corner_error,
    iou_2d,
    iou_3d,
    score_layout,
    visible_iou_2d,
)

UNIT = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
SHIFTED = UNIT + [0.5, 0.0]  # overlaps UNIT on [0.5, 1] × [0, 1]: I = 0.5, U = 1.5
BOW_TIE = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
L_SHAPE = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
CORRIDOR = np.array([[0, 0], [4, 0], [4, 4], [3, 4], [3, 1], [0, 1]], dtype=float) - 0.5
"""[0,4]×[0,1] ∪ [3,4]×[0,4] turning up at x = 3, moved so the camera (origin) is at (0.5, 0.5)."""


def test_visible_iou_by_hand() -> None:
    # Convex room: the camera sees all of it.
    assert visible_iou_2d(UNIT - 0.5) == pytest.approx(1.0, abs=1e-5)
    # L-shaped room seen from inside its corner square: every point is in sight.
    assert visible_iou_2d(L_SHAPE - 0.5) == pytest.approx(1.0, abs=1e-4)
    # Corridor: past the reflex corner (3, 1) the sight line y = 0.5 + 0.2 (x − 0.5) leaves a
    # triangle of the vertical arm in view (area ½ · 1 · 0.2); visible 4 + 0.1 of 7.
    assert visible_iou_2d(CORRIDOR) == pytest.approx(4.1 / 7.0, abs=1e-3)
    assert visible_iou_2d(UNIT + 5.0) is None
    with pytest.raises(InvalidPolygonError):
        visible_iou_2d(BOW_TIE - 0.5)


def test_iou_2d_of_offset_squares() -> None:
    assert iou_2d(UNIT, SHIFTED) == pytest.approx(1.0 / 3.0)
    assert iou_2d(UNIT, UNIT[::-1]) == pytest.approx(1.0)


def test_iou_3d_of_prisms_sharing_the_floor() -> None:
    # I·min(h) = 0.5·2 = 1; A₁h₁ + A₂h₂ = 2 + 3 = 5 → 1 / (5 − 1)
    assert iou_3d(UNIT, 2.0, SHIFTED, 3.0) == pytest.approx(0.25)
    # identical floors: 3DIoU = min(h)/max(h)
    assert iou_3d(L_SHAPE, 2.4, L_SHAPE, 3.0) == pytest.approx(0.8)


def test_invalid_heights_are_rejected() -> None:
    with pytest.raises(ValueError):
        iou_3d(UNIT, 0.0, UNIT, 2.0)


@pytest.mark.parametrize(
    ("polygon", "reason"),
    [
        (BOW_TIE, "self_intersecting"),
        (np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), "degenerate"),
        (np.array([[0.0, 0.0], [1.0, 0.0]]), "malformed"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]]), "non_finite"),
    ],
)
def test_bad_polygons_are_named_not_scored(polygon: np.ndarray, reason: str) -> None:
    assert check_polygon(polygon).reason == reason
    with pytest.raises(InvalidPolygonError) as caught:
        iou_2d(polygon, UNIT)
    assert caught.value.reason == reason
    score = score_layout(polygon, 2.0, UNIT, 2.0)
    assert not score.valid and score.invalid_reason.startswith(reason)
    assert score.iou_2d is None and score.iou_3d is None


def test_valid_polygon_check() -> None:
    check = check_polygon(L_SHAPE)
    assert check.valid and check.reason is None


def test_corner_count_ignores_collinear_and_repeated_vertices() -> None:
    noisy_square = np.array([[0, 0], [0.5, 0], [1, 0], [1, 0], [1, 1], [0.3, 1], [0, 1]], dtype=float)
    assert corner_count(noisy_square) == 4
    assert corner_count(L_SHAPE) == 6


def test_corner_error_matches_under_cyclic_shift_and_orientation() -> None:
    moved = np.roll(UNIT + [0.1, 0.0], 2, axis=0)[::-1]  # clockwise, starting elsewhere
    assert corner_error(moved, UNIT) == pytest.approx(0.1)
    assert corner_error(L_SHAPE, UNIT) is None


def test_score_layout_collects_everything() -> None:
    score = score_layout(SHIFTED, 3.0, UNIT, 2.0)
    assert score.valid
    assert score.iou_2d == pytest.approx(1.0 / 3.0)
    assert score.iou_3d == pytest.approx(0.25)
    assert (score.corner_count_pred, score.corner_count_true) == (4, 4)
    assert score.corner_error == pytest.approx(0.5)


def test_invalid_ground_truth_raises() -> None:
    with pytest.raises(InvalidPolygonError):
        score_layout(UNIT, 2.0, BOW_TIE, 2.0)
