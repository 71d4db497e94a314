"""The HorizonNet-style baseline's post-processing: boundary latitudes + corner probability → ``Layout``.

The network (``seg2reg.model.decoders.horizonnet``) predicts, per image column, the latitude of
the ceiling–wall boundary v_c and of the floor–wall boundary v_f (radians, positive downward,
``equirect``) and the probability that a wall–wall corner stands in that column (Sun et al.,
"HorizonNet", CVPR 2019).

Post-processing (``horizonnet_to_layout``), HorizonNet's way in its essentials:

1. **floor points** — each column's floor boundary meets the floor plane z = +1.6 at the horizon
   depth r_f = 1.6 / tan v_f (``v_to_plane_distance``); columns whose boundary lies at or above
   the horizon see no wall (depth clamped to ``FAR_CANONICAL``; more than half: no room).
2. **height** — the ceiling boundary above the floor point: the ceiling is r_f · tan(−v_c) above
   the camera, so h = 1.6 + median over the columns (HorizonNet's ``np_refine_by_fix_z`` takes
   the median too). The same ratio gives the Seg2Reg engine's ``plane_agreement``: the IoU of the
   floor-boundary and the scaled ceiling-boundary polygons, two independent reads of the room.
3. **corners** — peaks of the corner probability: local maxima of a circular window of
   ``CORNER_WINDOW_FRACTION`` · W columns above ``CORNER_MIN_PROBABILITY`` (HorizonNet's
   ``find_N_peaks`` defaults); with fewer than four, the four strongest local maxima (HorizonNet
   falls back to a cuboid likewise).
4. **walls** — between consecutive peaks, a straight wall fitted (total least squares) to the
   floor points of the columns between them, ``WALL_MARGIN`` columns from each corner left out;
   consecutive walls meet at their crossing. Walls closer to parallel than ``MIN_CORNER_DEG``, or
   crossing away from their peak's column, meet along the peak's sight line instead: an
   occlusion step, two vertices on that ray.
5. **polygon** — the vertices in column order, through the Seg2Reg engine's simplification and,
   with ``polygon="walls"``, its wall fit (Manhattan where the evidence supports it).

Simplified against HorizonNet's own post-processing (``misc/post_proc.py``): HorizonNet fits
every wall as axis-aligned (Manhattan, x = const or y = const, by voting over the segment's floor
and ceiling points both) and alternates their orientations to place occluded walls; here walls
take any direction, are fitted to the floor points only, occlusions become a step along the sight
line, and Manhattan regularity is optional (``polygon="walls"``). Its corner-column refinement and
the gradient-ascent optimisation of other codebases are not done.

Like the other column decoder: no secondary cameras (``columns``), ``plan_source`` is "floor".
"""

from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter1d

from seg2reg.service.core.decoders import columns
from seg2reg.service.core.decoders.record import NetworkOutputs, OutputSpec, RuntimeDecoder
from seg2reg.service.core.errors import InvalidDensityError, NoValidLayoutError
from seg2reg.service.core.geometry import equirect, raymarch
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.core.options import LayoutOptions, checked_options

NAME = "horizonnet"

CORNER_MIN_PROBABILITY = 0.05
"""A corner peak must exceed this probability (HorizonNet's ``min_v``)."""

CORNER_WINDOW_FRACTION = 0.025
"""Width of the peak window, a fraction of W (HorizonNet: ``r = round(W · 0.05 / 2)`` columns)."""

FALLBACK_CORNERS = 4
"""With fewer peaks than this, the strongest local maxima make a cuboid (four corners)."""

WALL_MARGIN = 1
"""Columns next to each corner left out of a wall's fit (they may see the neighbouring wall)."""

MIN_CORNER_DEG = 15.0
"""Consecutive walls turning by less than this meet along the sight line, not at their crossing."""

Line = tuple[NDArray[np.float64], NDArray[np.float64]]
"""A wall line: (a point on it, its unit direction), canonical floor-plan units."""


def corner_peaks(probability: NDArray[np.float64]) -> NDArray[np.int64]:
    """Columns of the corner peaks, increasing (module docstring, step 3).

    Args:
        probability: (W,) corner probability per column.

    Returns:
        (P,) int64 column indices; fewer than 3 only when the signal has fewer local maxima.
    """
    width = len(probability)
    size = max(3, round(CORNER_WINDOW_FRACTION * width))
    local_max = probability >= maximum_filter1d(probability, size=size, mode="wrap")
    plateau = np.roll(local_max, 1) & (probability == np.roll(probability, 1))
    candidates = np.flatnonzero(local_max & ~plateau)  # one column per flat top
    peaks = candidates[probability[candidates] > CORNER_MIN_PROBABILITY]
    if len(peaks) < FALLBACK_CORNERS:
        peaks = candidates[np.argsort(-probability[candidates], kind="stable")[:FALLBACK_CORNERS]]
    return np.sort(peaks)


def _fit_line(points: NDArray[np.float64]) -> Optional[Line]:
    """Total-least-squares line of (N ≥ 2, 2) points, None when they coincide."""
    centre = points.mean(axis=0)
    _, singular, vt = np.linalg.svd(points - centre, full_matrices=False)
    return (centre, vt[0]) if singular[0] > 1e-12 else None


def _wall_lines(points: NDArray[np.float64], peaks: NDArray[np.int64]) -> list[Optional[Line]]:
    """Line i fits the columns strictly between peaks i and i + 1 (circularly), or None (< 2 columns)."""
    width = len(points)
    lines = []
    for start, end in zip(peaks, np.roll(peaks, -1)):
        inner = (int(end) - int(start) - 1) % width
        margin = WALL_MARGIN if inner - 2 * WALL_MARGIN >= 2 else 0
        cols = (start + 1 + margin + np.arange(inner - 2 * margin)) % width
        lines.append(_fit_line(points[cols]) if len(cols) >= 2 else None)
    return lines


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _ray_hit(line: Line, ray: NDArray[np.float64]) -> Optional[NDArray[np.float64]]:
    """Where the camera's sight line along the unit ``ray`` meets ``line`` (in front, within far)."""
    centre, direction = line
    denominator = _cross(ray, direction)
    if abs(denominator) < 1e-12:
        return None
    t = _cross(centre, direction) / denominator
    return ray * t if 0 < t <= raymarch.FAR_CANONICAL else None


def _corner(
    before: Optional[Line], after: Optional[Line], ray: NDArray[np.float64], fallback: NDArray[np.float64], slack: float
) -> list[NDArray[np.float64]]:
    """The vertex (or the two vertices of an occlusion step) where wall ``before`` meets wall ``after``
    at the peak whose sight line is ``ray`` (module docstring, step 4)."""
    if before is not None and after is not None:
        turn = _cross(before[1], after[1])
        if abs(turn) >= math.sin(math.radians(MIN_CORNER_DEG)):
            crossing = before[0] + before[1] * (_cross(after[0] - before[0], after[1]) / turn)
            offset = math.atan2(_cross(ray, crossing), float(np.dot(ray, crossing)))
            if abs(offset) <= slack and float(np.hypot(*crossing)) <= raymarch.FAR_CANONICAL:
                return [crossing]
    hits = [hit for line in (before, after) if line is not None and (hit := _ray_hit(line, ray)) is not None]
    return hits or [fallback]


def _valid(polygon: NDArray[np.float64]) -> bool:
    if len(polygon) < 3:
        return False
    shape = shapely.Polygon(polygon)
    return bool(shape.is_valid and shape.area > 0 and shape.contains(shapely.Point(0.0, 0.0)))


def corner_polygon(points: NDArray[np.float64], peaks: NDArray[np.int64]) -> NDArray[np.float64]:
    """The room polygon of (W, 2) column floor points and the peak columns (module docstring, step 4).

    Returns:
        (K, 2) canonical vertices in column order; when the walls give no simple polygon around
        the camera, the peaks' own floor points, else the (W, 2) column points themselves.
    """
    if len(peaks) < 3:
        return points
    width = len(points)
    lines = _wall_lines(points, peaks)
    rays = raymarch.ray_directions(width)[peaks]
    slack = (max(3, round(CORNER_WINDOW_FRACTION * width)) / 2 + 1) * 2 * math.pi / width
    vertices = []
    for index in range(len(peaks)):
        following = (index + 1) % len(peaks)  # the corner between wall `index` and the next
        fallback = points[peaks[following]]
        vertices += _corner(lines[index], lines[following], rays[following], fallback, slack)
    for polygon in (np.array(vertices), points[peaks]):
        if _valid(polygon):
            return polygon
    return points


def _boundary_depths(boundaries: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Floor depths (on z = +1.6) and ceiling depths (on z = −1) per column, clamped; rejects non-rooms."""
    ceiling_v, floor_v = boundaries
    with np.errstate(divide="ignore"):
        floor = np.where(floor_v > 0, equirect.v_to_plane_distance(floor_v, equirect.CANONICAL_CAMERA_HEIGHT), np.inf)
        ceiling = np.where(ceiling_v < 0, equirect.v_to_plane_distance(ceiling_v, equirect.TEMPORARY_CEILING_Z), np.inf)
    floor = columns.checked_depths(floor)
    ceiling = np.clip(ceiling, columns.MIN_DEPTH, raymarch.FAR_CANONICAL)
    if np.mean(ceiling >= columns.OPEN_DEPTH) > columns.MAX_OPEN_FRACTION:
        raise NoValidLayoutError("the ceiling boundary lies at the horizon in most columns (no ceiling seen)")
    return floor, ceiling


def horizonnet_to_layout(boundaries: ArrayLike, corners: ArrayLike, options: Optional[LayoutOptions] = None) -> Layout:
    """The layout of a HorizonNet-style prediction (module docstring).

    Args:
        boundaries: (2, W) ceiling then floor boundary latitude per column, radians, W ≥ 16.
        corners: (W,) corner probability per column, in [0, 1].
        options: camera height, simplification and polygon kind (``LayoutOptions``).

    Returns:
        The ``Layout`` in metres; ``timings_ms`` has "primary", "height", "corners", "walls", "total".

    Raises:
        InvalidDensityError: malformed outputs.
        NoValidLayoutError: the boundaries enclose no room around the camera.
    """
    start = time.perf_counter()
    options = checked_options(options)
    latitudes = columns.check_columns(boundaries, 2, "boundaries")
    probability = columns.check_columns(corners, 0, "corners")
    if probability.shape[0] != latitudes.shape[1]:
        raise InvalidDensityError(f"corners has {probability.shape[0]} columns, boundaries {latitudes.shape[1]}")
    floor_depth, ceiling_depth = _boundary_depths(latitudes)
    primary = columns.column_points(floor_depth)
    timings = {"primary": columns.elapsed_ms(start)}
    mark = time.perf_counter()
    scale = raymarch.median_ceiling_scale(floor_depth, ceiling_depth)
    height = raymarch.height_from_ceiling_scale(scale)
    ceiling = columns.column_points(ceiling_depth)
    agreement = iou_2d(primary, ceiling * scale)
    timings["height"] = columns.elapsed_ms(mark)
    mark = time.perf_counter()
    polygon = corner_polygon(primary, corner_peaks(probability))
    timings["corners"] = columns.elapsed_ms(mark)
    mark = time.perf_counter()
    floor = columns.finish_polygon(polygon, options)
    timings["walls"] = columns.elapsed_ms(mark)
    timings["total"] = columns.elapsed_ms(start)
    return columns.build_layout(floor, height, primary, ceiling, agreement, options, timings, NAME)


def _decode(outputs: NetworkOutputs, options: Optional[LayoutOptions]) -> Layout:
    return horizonnet_to_layout(outputs["boundaries"], outputs["corners"][0], options)


DECODER = RuntimeDecoder(NAME, (OutputSpec("boundaries", "columns", 2), OutputSpec("corners", "columns", 1)), _decode)
"""Graph outputs: ``boundaries`` float32 (1, 2, W), per column the ceiling–wall then the floor–wall
boundary latitude v, radians (``equirect``: positive downward); ``corners`` float32 (1, 1, W), per
column the probability in [0, 1] of a wall–wall corner."""
