"""The overlay PNG: a layout's floor and ceiling boundaries and its visible wall corners on the panorama.

``draw_layout`` draws on any (H, W, 3) image in canonical units (``seg2reg evaluate --viz``
and the loaders' checks use it through ``seg2reg.data.overlay``); ``render_overlay`` and
``overlay_png`` take a ``Layout`` in metres and the input panorama at its own resolution.
Lines are anti-aliased, sub-pixel exact and continuous across the column 0 / W seam.

A layout made from a levelled panorama (``Layout.alignment_applied``) lies in the gravity-aligned
frame; its lines are computed there (boundary rows per column, corner edges sampled as points),
and every point is taken to the input image's pixels (``geometry.rectify.aligned_to_input_pixels``),
so the overlay is drawn on the original, tilted panorama. Any other layout draws as before.
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import InvalidImageError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import boundary_rows
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection
from seg2reg.service.core.geometry.rectify import aligned_to_input_pixels
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs._common import canonical_layout, check_panorama
from seg2reg.service.outputs.record import OutputFormat

DEFAULT_COLOR = (0, 255, 0)
"""Line colour of the overlay PNG, RGB (green)."""

_SUBPIXEL_BITS = 4
_VISIBLE_CORNER_TOLERANCE = 1e-6


def default_thickness(width: int) -> int:
    """Line thickness in pixels for an image ``width`` wide: 1 px per 512 columns, at least 1."""
    return max(1, round(width / 512))


def _wrapped_polyline(rows: NDArray[np.float64], height: int, pad: int) -> list[NDArray[np.int32]]:
    """Per-column boundary rows (W,) → polylines in fixed-point pixels of a canvas padded by ``pad``.

    Column j's point sits at x = j + pad; ``pad`` columns repeated from the other side of the
    seam extend the line past both image borders, so cropping the padded canvas keeps the
    line continuous across column 0 / W. Columns without a finite row (no wall) break it.
    """
    width = len(rows)
    cols = np.arange(-pad, width + pad)
    xs = (cols + pad).astype(np.float64)
    ys = rows[cols % width]
    finite = np.isfinite(ys) & (ys > -height) & (ys < 2 * height)
    scale = 1 << _SUBPIXEL_BITS
    points = np.round(np.stack([xs, np.where(finite, ys, 0.0)], axis=1) * scale)
    breaks = np.flatnonzero(np.diff(finite.astype(np.int8)) != 0) + 1
    pieces = np.split(np.arange(len(xs)), breaks)
    return [points[p].astype(np.int32) for p in pieces if finite[p[0]] and len(p) > 1]


def _visible_corners(polygon: NDArray[np.float64]) -> NDArray[np.float64]:
    """Polygon vertices (V, 2) that the camera sees (no wall in front of them)."""
    distance = np.hypot(polygon[:, 0], polygon[:, 1])
    directions = polygon / distance[:, None]
    hit, _ = ray_polygon_intersection(directions * (1.0 - _VISIBLE_CORNER_TOLERANCE), polygon)
    return polygon[hit >= distance * (1.0 - 1e-4)]


def _corner_segments(polygon: NDArray[np.float64], layout_height: float, height: int, width: int, pad: int) -> list:
    """Vertical wall–wall edges ((x, y_ceiling), (x, y_floor)), fixed-point pixels of the padded canvas.

    Each visible corner is drawn at x = col + pad and at its copies one width to either side,
    which the drawing clips unless the corner sits next to the seam.
    """
    corners = _visible_corners(polygon)
    u = equirect.xy_to_u(corners)
    r = np.hypot(corners[:, 0], corners[:, 1])
    cols = equirect.u_to_col(u, width) + pad
    top = equirect.v_to_row(equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT - layout_height), height)
    bottom = equirect.v_to_row(equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT), height)
    scale = 1 << _SUBPIXEL_BITS
    segments = []
    for x, y0, y1 in zip(cols, top, bottom):
        for copy in (x - width, x, x + width):
            segments.append(
                ((int(round(copy * scale)), int(round(y0 * scale))), (int(round(copy * scale)), int(round(y1 * scale))))
            )
    return segments


def _corner_edges(polygon: NDArray[np.float64], layout_height: float, height: int, width: int) -> list:
    """Per visible corner, its vertical edge as (n, 2) (row, column) points of the H × W panorama,
    ceiling to floor, about one per row (a straight column in this frame; a curve once rotated)."""
    corners = _visible_corners(polygon)
    cols = equirect.u_to_col(equirect.xy_to_u(corners), width)
    r = np.hypot(corners[:, 0], corners[:, 1])
    top = equirect.v_to_row(equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT - layout_height), height)
    bottom = equirect.v_to_row(equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT), height)
    edges = []
    for col, y0, y1 in zip(cols, top, bottom):
        if np.isfinite(y0) and np.isfinite(y1):
            rows = np.linspace(y0, y1, max(2, int(np.ceil(abs(y1 - y0))) + 1))
            edges.append(np.stack([rows, np.full_like(rows, col)], axis=1))
    return edges


def _rotated_polylines(
    points_ij: NDArray[np.float64], rotation: ArrayLike, height: int, width: int, pad: int
) -> list[NDArray[np.int32]]:
    """Points (N, 2) (row, column) of one curve in the aligned panorama, non-finite rows breaking
    it → its polylines in the input panorama, fixed-point pixels of a canvas padded by ``pad``.

    Each finite run is mapped with ``aligned_to_input_pixels``. Where consecutive mapped points'
    columns differ by more than W / 2 the curve crossed the u seam: the run is unwrapped there
    (the later points shifted by ±W) so that it stays one continuous line, and it is drawn once
    per shift k·W that brings part of it onto the canvas (the drawing clips the rest).
    """
    rows = points_ij[:, 0]
    finite = np.isfinite(rows) & (rows > -height) & (rows < 2 * height) & np.isfinite(points_ij[:, 1])
    breaks = np.flatnonzero(np.diff(finite.astype(np.int8)) != 0) + 1
    scale = 1 << _SUBPIXEL_BITS
    lines = []
    for piece in np.split(np.arange(len(rows)), breaks):
        if not finite[piece[0]] or len(piece) < 2:
            continue
        mapped = aligned_to_input_pixels(points_ij[piece], rotation, height, width)
        step = np.diff(mapped[:, 1])
        step -= width * np.round(step / width)  # a jump across the seam becomes the short way round
        cols = mapped[0, 1] + np.concatenate([[0.0], np.cumsum(step)])
        low = int(np.floor((-pad - cols.max()) / width))
        high = int(np.ceil((width + pad - cols.min()) / width))
        for shift in range(low, high + 1):
            xy = np.stack([cols + shift * width + pad, mapped[:, 0]], axis=1)
            if xy[:, 0].max() >= 0 and xy[:, 0].min() <= width + 2 * pad:
                lines.append(np.round(xy * scale).astype(np.int32))
    return lines


def _draw_rotated(
    canvas: NDArray[np.uint8],
    polygon: NDArray[np.float64],
    layout_height: float,
    rotation: ArrayLike,
    color: tuple[int, int, int],
    thickness: int,
    pad: int,
    draw_corners: bool,
) -> None:
    """``draw_layout``'s lines of a layout in the aligned frame, drawn on the padded input canvas."""
    height, width = canvas.shape[0], canvas.shape[1] - 2 * pad
    columns = np.arange(width + 1, dtype=np.float64)  # column W closes the loop (it is column 0 again)
    for rows in boundary_rows(polygon, layout_height, height, width):
        curve = np.stack([rows[np.arange(width + 1) % width], columns], axis=1)
        cv2.polylines(
            canvas,
            _rotated_polylines(curve, rotation, height, width, pad),
            False,
            color,
            thickness,
            cv2.LINE_AA,
            _SUBPIXEL_BITS,
        )
    if draw_corners:
        edges = [
            line
            for edge in _corner_edges(polygon, layout_height, height, width)
            for line in _rotated_polylines(edge, rotation, height, width, pad)
        ]
        cv2.polylines(canvas, edges, False, color, thickness, cv2.LINE_AA, _SUBPIXEL_BITS)


def draw_layout(
    image: NDArray[np.uint8],
    polygon: ArrayLike,
    layout_height: float,
    color: tuple[int, int, int] = (0, 255, 0),
    *,
    thickness: Optional[int] = None,
    draw_corners: bool = True,
    rotation: Optional[ArrayLike] = None,
) -> NDArray[np.uint8]:
    """Draw the ceiling–wall and floor–wall boundaries of a layout on a copy of ``image``.

    Args:
        image: (H, W, 3) uint8 equirectangular panorama, W = 2H (any channel order; ``color``
            is written in the same order).
        polygon: (K, 2) floor polygon, paper frame, canonical units (camera 1.6 above the floor).
        layout_height: floor-to-ceiling distance, canonical units.
        color: line colour, one value per channel.
        thickness: line width in pixels; default ``default_thickness(W)``.
        draw_corners: also draw the vertical wall–wall edge at every corner the camera sees.
        rotation: (3, 3) from ``image``'s camera frame to the frame of ``polygon`` (an upright
            alignment's ``rotation``): the lines are computed in that frame and drawn at the
            ``image`` pixels showing them. None: the layout is in ``image``'s own frame.

    Returns:
        (H, W, 3) uint8, a new image.
    """
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    height, width = image.shape[:2]
    polygon = np.asarray(polygon, dtype=np.float64)
    thickness = default_thickness(width) if thickness is None else thickness
    pad = thickness + 2
    canvas = np.ascontiguousarray(np.concatenate([image[:, width - pad :], image, image[:, :pad]], axis=1))
    if rotation is not None:
        _draw_rotated(canvas, polygon, layout_height, rotation, color, thickness, pad, draw_corners)
        return np.ascontiguousarray(canvas[:, pad : pad + width])
    for rows in boundary_rows(polygon, layout_height, height, width):
        lines = _wrapped_polyline(rows, height, pad)
        cv2.polylines(canvas, lines, False, color, thickness, cv2.LINE_AA, _SUBPIXEL_BITS)
    if draw_corners:
        for start, end in _corner_segments(polygon, layout_height, height, width, pad):
            cv2.line(canvas, start, end, color, thickness, cv2.LINE_AA, _SUBPIXEL_BITS)
    return np.ascontiguousarray(canvas[:, pad : pad + width])


def render_overlay(
    layout: Layout,
    panorama: NDArray[np.uint8],
    *,
    color: tuple[int, int, int] = DEFAULT_COLOR,
    thickness: Optional[int] = None,
    draw_corners: bool = True,
) -> NDArray[np.uint8]:
    """The layout's boundaries (and wall corners) drawn on a copy of the panorama.

    Args:
        layout: the room, metres (its camera height converts it to the image's angles); with
            ``alignment_applied`` its lines are mapped from the aligned frame onto ``panorama``.
        panorama: (H, W, 3) uint8 RGB, the input image at its own resolution.
        color: RGB line colour.
        thickness: line width in pixels; default ``default_thickness(W)``.
        draw_corners: also draw the vertical edge at every wall corner the camera sees.

    Returns:
        (H, W, 3) uint8 RGB, a new image.

    Raises:
        InvalidImageError: ``panorama`` is not an (H, W, 3) uint8 array.
    """
    polygon, height = canonical_layout(layout)
    rotation = layout.alignment.rotation if layout.alignment_applied and layout.alignment is not None else None
    return draw_layout(
        check_panorama(panorama),
        polygon,
        height,
        color,
        thickness=thickness,
        draw_corners=draw_corners,
        rotation=rotation,
    )


def overlay_png(layout: Layout, panorama: NDArray[np.uint8], **style: object) -> bytes:
    """``render_overlay`` encoded as PNG bytes (``style``: its keyword arguments)."""
    rgb = render_overlay(layout, panorama, **style)  # type: ignore[arg-type]
    ok, buffer = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image as PNG
        raise InvalidImageError("OpenCV could not encode the overlay as PNG")
    return buffer.tobytes()


FORMAT = OutputFormat.on_panorama(
    "overlay", "image/png", ".overlay.png", overlay_png, "Boundaries drawn on the panorama, PNG"
)
