"""``draw_layout`` puts its lines on the exact boundary rows, across the column-0/W seam."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.data.overlay import default_thickness, draw_layout
from seg2reg.service.core.geometry.layout_maps import boundary_rows

H, W = 128, 256
# A room whose wall–floor line crosses the seam (column 0 = W looks along −y) at an angle.
ROOM = np.array([[-2.0, -1.0], [2.5, -1.5], [3.0, 2.0], [-1.5, 2.5]])


def drawn_mask(canvas: np.ndarray) -> np.ndarray:
    return canvas[..., 1] > 60


def test_lines_follow_boundary_rows_and_cross_the_seam() -> None:
    canvas = draw_layout(np.zeros((H, W, 3), np.uint8), ROOM, 2.8, thickness=1, draw_corners=False)
    ceiling_rows, floor_rows = boundary_rows(ROOM, 2.8, H, W)
    mask = drawn_mask(canvas)
    for half, rows in ((slice(H // 2, H), floor_rows), (slice(0, H // 2), ceiling_rows)):
        offset = half.start
        for col in range(W):
            drawn = np.flatnonzero(mask[half, col]) + offset
            assert drawn.size, f"column {col} has no line"
            assert np.abs(drawn - rows[col]).min() <= 1.0, f"column {col}: line at {drawn}, boundary {rows[col]:.2f}"
    # Nothing drawn on the wall band between the two boundaries, away from them.
    wall = (np.arange(H)[:, None] > ceiling_rows[None, :] + 2) & (np.arange(H)[:, None] < floor_rows[None, :] - 2)
    assert not np.any(mask & wall)


def test_corners_are_vertical_segments_and_input_is_untouched() -> None:
    image = np.zeros((H, W, 3), np.uint8)
    with_corners = drawn_mask(draw_layout(image, ROOM, 2.8, thickness=1))
    without = drawn_mask(draw_layout(image, ROOM, 2.8, thickness=1, draw_corners=False))
    assert not image.any()
    extra_cols = np.flatnonzero((with_corners & ~without).sum(axis=0) > 10)
    corner_cols = (np.arctan2(ROOM[:, 0], ROOM[:, 1]) / (2 * np.pi) + 0.5) * W - 0.5
    assert all(np.abs(extra_cols[:, None] - corner_cols[None, :]).min(axis=1) <= 1.5)
    assert len(np.unique(np.round(corner_cols))) == 4 and extra_cols.size >= 4


def test_occluded_corner_gets_no_vertical_edge() -> None:
    occluded = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]])
    with_corners = drawn_mask(draw_layout(np.zeros((H, W, 3), np.uint8), occluded, 2.8, thickness=1))
    without = drawn_mask(draw_layout(np.zeros((H, W, 3), np.uint8), occluded, 2.8, thickness=1, draw_corners=False))
    hidden_col = int(round((np.arctan2(3.0, 1.0) / (2 * np.pi) + 0.5) * W - 0.5))
    assert not (with_corners & ~without)[:, hidden_col - 1 : hidden_col + 2].any()


def test_thickness_scales_with_width_and_bad_images_are_refused() -> None:
    assert [default_thickness(w) for w in (256, 512, 1024, 2048)] == [1, 1, 2, 4]
    thick = drawn_mask(draw_layout(np.zeros((512, 1024, 3), np.uint8), ROOM, 2.8, draw_corners=False))
    thin = drawn_mask(draw_layout(np.zeros((512, 1024, 3), np.uint8), ROOM, 2.8, thickness=1, draw_corners=False))
    assert thick.sum() > 1.5 * thin.sum()
    with pytest.raises(ValueError, match="uint8"):
        draw_layout(np.zeros((H, W), np.uint8), ROOM, 2.8)


def rotate_columns(polygon: np.ndarray, columns: int, width: int) -> np.ndarray:
    """Turn the room so that it appears ``columns`` pixels further right (azimuth + 2π·columns/W)."""
    angle = 2 * np.pi * columns / width
    r, u = np.hypot(polygon[:, 0], polygon[:, 1]), np.arctan2(polygon[:, 0], polygon[:, 1]) + angle
    return np.stack([r * np.sin(u), r * np.cos(u)], axis=1)


def test_drawing_commutes_with_rotation_across_the_seam() -> None:
    # A wall 0.4 from the camera: its floor line is steep where it crosses column 0 once turned.
    near_wall = np.array([[-3.0, -0.4], [3.0, -0.4], [3.0, 3.0], [-3.0, 3.0]])
    seam_crossing = rotate_columns(near_wall, W // 8, W)
    image = np.zeros((H, W, 3), np.uint8)
    reference = draw_layout(image, near_wall, 2.8, thickness=1, draw_corners=False)
    turned_back = np.roll(draw_layout(image, seam_crossing, 2.8, thickness=1, draw_corners=False), -(W // 8), axis=1)
    # Identical up to fixed-point rounding, also at column W − W/8, where the turned room's seam lands.
    assert np.abs(reference.astype(int) - turned_back.astype(int)).max() <= 8
    # A corner turned onto the seam itself (column −0.5 ≡ W − 0.5) is drawn on both borders.
    corner_col = (np.arctan2(*near_wall[0]) / (2 * np.pi) + 0.5) * W - 0.5
    on_seam = draw_layout(image, rotate_columns(near_wall, -0.5 - corner_col, W), 2.8, thickness=1)
    assert drawn_mask(on_seam)[H // 2 - 5 : H // 2 + 5, [0, W - 1]].all()
