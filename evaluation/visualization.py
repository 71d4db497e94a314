"""Pictures of predicted vs ground-truth layouts for ``seg2reg evaluate --viz``."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.data.overlay import draw_layout
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.layout import Layout

TRUE_COLOR = (0, 200, 0)
SECONDARY_COLOR = (230, 40, 40)
PRIMARY_COLOR = (60, 120, 255)
"""RGB colours: ground truth green, merged prediction red, primary-only prediction blue."""

_TOP_VIEW_MARGIN = 0.08
"""Fraction of the top-view canvas left empty around the polygons."""


def draw_top_view(
    polygons: Sequence[tuple[ArrayLike, tuple[int, int, int]]], size: int = 512, cameras: Optional[ArrayLike] = None
) -> NDArray[np.uint8]:
    """Floor plans seen from above (x right, y up), camera at the origin as a black dot.

    Args:
        polygons: (polygon (K, 2), RGB colour) pairs, all in the same units.
        size: canvas side, pixels.
        cameras: (N, 2) secondary camera positions drawn as small grey dots.

    Returns:
        (size, size, 3) uint8 RGB.
    """
    canvas = np.full((size, size, 3), 255, dtype=np.uint8)
    points = np.concatenate([np.asarray(p, dtype=np.float64) for p, _ in polygons] + [np.zeros((1, 2))])
    extent = max(float(np.abs(points).max()), 1e-6)
    scale = size * (0.5 - _TOP_VIEW_MARGIN) / extent

    def to_pixels(xy: ArrayLike) -> NDArray[np.int32]:
        xy = np.asarray(xy, dtype=np.float64)
        return np.round(np.stack([size / 2 + xy[:, 0] * scale, size / 2 - xy[:, 1] * scale], axis=1)).astype(np.int32)

    for polygon, color in polygons:
        cv2.polylines(canvas, [to_pixels(polygon)], True, color, 2, cv2.LINE_AA)
    if cameras is not None and len(np.asarray(cameras)):
        for x, y in to_pixels(cameras):
            cv2.circle(canvas, (int(x), int(y)), 2, (150, 150, 150), -1)
    cv2.circle(canvas, (size // 2, size // 2), 4, (0, 0, 0), -1)
    return canvas


def _safe_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "sample"


def write_visualisation(out_dir: Path, sample: LayoutSample, layouts: dict[str, Optional[Layout]]) -> list[Path]:
    """Write ``<name>_pano.jpg`` (boundaries on the panorama) and ``<name>_top.png``.

    ``layouts`` maps "primary"/"secondary" to layouts in canonical units (camera 1.6), or
    None where the engine found no room. Returns the written paths.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    pano = draw_layout(sample.image, sample.floor_polygon, sample.layout_height, TRUE_COLOR)
    top = [(sample.floor_polygon, TRUE_COLOR)]
    secondary = layouts.get("secondary")
    primary = layouts.get("primary")
    if primary is not None:
        top.append((primary.floor_polygon, PRIMARY_COLOR))
    if secondary is not None:
        # A rendered polygon has hundreds of vertices: draw its boundaries, not a line per vertex.
        pano = draw_layout(pano, secondary.floor_polygon, secondary.layout_height, SECONDARY_COLOR, draw_corners=False)
        top.append((secondary.floor_polygon, SECONDARY_COLOR))
    cameras = None if secondary is None else secondary.secondary_cameras
    stem = _safe_stem(sample.name)
    pano_path, top_path = out_dir / f"{stem}_pano.jpg", out_dir / f"{stem}_top.png"
    cv2.imwrite(str(pano_path), cv2.cvtColor(pano, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(top_path), cv2.cvtColor(draw_top_view(top, cameras=cameras), cv2.COLOR_RGB2BGR))
    return [pano_path, top_path]
