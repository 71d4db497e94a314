"""Rooms behind open doorways and openings: side walls, a back wall and the corners between them.

Without them the space beyond an opening is a shell at a constant depth past the wall, so a wall
line seen through an opening never turns a corner, which real adjacent rooms always do. An
``AdjacentRoom`` is a rectangle outside the room, in its local frame (metres): along the opening's
wall it spans ``start_m − left_m … end_m + right_m`` (measured from the wall's start vertex), and it
reaches ``depth_m`` outward. The layout labels never include it: openings are closed at the wall.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth.openings import Opening, wall_frames
from seg2reg.data.synth.planes import PlaneRaster
from seg2reg.data.synth.walls import WallRaster

SEE_THROUGH = ("doorway", "opening")
_SIDE_EXTENT_M = (0.0, 2.5)
_DEPTH_M = (0.9, 7.0)
_FACE_GAIN = (0.55, 1.15)


@dataclass(frozen=True)
class AdjacentRoom:
    """The rectangular room behind one see-through opening.

    Attributes:
        opening: the doorway or opening it is seen through.
        left_m, right_m: how far its side walls lie beyond the opening's start and end, metres.
        depth_m: distance of its back wall from the opening's wall, metres.
        face_gains: (3,) brightness of its walls (start side, back, end side) relative to the room's.
    """

    opening: Opening
    left_m: float
    right_m: float
    depth_m: float
    face_gains: tuple[float, float, float]


@dataclass(frozen=True)
class BeyondSurfaces:
    """Materials of the rooms behind the openings, where they differ from the room's own.

    Attributes:
        floor: their floor, a raster over the room's own frame (read with reflection past its
            edges), or None: the room's floor runs on through the openings.
        walls: their walls, a raster of the same shape and texel as the room's wall raster (the
            adjacent rooms' ``BeyondColumns.wall_m`` index it alike), or None: the room's pattern.
    """

    floor: Optional[PlaneRaster] = None
    walls: Optional[WallRaster] = None


@dataclass(frozen=True)
class BeyondColumns:
    """Where each image column's ray through an opening meets an adjacent room's walls.

    Attributes:
        covered: (W,) bool, the column looks through an opening that has an adjacent room.
        back_r: (W,) float32 horizontal distance from the camera to the wall hit, metres.
        wall_m: (W,) float32 perimeter position in the room's wall raster that the hit's texture is
            taken from, metres: the opening's start plus the hit's position along the adjacent
            room's walls unrolled (start side from the opening outward, back, end side inward).
        gain: (W,) float32 brightness of the wall hit.
    """

    covered: NDArray[np.bool_]
    back_r: NDArray[np.float32]
    wall_m: NDArray[np.float32]
    gain: NDArray[np.float32]


def sample_adjacent_rooms(
    rng: np.random.Generator, openings: Sequence[Opening], probability: float
) -> tuple[AdjacentRoom, ...]:
    """An adjacent room, with ``probability``, behind each doorway and opening (no draws when 0)."""
    if probability <= 0.0:
        return ()
    rooms = []
    for opening in openings:
        if opening.kind not in SEE_THROUGH or rng.random() >= probability:
            continue
        left, right = rng.uniform(*_SIDE_EXTENT_M, size=2)
        depth = float(np.exp(rng.uniform(np.log(_DEPTH_M[0]), np.log(_DEPTH_M[1]))))
        gains = tuple(float(g) for g in rng.uniform(*_FACE_GAIN, size=3))
        rooms.append(AdjacentRoom(opening, float(left), float(right), depth, gains))
    return tuple(rooms)


def beyond_columns(
    adjacent: Sequence[AdjacentRoom],
    local_polygon_m: NDArray[np.float64],
    camera_local_m: NDArray[np.float64],
    local_dirs: NDArray[np.float32],
    wall_perimeter_m: NDArray[np.float64],
    edge_offsets_m: NDArray[np.float64],
) -> BeyondColumns:
    """Exit points of each column's ray from the adjacent room it enters.

    Args:
        adjacent: the rooms behind the openings (from ``sample_adjacent_rooms``).
        local_polygon_m: (K, 2) the room's CCW footprint, local frame.
        camera_local_m: (2,) camera position, local frame.
        local_dirs: (W, 2) unit floor-plan direction of each column, local frame.
        wall_perimeter_m: (W,) perimeter position of the room wall each column hits, metres.
        edge_offsets_m: (K + 1,) perimeter position of each wall's start.
    """
    width = len(local_dirs)
    result = BeyondColumns(
        np.zeros(width, dtype=bool),
        np.zeros(width, dtype=np.float32),
        np.zeros(width, dtype=np.float32),
        np.ones(width, dtype=np.float32),
    )
    if not adjacent:
        return result
    starts, directions, _, inward = wall_frames(local_polygon_m)
    for room in adjacent:
        opening = room.opening
        first = edge_offsets_m[opening.edge]
        cols = np.nonzero((wall_perimeter_m >= first + opening.start_m) & (wall_perimeter_m <= first + opening.end_m))[
            0
        ]
        if len(cols) == 0:
            continue
        rel = camera_local_m - starts[opening.edge]
        along0, out0 = rel @ directions[opening.edge], -(rel @ inward[opening.edge])
        along_step = local_dirs[cols] @ directions[opening.edge].astype(np.float32)
        out_step = -(local_dirs[cols] @ inward[opening.edge].astype(np.float32))
        _exit_rectangle(result, cols, room, along0, out0, along_step, out_step, first + opening.start_m)
    return result


def _exit_rectangle(
    result: BeyondColumns,
    cols: NDArray[np.int64],
    room: AdjacentRoom,
    along0: float,
    out0: float,
    along_step: NDArray[np.float32],
    out_step: NDArray[np.float32],
    texture_origin_m: float,
) -> None:
    """Fill ``result`` at ``cols`` with the exits of the rays (along0 + t·along_step, out0 + t·out_step),
    in the wall frame of the opening: along the wall from its start vertex, and outward from it."""
    low, high = room.opening.start_m - room.left_m, room.opening.end_m + room.right_m
    with np.errstate(divide="ignore", invalid="ignore"):
        t_back = np.where(out_step > 0, (room.depth_m - out0) / out_step, np.inf)
        t_side = np.where(
            along_step > 0, (high - along0) / along_step, np.where(along_step < 0, (low - along0) / along_step, np.inf)
        )
    t_exit = np.minimum(t_back, t_side)
    hit_along = along0 + t_exit * along_step
    hit_out = np.clip(out0 + t_exit * out_step, 0.0, room.depth_m)
    on_back = t_back <= t_side
    on_end = ~on_back & (along_step > 0)
    back_m = room.depth_m + (hit_along - low)
    end_m = room.depth_m + (high - low) + (room.depth_m - hit_out)
    result.covered[cols] = np.isfinite(t_exit)
    result.back_r[cols] = t_exit
    result.wall_m[cols] = texture_origin_m + np.where(on_back, back_m, np.where(on_end, end_m, hit_out))
    result.gain[cols] = np.where(on_back, room.face_gains[1], np.where(on_end, room.face_gains[2], room.face_gains[0]))
