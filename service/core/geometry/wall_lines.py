"""The wall lines of the regularisation (``walls``) and step 6, where consecutive lines meet.

``wall_lines`` fits each wall's line once per walls and frame (snapped onto the Manhattan frame
where it fits); ``wall_corners`` intersects consecutive lines, or joins them through a connecting wall
where they are (nearly) parallel or would cross too far away (module docstring of ``walls``).

Lengths are canonical units, with the camera at the origin (``wall_runs``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.geometry.polygon import cross_z
from seg2reg.service.core.geometry.wall_runs import (
    SNAP_ANGLE_DEG,
    Runs,
    fitted_lines,
    rms_distance,
    shift_rows,
    tolerances,
    wrap_angle,
)

PARALLEL_ANGLE_DEG = 20.0
"""Closer walls meet through a connecting wall: their crossing would be far or ill-conditioned."""

MAX_EXTENSION = 1.0
"""A crossing farther than this from where the runs meet is not trusted (a connector instead)."""

_STRAIGHT_TURN_RAD = 1e-6
"""Corners turning by less than this are not corners (connectors of zero length, collinear walls)."""


@dataclass(frozen=True)
class WallFrame:
    """The Manhattan frame (α radians in [0, π/2), whether runs snap to it, whether every run near
    an axis does: ``walls.MANHATTAN_ROOM_FRACTION``) and the tolerance."""

    alpha: float
    snap: bool
    tolerance: float
    parallel: bool = False


def wall_lines(walls: Runs, frame: WallFrame) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Each wall's line: a point (W, 2), a unit direction (W, 2), (W,) the RMS distance of its run
    from it over the tolerance there, and (W,) bool whether it is snapped: onto the nearest
    Manhattan axis when the frame is in use, the axis is within ``SNAP_ANGLE_DEG`` and fits the
    run (ratio ≤ ``walls.MERGE_RESIDUAL``). Computed once per walls and frame (``Runs.memo``)."""
    if frame not in walls.memo:
        walls.memo[frame] = _fit_lines(walls, frame)
    return walls.memo[frame]


def _fit_lines(walls: Runs, frame: WallFrame) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``wall_lines`` of ``walls``, computed."""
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


def wall_corners(walls: Runs, frame: WallFrame) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Corners (K, 2) of consecutive wall lines, and (K,) the wall of edge k → k + 1 (−1: connector)."""
    following = shift_rows(np.arange(len(walls)))
    pairs, connector = pair_corners(walls, frame, np.arange(len(walls)), following)
    keep = np.column_stack([np.ones(len(walls), bool), connector])
    source = np.column_stack([np.where(connector, -1, following), following])
    return pairs[keep], source[keep]


def pair_corners(
    walls: Runs, frame: WallFrame, first: NDArray[np.int64], second: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where wall ``first[i]`` meets wall ``second[i]`` next: (n, 2, 2) two points, and (n,) whether
    through a connecting wall (the points on each line nearest where the runs meet; else the lines'
    crossing, then the second point, on the second line, is not a corner)."""
    point, direction, _, _ = wall_lines(walls, frame)
    point, direction, next_point, next_direction = point[first], direction[first], point[second], direction[second]
    meet = 0.5 * (walls.ends[first] + walls.starts[second])
    denominator = cross_z(direction, next_direction)
    parallel = np.abs(denominator) < np.sin(np.deg2rad(PARALLEL_ANGLE_DEG))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross_z(next_point - point, next_direction) / denominator
    crossing = point + t[:, None] * direction
    on_this = point + np.einsum("ij,ij->i", meet - point, direction)[:, None] * direction
    on_next = next_point + np.einsum("ij,ij->i", meet - next_point, next_direction)[:, None] * next_direction
    # A connector along either wall (its other end within the tolerance of that wall's line) is
    # that wall continued: the walls meet at their crossing instead, with no corner on one line.
    allowed = tolerances(meet, frame.tolerance)
    along = (np.abs(cross_z(direction, on_next - point)) <= allowed) | (
        np.abs(cross_z(next_direction, on_this - next_point)) <= allowed
    )
    connector = parallel | ~((np.hypot(*(crossing - meet).T) <= MAX_EXTENSION) | along)
    return np.stack([np.where(connector[:, None], on_this, crossing), on_next], axis=1), connector


def corners_without(walls: Runs, frame: WallFrame, removed: NDArray[np.int64]) -> list[NDArray[np.float64]]:
    """``wall_corners(walls.take(np.delete(np.arange(W), r)))[0]`` for each wall r of ``removed``: the
    corners of the walls that stay are the same, and the two walls around r meet instead."""
    count = len(walls)
    before = (removed - 1) % count
    # Every consecutive pair, then the pairs that meet anew, in one batch.
    first = np.concatenate([np.arange(count), before])
    second = np.concatenate([shift_rows(np.arange(count)), (removed + 1) % count])
    all_pairs, all_connector = pair_corners(walls, frame, first, second)
    pairs, joined = all_pairs[:count], all_pairs[count:]
    connector, joined_connector = all_connector[:count], all_connector[count:]
    corners = []
    for wall, previous, pair, through in zip(removed, before, joined, joined_connector):
        kept, kept_connector = np.delete(pairs, wall, axis=0), np.delete(connector, wall)
        at = previous if previous < wall else previous - 1
        kept[at], kept_connector[at] = pair, through
        corners.append(kept[np.column_stack([np.ones(count - 1, bool), kept_connector])])
    return corners


def drop_straight(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """The corners without repeated points and without vertices that do not turn."""
    corners = corners[np.hypot(*(corners - shift_rows(corners, -1)).T) > 1e-9]
    incoming, outgoing = corners - shift_rows(corners, -1), shift_rows(corners) - corners
    turn = np.arctan2(cross_z(incoming, outgoing), np.einsum("ij,ij->i", incoming, outgoing))
    return corners[np.abs(turn) > _STRAIGHT_TURN_RAD]
