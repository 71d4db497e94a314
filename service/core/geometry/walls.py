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

Steps 1–3 (runs, lines, the dominant direction) are in ``wall_runs``. More than ``MAX_FIT_WALLS``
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
from seg2reg.service.core.geometry.wall_runs import (
    DEFAULT_TOLERANCE,
    SNAP_ANGLE_DEG,
    Runs,
    dominant_angle,
    fitted_lines,
    rms_distance,
    runs_between,
    shift_rows,
    split_breaks,
    tolerances,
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

PARALLEL_ANGLE_DEG = 20.0
"""Closer walls meet through a connecting wall: their crossing would be far or ill-conditioned."""

MAX_EXTENSION = 1.0
"""A crossing farther than this from where the runs meet is not trusted (a connector instead)."""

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

_STRAIGHT_TURN_RAD = 1e-6
"""Corners turning by less than this are not corners (connectors of zero length, collinear walls)."""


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


@dataclass(frozen=True)
class _Frame:
    """The Manhattan frame (α radians in [0, π/2), whether runs snap to it, whether every run near
    an axis does: ``MANHATTAN_ROOM_FRACTION``) and the tolerance."""

    alpha: float
    snap: bool
    tolerance: float
    parallel: bool = False


def _lines(walls: Runs, frame: _Frame) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Each wall's line: a point (W, 2), a unit direction (W, 2), (W,) the RMS distance of its run
    from it over the tolerance there, and (W,) bool whether it is snapped: onto the nearest
    Manhattan axis when the frame is in use, the axis is within ``SNAP_ANGLE_DEG`` and fits the
    run (ratio ≤ ``MERGE_RESIDUAL``). Computed once per walls and frame (``Runs.memo``)."""
    if frame not in walls.memo:
        walls.memo[frame] = _fit_lines(walls, frame)
    return walls.memo[frame]


def _fit_lines(walls: Runs, frame: _Frame) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``_lines`` of ``walls``, computed."""
    point, angle, covariance = fitted_lines(walls)
    tolerance = tolerances(point, frame.tolerance)
    ratio, use = rms_distance(covariance, angle) / tolerance, np.zeros(len(walls), bool)
    if frame.snap:
        turn = wrap_angle(angle - frame.alpha, np.pi / 2)
        snapped = angle - turn
        snapped_ratio = rms_distance(covariance, snapped) / tolerance
        # Half the run's extent (√(12 λ) for a uniform segment) times the turn moves its ends.
        half_extent = 0.5 * np.sqrt(12.0 * (covariance[:, 0] + covariance[:, 2]))
        fits = frame.parallel | (half_extent * np.abs(np.sin(turn)) <= frame.tolerance)
        use = (np.abs(turn) <= np.deg2rad(SNAP_ANGLE_DEG)) & fits
        angle, ratio = np.where(use, snapped, angle), np.where(use, snapped_ratio, ratio)
    return point, np.column_stack([np.cos(angle), np.sin(angle)]), ratio, use


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _collinear(walls: Runs, frame: _Frame, shift: int) -> NDArray[np.float64]:
    """(W,) how well wall w and wall w + shift (mod W) fit one line: the RMS distance of both runs
    from their common line over the tolerance (``inf`` where their directions, or either and the
    common line's, differ by more than ``MERGE_ANGLE_DEG``); one wall where ≤ ``MERGE_RESIDUAL``."""
    return _collinear_shifts(walls, frame, np.array([shift]))[0]


def _collinear_shifts(walls: Runs, frame: _Frame, shifts: NDArray[np.int64]) -> NDArray[np.float64]:
    """(S, W) ``_collinear`` of each of the (S,) shifts, computed together."""
    _, direction, _, snapped = _lines(walls, frame)
    wall = np.tile(np.arange(len(walls)), len(shifts))
    other = (wall + np.repeat(shifts, len(walls))) % len(walls)
    merged = Runs(walls.stats[wall] + walls.stats[other], walls.starts[wall], walls.ends[other])
    _, joint, fit, joint_snapped = _lines(merged, frame)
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
        _lines(joined, frame)
    return joined.concatenate(rest)


def _merge_collinear(walls: Runs, frame: _Frame) -> Runs:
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


def _corners(walls: Runs, frame: _Frame) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Corners (K, 2) of consecutive wall lines, and (K,) the wall of edge k → k + 1 (−1: connector)."""
    following = shift_rows(np.arange(len(walls)))
    pairs, connector = _pair_corners(walls, frame, np.arange(len(walls)), following)
    keep = np.column_stack([np.ones(len(walls), bool), connector])
    source = np.column_stack([np.where(connector, -1, following), following])
    return pairs[keep], source[keep]


def _pair_corners(
    walls: Runs, frame: _Frame, first: NDArray[np.int64], second: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where wall ``first[i]`` meets wall ``second[i]`` next: (n, 2, 2) two points, and (n,) whether
    through a connecting wall (the points on each line nearest where the runs meet; else the lines'
    crossing, then the second point, on the second line, is not a corner)."""
    point, direction, _, _ = _lines(walls, frame)
    point, direction, next_point, next_direction = point[first], direction[first], point[second], direction[second]
    meet = 0.5 * (walls.ends[first] + walls.starts[second])
    denominator = _cross(direction, next_direction)
    parallel = np.abs(denominator) < np.sin(np.deg2rad(PARALLEL_ANGLE_DEG))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(next_point - point, next_direction) / denominator
    crossing = point + t[:, None] * direction
    on_this = point + np.einsum("ij,ij->i", meet - point, direction)[:, None] * direction
    on_next = next_point + np.einsum("ij,ij->i", meet - next_point, next_direction)[:, None] * next_direction
    # A connector along either wall (its other end within the tolerance of that wall's line) is
    # that wall continued: the walls meet at their crossing instead, with no corner on one line.
    allowed = tolerances(meet, frame.tolerance)
    along = (np.abs(_cross(direction, on_next - point)) <= allowed) | (
        np.abs(_cross(next_direction, on_this - next_point)) <= allowed
    )
    connector = parallel | ~((np.hypot(*(crossing - meet).T) <= MAX_EXTENSION) | along)
    return np.stack([np.where(connector[:, None], on_this, crossing), on_next], axis=1), connector


def _corners_without(walls: Runs, frame: _Frame, removed: NDArray[np.int64]) -> list[NDArray[np.float64]]:
    """``_corners(walls.take(np.delete(np.arange(W), r)))[0]`` for each wall r of ``removed``: the
    corners of the walls that stay are the same, and the two walls around r meet instead."""
    count = len(walls)
    before = (removed - 1) % count
    # Every consecutive pair, then the pairs that meet anew, in one batch.
    first = np.concatenate([np.arange(count), before])
    second = np.concatenate([shift_rows(np.arange(count)), (removed + 1) % count])
    all_pairs, all_connector = _pair_corners(walls, frame, first, second)
    pairs, joined = all_pairs[:count], all_pairs[count:]
    connector, joined_connector = all_connector[:count], all_connector[count:]
    corners = []
    for wall, previous, pair, through in zip(removed, before, joined, joined_connector):
        kept, kept_connector = np.delete(pairs, wall, axis=0), np.delete(connector, wall)
        at = previous if previous < wall else previous - 1
        kept[at], kept_connector[at] = pair, through
        corners.append(kept[np.column_stack([np.ones(count - 1, bool), kept_connector])])
    return corners


def _drop_straight(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """The corners without repeated points and without vertices that do not turn."""
    corners = corners[np.hypot(*(corners - shift_rows(corners, -1)).T) > 1e-9]
    incoming, outgoing = corners - shift_rows(corners, -1), shift_rows(corners) - corners
    turn = np.arctan2(_cross(incoming, outgoing), np.einsum("ij,ij->i", incoming, outgoing))
    return corners[np.abs(turn) > _STRAIGHT_TURN_RAD]


def _candidates(
    walls: Runs, frame: _Frame, source: NDArray[np.int64], corners: NDArray[np.float64]
) -> list[tuple[Callable[[], Runs], float, NDArray[np.float64]]]:
    """Walls with one excursion removed (made on demand), the largest relative area change allowed
    for it, and its corners: a detour between two collinear walls (``SPIKE_AREA_FRACTION``), or a
    short wall (``SHORT_WALL_AREA_FRACTION``). ``corners``, ``source``: ``_corners(walls, frame)``."""
    count, found = len(walls), []
    shifts = np.arange(2, min(MAX_SPIKE_WALLS + 1, count - 3) + 1)
    fits = _collinear_shifts(walls, frame, shifts) if len(shifts) else np.empty((0, count))
    for shift, fit in zip(shifts, fits):
        for first in np.flatnonzero(fit <= MERGE_RESIDUAL):
            joined = _join(walls, int(first), int(first + shift) % count, keep_between=False)
            found.append((partial(_same, joined), SPIKE_AREA_FRACTION, _corners(joined, frame)[0]))
    if count > 3:
        short = edge_lengths(corners) < MIN_WALL
        # A short connector is removed with the wall before or after it.
        near = np.concatenate([source[short], shift_rows(source, -1)[short & (source < 0)], shift_rows(source)[short]])
        removed = np.unique(near[near >= 0])
        for wall, without in zip(removed, _corners_without(walls, frame, removed)):
            found.append((partial(walls.take, np.delete(np.arange(count), wall)), SHORT_WALL_AREA_FRACTION, without))
    return found


def _same(walls: Runs) -> Runs:
    return walls


def _valid_ring(corners: NDArray[np.float64]) -> bool:
    return len(corners) >= 3 and signed_area(corners) > 0 and shapely.Polygon(corners).is_valid


def _remove_excursions(walls: Runs, frame: _Frame) -> Runs:
    """Remove excursions (``_candidates``), smallest area change first, while one is allowed."""
    for _ in range(_MAX_PASSES):
        corners, source = _corners(walls, frame)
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
    frame = _Frame(alpha, aligned >= MIN_MANHATTAN_FRACTION, tolerance)
    walls = _merge_collinear(walls, frame)
    if len(walls) > MAX_FIT_WALLS:
        return None
    walls = _remove_excursions(walls, frame)
    if aligned >= MANHATTAN_ROOM_FRACTION:  # the merged walls near an axis snap onto it: parallel walls
        frame = replace(frame, parallel=True)
        walls = _remove_excursions(_merge_collinear(walls, frame), frame)
    corners = _drop_straight(_corners(walls, frame)[0])
    if not np.isfinite(corners).all() or len(corners) < 3:
        return None
    if not _valid_ring(corners):  # walls crossing near a corner: keep the largest simple part
        corners = _drop_straight(simple_polygon(corners))
        if not _valid_ring(corners):
            return None
    fitted, dense = shapely.Polygon(corners), shapely.Polygon(ring)
    shared = fitted.intersection(dense).area
    if shared < MIN_FIT_IOU * (fitted.area + dense.area - shared):
        return None
    return WallPolygon(corners, edge_lengths(corners), _is_manhattan(corners, frame), alpha)


def _is_manhattan(corners: NDArray[np.float64], frame: _Frame) -> bool:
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
