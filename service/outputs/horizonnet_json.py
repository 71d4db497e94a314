"""HorizonNet interchange: its inference JSON and its ``label_cor`` corner text.

Both describe the room by K wall–wall corners, each a pair of image points in one column:
the corner on the ceiling–wall line, then the one on the floor–wall line. Pairs follow the
floor polygon clockwise seen from above (increasing column, HorizonNet's order), starting at
the corner of the smallest column; for a room whose walls all face the camera that is
ascending column order, and a hidden corner keeps its place along the polygon. Pixel
centres follow the paper's convention (``seg2reg.service.core.geometry.equirect``), which is
HorizonNet's: u = ((x + 0.5)/W − 0.5)·2π, v = ((y + 0.5)/H − 0.5)·π for a pixel
position (x, y) of a W × H image, origin top-left.

``label_cor`` (``label_cor/<stem>.txt`` of HorizonNet-format datasets, read by
``seg2reg.data.horizonnet_folders``)
    one ``x y`` line per point, pixels of the W × H image, ceiling then floor per corner.

Inference JSON (what HorizonNet's ``inference.py`` writes, ``layout_viewer.py`` and
``eval_general.py`` read)
    ``{"z0": 50.0, "z1": z_floor, "uv": [[x/W, y/H], ...]}``: ``uv`` the same 2·K points
    normalised by the image size, ceiling first in each pair. ``z0`` and ``z1`` are the
    heights of the ceiling and floor planes **above** the camera (z up) in HorizonNet's
    arbitrary units: the ceiling is fixed at z0 = 50, so the floor is
    z1 = −50 · camera_height / (layout_height − camera_height) < 0. Metres follow from a
    known camera height h as z · h / |z1|.

Neither format carries a metric scale: the corners are angles, and the writers here take
the ``Layout`` in metres only to place them.

A layout made from a levelled panorama (``Layout.alignment_applied``) is in the gravity-aligned
frame; its corners are placed there and mapped back to the input image's pixels
(``geometry.rectify.aligned_to_input_pixels``), so they sit on the tilted panorama as given. A
pair then no longer shares one column, which HorizonNet's format assumes (it expects upright
panoramas, and ``seg2reg.data.horizonnet_folders`` refuses such a pair): to build a dataset from tilted
panoramas, level them first or predict with ``align="off"``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.geometry.rectify import aligned_to_input_pixels
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs._common import canonical_layout
from seg2reg.service.outputs.record import Companion, OutputFormat, OutputSource

HORIZONNET_CEILING_Z = 50.0
"""``z0`` of HorizonNet's inference JSON: the ceiling plane's height above the camera."""


@dataclass(frozen=True)
class CornerLabel:
    """Corner pixel pairs of one ``label_cor`` file.

    Attributes:
        ceiling: (K, 2) float64 (x, y) pixels of the ceiling corners, polygon order.
        floor: (K, 2) float64 (x, y) pixels of the floor corners, same order.
    """

    ceiling: NDArray[np.float64]
    floor: NDArray[np.float64]


def layout_to_corners(polygon: NDArray[np.float64], layout_height: float, width: int, height: int) -> CornerLabel:
    """Floor polygon (K, 2) canonical units + layout height → corner pixels, in increasing column order.

    The polygon is traversed clockwise (increasing column, HorizonNet's order), starting at
    the corner with the smallest column.
    """
    clockwise = orient_counterclockwise(polygon)[::-1]
    u = equirect.xy_to_u(clockwise)
    cols = equirect.u_to_col(u, width)
    clockwise, cols = np.roll(clockwise, -int(np.argmin(cols)), axis=0), np.roll(cols, -int(np.argmin(cols)))
    r = np.hypot(clockwise[:, 0], clockwise[:, 1])
    floor_rows = equirect.v_to_row(equirect.plane_distance_to_v(r, equirect.CANONICAL_CAMERA_HEIGHT), height)
    ceiling_z = equirect.CANONICAL_CAMERA_HEIGHT - layout_height
    ceiling_rows = equirect.v_to_row(equirect.plane_distance_to_v(r, ceiling_z), height)
    return CornerLabel(ceiling=np.stack([cols, ceiling_rows], 1), floor=np.stack([cols, floor_rows], 1))


def layout_corners(layout: Layout, width: int, height: int) -> CornerLabel:
    """The corner pixels of a ``Layout`` (metres) in a ``width`` × ``height`` panorama.

    With ``layout.alignment_applied`` they are the input panorama's pixels (the corners placed in
    the aligned frame, then mapped back; the order stays the aligned one).
    """
    polygon, layout_height = canonical_layout(layout)
    corners = layout_to_corners(polygon, layout_height, width, height)
    if not layout.alignment_applied or layout.alignment is None:
        return corners
    rotation = layout.alignment.rotation

    def to_input(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return aligned_to_input_pixels(xy[:, ::-1], rotation, height, width)[:, ::-1]

    return CornerLabel(ceiling=to_input(corners.ceiling), floor=to_input(corners.floor))


def format_label_cor(corners: CornerLabel) -> str:
    """``label_cor`` text: ``x y`` per line (4 decimals), ceiling then floor per corner, newline-terminated."""
    lines = []
    for (cx, cy), (fx, fy) in zip(corners.ceiling, corners.floor):
        lines += [f"{cx:.4f} {cy:.4f}", f"{fx:.4f} {fy:.4f}"]
    return "\n".join(lines) + "\n"


def label_cor_text(layout: Layout, width: int, height: int) -> str:
    """The ``label_cor`` file of ``layout`` for a ``width`` × ``height`` panorama (see the module docstring)."""
    return format_label_cor(layout_corners(layout, width, height))


def inference_document(layout: Layout, width: int, height: int) -> dict[str, Any]:
    """HorizonNet's inference JSON as a dict: ``z0`` = 50, ``z1`` < 0, ``uv`` (2·K, 2) normalised.

    Args:
        layout: the room, metres; its height must exceed the camera height.
        width, height: the panorama's size, pixels (the half-pixel convention depends on it).

    Raises:
        InvalidParameterError: the ceiling is not above the camera (z1 would be undefined).
    """
    above_camera = layout.layout_height - layout.camera_height
    if not above_camera > 0:
        raise InvalidParameterError(
            f"the ceiling ({layout.layout_height:.3f} m) must be above the camera ({layout.camera_height:.3f} m)"
        )
    corners = layout_corners(layout, width, height)
    points = np.stack([corners.ceiling, corners.floor], axis=1).reshape(-1, 2) / np.array([width, height])
    return {
        "z0": HORIZONNET_CEILING_Z,
        "z1": -HORIZONNET_CEILING_Z * layout.camera_height / above_camera,
        "uv": [[float(u), float(v)] for u, v in points],
    }


def inference_json(layout: Layout, width: int, height: int) -> str:
    """``inference_document`` as JSON text, newline-terminated."""
    return json.dumps(inference_document(layout, width, height)) + "\n"


def _inference_json(layout: Layout, source: OutputSource) -> str:
    return inference_json(layout, *source.pixel_size())


def _label_cor(layout: Layout, source: OutputSource) -> str:
    return label_cor_text(layout, *source.pixel_size())


FORMAT = OutputFormat(
    "horizonnet",
    "application/json",
    ".json",
    _inference_json,
    "HorizonNet's inference JSON, plus label_cor/<stem>.txt beside it",
    needs_size=True,
    negotiable=False,
    document=True,
    companion=Companion("label_cor", ".txt", _label_cor),
)
"""HorizonNet's JSON shares its media type with the layout JSON, so only the ``format`` field asks for it."""
