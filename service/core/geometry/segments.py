"""Line segments of a panorama as great circles: the input of the upright alignment (``upright``).

``detect_segment_normals`` runs OpenCV's LSD on the 90° perspective faces of two cube maps 45°
apart in yaw (twelve faces), where straight world lines stay straight; ``band_segment_normals``
runs it once on the panorama's own band around the horizon, where a level camera sees vertical
lines as vertical image lines (the cheap input of ``upright.level_check``). Either returns each
segment's great-circle normal n = p × q / |p × q| of its endpoint rays p, q, and its length.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.geometry.equirect import pixel_to_xyz, xyz_to_pixel

WORKING_FACE = 192
"""Side (pixels) of each cube face the segments are detected on."""

MIN_SEGMENT_DEG = 2.5
"""Shorter segments are dropped (degrees subtended)."""

CUBE_YAWS = (0.0, 0.25 * np.pi)

BAND_ROWS = 256
"""Rows of the downscaled panorama ``band_segment_normals`` detects on (columns: twice)."""

BAND_DEG = 40.0
"""Half-height of that band about the horizon, degrees: where the walls' vertical edges are long."""


@lru_cache(maxsize=1)
def face_frames() -> NDArray[np.float64]:
    """(F, 3, 3): per face the camera-frame (right, down, forward) axes as rows; a cube per ``CUBE_YAWS``."""
    frames = []
    for yaw in CUBE_YAWS:
        right, ahead = np.array([np.cos(yaw), -np.sin(yaw), 0.0]), np.array([np.sin(yaw), np.cos(yaw), 0.0])
        for u0 in yaw + np.arange(4) * (0.5 * np.pi):
            frames.append([[np.cos(u0), -np.sin(u0), 0.0], [0.0, 0.0, 1.0], [np.sin(u0), np.cos(u0), 0.0]])
        frames.append([right, -ahead, [0.0, 0.0, 1.0]])  # looking down
        frames.append([right, ahead, [0.0, 0.0, -1.0]])  # looking up
    frames = np.asarray(frames)
    frames.setflags(write=False)
    return frames


def _face_points_to_rays(points_xy: NDArray, face_index: NDArray, face: int) -> NDArray[np.float64]:
    """Face pixel coordinates (..., 2) as (x, y), centres at integers, of faces ``face_index`` (...)
    → unit camera-frame rays (..., 3). Each face is a 90° pinhole of side ``face`` pixels."""
    scale = 2.0 / face
    local = np.stack(
        [
            (points_xy[..., 0] + 0.5) * scale - 1.0,
            (points_xy[..., 1] + 0.5) * scale - 1.0,
            np.ones(points_xy.shape[:-1]),
        ],
        axis=-1,
    )
    rays = np.einsum("...k,...kc->...c", local, face_frames()[face_index])
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


@lru_cache(maxsize=8)
def _face_tables(face: int, height: int, width: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` tables (F·face, face) float32 drawing the F faces stacked vertically."""
    count = len(face_frames())
    y, x = np.meshgrid(np.arange(face, dtype=np.float64), np.arange(face, dtype=np.float64), indexing="ij")
    xy = np.broadcast_to(np.stack([x, y], axis=-1), (count, face, face, 2))
    index = np.broadcast_to(np.arange(count)[:, None, None], (count, face, face))
    rows, cols = xyz_to_pixel(_face_points_to_rays(xy, index, face), height, width)
    rows = np.clip(rows, 0, height - 1)
    return cols.reshape(count * face, face).astype(np.float32), rows.reshape(count * face, face).astype(np.float32)


def detect_segment_normals(
    grey: NDArray[np.uint8], face: int = WORKING_FACE, equalize: bool = False
) -> tuple[NDArray, NDArray]:
    """LSD segments of the twelve cube faces (``face_frames``) of a grey panorama, as great circles.

    Args:
        grey: (H, W) uint8 equirectangular image.
        face: cube-face side in pixels; the panorama is first area-downscaled to about 2·face rows.
        equalize: apply CLAHE to the downscaled panorama first (for low-contrast images).

    Returns:
        normals (N, 3) float64 unit great-circle normals (camera frame) and lengths (N,) float64,
        the angle each segment subtends, radians; segments under ``MIN_SEGMENT_DEG`` are dropped.
    """
    if grey.shape[0] > 2 * face:
        grey = cv2.resize(grey, (4 * face, 2 * face), interpolation=cv2.INTER_AREA)
    if equalize:
        grey = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(4, 8)).apply(grey)
    map_cols, map_rows = _face_tables(face, grey.shape[0], grey.shape[1])
    faces = cv2.remap(grey, map_cols, map_rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    found, index = [], []
    for k, lines in enumerate(_detect_faces(faces.reshape(-1, face, face))):
        if lines is not None:
            found.append(lines.reshape(-1, 4).astype(np.float64))
            index.append(np.full(len(found[-1]), k))
    if not found:
        return np.zeros((0, 3)), np.zeros(0)
    # OpenCV's LSD (scale 0.8) reports coordinates 1/8 pixel short of pixel-centre coordinates.
    ends = np.concatenate(found).reshape(-1, 2, 2) + 0.125
    return _great_circles(_face_points_to_rays(ends, np.concatenate(index)[:, None], face))


def _detect_faces(faces: NDArray[np.uint8]) -> list[NDArray | None]:
    """LSD lines (n, 1, 4) float32, or None, of each (F, face, face) face, in face order.

    OpenCV's LSD runs on one thread and releases the GIL, so with ``cv2.getNumThreads()`` ≥ 2
    (the CLI and Python API; the service sets 1 per inference) the faces are split between two
    threads, each with its own detector: the same lines, and the whole estimate 19–29 % faster on an
    AVX2 EPYC (``bench/bench_alignment.py --cv2-threads 1 2``)."""
    workers = min(2, cv2.getNumThreads(), len(faces))

    def detect(block: NDArray[np.uint8]) -> list[NDArray | None]:
        detector = cv2.createLineSegmentDetector()
        return [detector.detect(np.ascontiguousarray(one))[0] for one in block]

    if workers < 2:
        return detect(faces)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        blocks = list(pool.map(detect, np.array_split(faces, workers)))
    return [lines for block in blocks for lines in block]


def band_segment_normals(grey: NDArray[np.uint8]) -> tuple[NDArray, NDArray]:
    """LSD segments of the band within ``BAND_DEG`` of the horizon of a grey panorama, as great circles.

    The panorama is area-downscaled to ``BAND_ROWS`` rows first. Returns normals (N, 3) and
    lengths (N,) as ``detect_segment_normals`` does; on a 512×1024 input about a sixth of its cost.
    """
    if grey.shape[0] > BAND_ROWS:
        grey = cv2.resize(grey, (2 * BAND_ROWS, BAND_ROWS), interpolation=cv2.INTER_AREA)
    height, width = grey.shape
    top = int(round(height * (0.5 - BAND_DEG / 180.0)))
    lines = cv2.createLineSegmentDetector().detect(np.ascontiguousarray(grey[top : height - top]))[0]
    if lines is None:
        return np.zeros((0, 3)), np.zeros(0)
    ends = lines.reshape(-1, 2, 2).astype(np.float64) + 0.125  # LSD's 1/8-pixel offset, as on the faces
    return _great_circles(pixel_to_xyz(ends[..., 1] + top, ends[..., 0], height, width))


def _great_circles(rays: NDArray) -> tuple[NDArray, NDArray]:
    """(N, 2, 3) endpoint rays → unit normals (M, 3) and lengths (M,) of the segments ≥ ``MIN_SEGMENT_DEG``."""
    cross = np.cross(rays[:, 0], rays[:, 1])
    sine = np.linalg.norm(cross, axis=1)
    lengths = np.arctan2(sine, np.einsum("nc,nc->n", rays[:, 0], rays[:, 1]))
    keep = lengths >= np.radians(MIN_SEGMENT_DEG)
    return cross[keep] / sine[keep, None], lengths[keep]
