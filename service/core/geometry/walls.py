"""Wall-line regularisation: a dense floor polygon → straight walls and the room's corners.

``regularize_walls`` replaces the merged polygon (tens to hundreds of vertices on a room with
4–12 corners) by straight walls, in six steps:

1. **runs** — the ring is split where it leaves the chord between two breakpoints by more than
   the tolerance (split-and-merge); runs with a chord under ``MIN_RUN`` are dropped.
2. **lines** — each run's total-least-squares line, its polyline taken as a continuous curve;
   the moments add up, so merged runs are refitted exactly without their points.
3. **frame** — α (mod 90°): the peak of a length-weighted histogram of run directions, refined
   within ``REFINE_ANGLE_DEG``. When ≥ ``MIN_MANHATTAN_FRACTION`` of the length lies near the
   axes α + k·90°, a run within ``SNAP_ANGLE_DEG`` whose ends move by at most the tolerance is
   snapped onto its axis (through its centroid); the others keep their direction (Atlanta).
   When ≥ ``MANHATTAN_ROOM_FRACTION`` lies near the axes, steps 4–5 run once more with every
   wall within ``SNAP_ANGLE_DEG`` snapped, however far its ends move: the room's walls are parallel.
4. **merge** — consecutive walls become one, best first, while both runs lie within
   ``MERGE_RESIDUAL`` tolerances (RMS) of a common line turning neither by ``MERGE_ANGLE_DEG``
   (two snapped walls only onto their axis).
5. **excursions** — a detour of ≤ ``MAX_SPIKE_WALLS`` walls between collinear walls (a doorway
   spike, a notch) or a wall under ``MIN_WALL`` is removed, smallest area change first, while
   that change is below ``SPIKE_AREA_FRACTION`` (``SHORT_WALL_AREA_FRACTION``).
6. **corners** — consecutive lines are intersected; (nearly) parallel walls, or a crossing
   farther than ``MAX_EXTENSION`` from where the runs meet, get a connecting wall between them,
   unless that wall would lie along one of the two (within the tolerance): then the wall is
   continued to the crossing, with no corner on its line.

Steps 1–3 (runs, lines, the dominant direction) are in ``wall_runs``; each wall's line in the
frame and step 6 in ``wall_lines``. More than ``MAX_FIT_WALLS``
walls after the first merge are noise, not a room: the fit is not tried (its excursion passes grow
with the cube of the walls). A self-crossing result
keeps its largest simple part; one that is still invalid or keeps an IoU
below ``MIN_FIT_IOU`` with the input gives way to the input's Douglas–Peucker polygon
(``WallPolygon.fallback``). Nothing raises on a polygon with positive area.

Lengths are canonical units (camera 1.6 above the floor, ``equirect``), so walls scale exactly
with the camera height. The camera is at the origin: the tolerance grows with the distance
from it, as a pixel's footprint on a plane does (r² / z).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.geometry.merge import simple_polygon, simplify_polygon
from seg2reg.service.core.geometry.polygon import edge_lengths, signed_area
from seg2reg.service.core.geometry.wall_lines import WallFrame, corners_without, drop_straight, wall_corners, wall_lines
from seg2reg.service.core.geometry.wall_runs import (
    DEFAULT_TOLERANCE,
    Runs,
    dominant_angle,
    fitted_lines,
    runs_between,
    shift_rows,
    split_breaks,
    wrap_angle,
)

MERGE_RESIDUAL = 0.5
"""Walls are one below this RMS distance from their line, in tolerances (a step of one: 0.5)."""

MIN_RUN = 0.3
"""Shorter runs are noise where the boundary turns a corner (≈ 4 tolerances); their neighbours meet."""

MIN_WALL = 0.3
"""Shorter walls may be removed. 0.3 was chosen over 0.15 for more exact corner counts on the
synthetic test set at no cost in 2D IoU; ``seg2reg evaluate --polygon walls`` measures both for the
model at hand (``docs/accuracy.md``)."""

MIN_MANHATTAN_FRACTION = 0.5
"""The frame is used when at least this share of the run length is near its axes (most walls)."""

MANHATTAN_ROOM_FRACTION = 0.9
"""From this share near the axes the room is Manhattan: every run within ``SNAP_ANGLE_DEG`` snaps,
however far its ends move, so its walls are parallel (a network's boundary of a rectangular room
may lean 5–7° over a 4.5 m wall, 0.2 m at its ends)."""

MERGE_ANGLE_DEG = 10.0
"""Walls closer than this in direction may be one (noise on 1 m runs stays below it)."""

SPIKE_AREA_FRACTION = 0.03
"""Largest area share of a removed excursion: a 0.9 m doorway seen 1 m deep in a 30 m² room."""

SHORT_WALL_AREA_FRACTION = 0.01
"""Of a removed short wall: a noise wall at a corner ≈ 0.2 %, a 20 cm step of a 2.5 m wall 2.5 %."""

MAX_SPIKE_WALLS = 3
"""Walls an excursion between two collinear walls may have (out, across, back). Removing longer
or larger excursions (5 walls, 6 % of the area) lowered the 2D IoU on synthetic and ZInD sets
by 0.2–0.3 point: what the model sees through a doorway is mostly floor of the room."""

MIN_FIT_IOU = 0.8
"""A fit keeping less IoU with the input lost or crossed a wall: it is rejected."""

MAX_FIT_WALLS = 96
"""Most walls a fit starts its excursion removal with, which bounds its work: at most this many
passes (each removes a wall) of at most ``MAX_SPIKE_WALLS`` + 1 candidates a wall. The real rooms
measured (the ZInD sample's 32 and the 10 demo panoramas) reach 49; a noise panorama 135–257, and
took 2.6–5 s there (2 shared cores) where the fall-back takes milliseconds."""

_MAX_PASSES = 200
"""Bound on merge / removal iterations (each removes a wall: never reached)."""


@dataclass(frozen=True)
class WallPolygon:
    """The regularised floor polygon.

    Attributes:
        corners: (K, 2) float64, units of the input, counter-clockwise, simple (shapely-valid), K ≥ 3.
        wall_lengths: (K,) float64, same units; wall i runs from corner i to corner i + 1 (mod K).
        manhattan: every wall lies along the dominant axes (α + k·90°).
        dominant_angle_rad: α in [0, π/2), the direction of the Manhattan frame in the (x, y)
            plane from the x axis (counter-clockwise); estimated even when not used.
        fallback: the fit was rejected and ``corners`` is the Douglas–Peucker polygon.
    """

    corners: NDArray[np.float64]
    wall_lengths: NDArray[np.float64]
    manhattan: bool
    dominant_angle_rad: float
    fallback: bool = False

    def __post_init__(self) -> None:
        for name in ("corners", "wall_lengths"):
            array = np.array(getattr(self, name), dtype=np.float64)
            array.flags.writeable = False
            object.__setattr__(self, name, array)


def _collinear(walls: Runs, frame: WallFrame, shift: int) -> NDArray[np.float64]:
    """(W,) how well wall w and wall w + shift (mod W) fit one line: the RMS distance of both runs
    from their common line over the tolerance (``inf`` where their directions, or either and the
    common line's, differ by more than ``MERGE_ANGLE_DEG``); one wall where ≤ ``MERGE_RESIDUAL``."""
    return _collinear_shifts(walls, frame, np.array([shift]))[0]


def _collinear_shifts(walls: Runs, frame: WallFrame, shifts: NDArray[np.int64]) -> NDArray[np.float64]:
    """(S, W) ``_collinear`` of each of the (S,) shifts, computed together."""
    _, direction, _, snapped = wall_lines(walls, frame)
    wall = np.tile(np.arange(len(walls)), len(shifts))
    other = (wall + np.repeat(shifts, len(walls))) % len(walls)
    merged = Runs(walls.stats[wall] + walls.stats[other], walls.starts[wall], walls.ends[other])
    _, joint, fit, joint_snapped = wall_lines(merged, frame)
    # Two parallel walls a step apart have a common line tilted across the step: not one wall.
    pairs = ((direction[wall], direction[other]), (joint, direction[wall]), (joint, direction[other]))
    dots = [np.einsum("ij,ij->i", a, b) for a, b in pairs]
    keeps_axis = joint_snapped | ~(snapped[wall] & snapped[other])
    limit = np.cos(np.deg2rad(MERGE_ANGLE_DEG))
    return np.where(np.all(np.array(dots) > limit, axis=0) & keeps_axis, fit, np.inf).reshape(len(shifts), -1)


def _join(walls: Runs, first: int, last: int, keep_between: bool) -> Runs:
    """Walls ``first`` and ``last`` (cyclic, ``last`` after ``first``) as one wall, with the walls
    between them absorbed (``keep_between``) or dropped (an excursion)."""
    order = shift_rows(np.arange(len(walls)), first)
    span = (last - first) % len(walls)
    inside = order[: span + 1] if keep_between else order[[0, span]]
    stats = walls.stats[inside].sum(axis=0, keepdims=True)
    joined = Runs(stats, walls.starts[order[:1]], walls.ends[order[span : span + 1]])
    rest = walls.take(order[span + 1 :])
    for frame in rest.memo:  # the joined wall's lines, so the result's memo covers every wall
        wall_lines(joined, frame)
    return joined.concatenate(rest)


def _merge_collinear(walls: Runs, frame: WallFrame) -> Runs:
    """Join consecutive walls on one line, best fit first, until none are left (≥ 3 walls stay)."""
    for _ in range(_MAX_PASSES):
        if len(walls) <= 3:
            break
        fit = _collinear(walls, frame, 1)
        best = int(np.argmin(fit))
        if not fit[best] <= MERGE_RESIDUAL:
            break
        walls = _join(walls, best, (best + 1) % len(walls), keep_between=True)
    return walls


def _candidates(
    walls: Runs, frame: WallFrame, source: NDArray[np.int64], corners: NDArray[np.float64]
) -> list[tuple[Callable[[], Runs], float, NDArray[np.float64]]]:
    """Walls with one excursion removed (made on demand), the largest relative area change allowed
    for it, and its corners: a detour between two collinear walls (``SPIKE_AREA_FRACTION``), or a
    short wall (``SHORT_WALL_AREA_FRACTION``). ``corners``, ``source``: ``wall_corners(walls, frame)``."""
    count, found = len(walls), []
    shifts = np.arange(2, min(MAX_SPIKE_WALLS + 1, count - 3) + 1)
    fits = _collinear_shifts(walls, frame, shifts) if len(shifts) else np.empty((0, count))
    for shift, fit in zip(shifts, fits):
        for first in np.flatnonzero(fit <= MERGE_RESIDUAL):
            joined = _join(walls, int(first), int(first + shift) % count, keep_between=False)
            found.append((partial(_same, joined), SPIKE_AREA_FRACTION, wall_corners(joined, frame)[0]))
    if count > 3:
        short = edge_lengths(corners) < MIN_WALL
        # A short connector is removed with the wall before or after it.
        near = np.concatenate([source[short], shift_rows(source, -1)[short & (source < 0)], shift_rows(source)[short]])
        removed = np.unique(near[near >= 0])
        for wall, without in zip(removed, corners_without(walls, frame, removed)):
            found.append((partial(walls.take, np.delete(np.arange(count), wall)), SHORT_WALL_AREA_FRACTION, without))
    return found


def _same(walls: Runs) -> Runs:
    return walls


def _valid_ring(corners: NDArray[np.float64]) -> bool:
    return len(corners) >= 3 and signed_area(corners) > 0 and shapely.Polygon(corners).is_valid


def _remove_excursions(walls: Runs, frame: WallFrame) -> Runs:
    """Remove excursions (``_candidates``), smallest area change first, while one is allowed."""
    for _ in range(_MAX_PASSES):
        corners, source = wall_corners(walls, frame)
        area, scored = signed_area(corners), []
        for make, allowed, removed in _candidates(walls, frame, source, corners):
            change = abs(signed_area(removed) - area) / max(abs(area), 1e-12)
            if change < allowed:
                scored.append((change, len(scored), make, removed))
        ranked = sorted(scored, key=lambda s: s[:2])
        accepted = next((make() for _, _, make, removed in ranked if _valid_ring(removed)), None)
        if accepted is None:
            return walls
        walls = _merge_collinear(accepted, frame)
    return walls


def _fit(ring: NDArray[np.float64], tolerance: float) -> WallPolygon | None:
    """The wall polygon of a clean counter-clockwise (N, 2) ring, or None when the fit fails."""
    walls = runs_between(ring, split_breaks(ring, tolerance))
    long_enough = np.hypot(*(walls.ends - walls.starts).T) >= MIN_RUN
    if np.count_nonzero(long_enough) >= 3:
        walls = walls.take(np.flatnonzero(long_enough))
    if len(walls) < 3:
        return None
    angle = fitted_lines(walls)[1]
    alpha, aligned = dominant_angle(angle, walls.stats[:, 0])
    frame = WallFrame(alpha, aligned >= MIN_MANHATTAN_FRACTION, tolerance)
    walls = _merge_collinear(walls, frame)
    if len(walls) > MAX_FIT_WALLS:
        return None
    walls = _remove_excursions(walls, frame)
    if aligned >= MANHATTAN_ROOM_FRACTION:  # the merged walls near an axis snap onto it: parallel walls
        frame = replace(frame, parallel=True)
        walls = _remove_excursions(_merge_collinear(walls, frame), frame)
    corners = drop_straight(wall_corners(walls, frame)[0])
    if not np.isfinite(corners).all() or len(corners) < 3:
        return None
    if not _valid_ring(corners):  # walls crossing near a corner: keep the largest simple part
        corners = drop_straight(simple_polygon(corners))
        if not _valid_ring(corners):
            return None
    fitted, dense = shapely.Polygon(corners), shapely.Polygon(ring)
    shared = fitted.intersection(dense).area
    if shared < MIN_FIT_IOU * (fitted.area + dense.area - shared):
        return None
    return WallPolygon(corners, edge_lengths(corners), _is_manhattan(corners, frame), alpha)


def _is_manhattan(corners: NDArray[np.float64], frame: WallFrame) -> bool:
    """Every edge lies along an axis of the frame (and the frame is in use)."""
    vector = shift_rows(corners) - corners
    deviation = wrap_angle(np.arctan2(vector[:, 1], vector[:, 0]) - frame.alpha, np.pi / 2)
    return bool(frame.snap and np.all(np.abs(deviation) < 1e-6))


def _clean_ring(polygon: ArrayLike) -> NDArray[np.float64]:
    """The polygon simple and counter-clockwise, without repeated consecutive vertices."""
    ring = np.asarray(polygon, dtype=np.float64)
    if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3 or not np.isfinite(ring).all():
        raise ValueError(f"expected a finite (K ≥ 3, 2) polygon, got shape {ring.shape}")
    ring = simple_polygon(ring)
    return ring[np.any(ring != shift_rows(ring, -1), axis=1)]


def regularize_walls(polygon: ArrayLike, tolerance: float = DEFAULT_TOLERANCE) -> WallPolygon:
    """Fit a dense floor polygon with straight walls and return the room's corners (module docstring).

    Args:
        polygon: (N, 2) float floor polygon, canonical units, camera at the origin, any
            orientation, no closing vertex; a self-crossing ring is first repaired
            (``merge.simple_polygon``).
        tolerance: largest distance of the boundary from its wall near the camera (> 0), canonical.

    Returns:
        The ``WallPolygon``: corners counter-clockwise; on a failed fit the Douglas–Peucker
        polygon of the input at ``tolerance`` (``fallback=True``, ``manhattan=False``).

    Raises:
        ValueError: not a finite (N ≥ 3, 2) array, or ``tolerance`` ≤ 0.
        NoValidLayoutError: the polygon has no area.
    """
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance}")
    ring = _clean_ring(polygon)
    try:
        fitted = _fit(ring, tolerance)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, shapely.errors.GEOSException, NoValidLayoutError):
        fitted = None
    if fitted is not None:
        return fitted
    corners = simplify_polygon(ring, tolerance)
    vector = shift_rows(corners) - corners
    alpha = dominant_angle(np.arctan2(vector[:, 1], vector[:, 0]), np.hypot(*vector.T))[0]
    return WallPolygon(corners, edge_lengths(corners), False, alpha, fallback=True)
