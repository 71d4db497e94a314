"""Room types that real tours hold and plain rooms do not teach: door-lined hallways and walk-in closets.

A scene is a ``hallway`` with ``SynthConfig.hallway_probability``, a ``closet`` with
``closet_probability``, else a plain ``room`` (``draw_room_type``; with both at 0, the default,
nothing is drawn and the generator renders what generator 3 did).

* **Hallway**: a box 1.0–1.8 m wide and 3.5–11 m long (``hallway_footprint``) with 4–9 doors
  and doorways along its walls (``HALLWAY_DOORS``). On ZInD, door-lined hallways are where the
  plan runs into the rooms beside it.
* **Closet**: a box 1.2–2.6 × 1.0–2.2 m with one open doorway or wide opening, always with the
  room it opens onto behind it (``closet_footprint``), its other walls lined with shelving
  (mostly white, like wire shelves) and hanging clothes (``closet_fittings``): boxes that hide the
  wall–floor boundary along most of the closet, as real ones do. On ZInD, panoramas taken inside
  a walk-in closet are read as the bedroom seen through its opening (pano_26, pano_29: 2D IoU
  under 0.11). The layout label is the closet's walls, closed across the opening; shelves, like
  all furniture, never change it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon, box

from seg2reg.data.synth import textures
from seg2reg.data.synth.furniture import FABRICS, Solid
from seg2reg.data.synth.openings import Opening, wall_frames

ROOM_TYPES = ("room", "hallway", "closet")
HALLWAY_DOORS = (4, 9)
CLOSET_DOORS = (1, 1)
_HALLWAY_WIDTH_M = (1.0, 1.8)
_HALLWAY_LENGTH_M = (3.5, 11.0)
_CLOSET_SIDES_M = ((1.2, 2.6), (1.0, 2.2))
_SHELF_DEPTH_M = (0.3, 0.45)
_CLOTHES_DEPTH_M = (0.45, 0.6)
_BOARD_M = 0.025
_CAMERA_CLEARANCE_M = 0.3
_DOOR_CLEARANCE_M = 0.15


def draw_room_type(rng: np.random.Generator, hallway_probability: float, closet_probability: float) -> str:
    """One of ``ROOM_TYPES``; no random draw when both probabilities are 0."""
    if hallway_probability == 0 and closet_probability == 0:
        return "room"
    draw = rng.random()
    if draw < hallway_probability:
        return "hallway"
    return "closet" if draw < hallway_probability + closet_probability else "room"


def hallway_footprint(rng: np.random.Generator, scale: float) -> Polygon:
    """A corridor box; ``scale`` is ignored (a hallway's size has its own range)."""
    length = rng.uniform(*_HALLWAY_LENGTH_M)
    return box(0.0, 0.0, round(length / 0.05) * 0.05, round(rng.uniform(*_HALLWAY_WIDTH_M) / 0.05) * 0.05)


def closet_footprint(rng: np.random.Generator, scale: float) -> Polygon:
    """A walk-in closet box; ``scale`` is ignored."""
    (w_low, w_high), (d_low, d_high) = _CLOSET_SIDES_M
    return box(
        0.0, 0.0, round(rng.uniform(w_low, w_high) / 0.05) * 0.05, round(rng.uniform(d_low, d_high) / 0.05) * 0.05
    )


def closet_fittings(
    rng: np.random.Generator,
    polygon_m: NDArray[np.float64],
    ceiling_m: float,
    camera_m: NDArray[np.float64],
    openings: Sequence[Opening],
) -> tuple[Solid, ...]:
    """Shelving or hanging clothes along every wall without a door, clear of the camera and the door.

    Each wall gets one unit spanning the wall less 5 cm at each end: shelving (side panels, 4–7
    boards from 0.1 m up to 2.1 m, boxes and folded clothes on the boards) or a rail of hanging
    clothes (a fabric block from 0.9–1.1 m up to 1.8–1.95 m above a shoe shelf). A unit that
    would come within 0.3 m of the camera is made shallower, or left out.
    """
    starts, directions, lengths, inward = wall_frames(polygon_m)
    door_walls = {o.edge for o in openings if o.kind != "window"}
    camera_zone = shapely.Point(camera_m).buffer(_CAMERA_CLEARANCE_M)
    doors = shapely.union_all([_door_clearance(o) for o in openings if o.kind != "window"] or [Polygon()])
    solids: list[Solid] = []
    for k in range(len(lengths)):
        if k in door_walls or lengths[k] < 0.5:
            continue
        hanging = rng.random() < 0.5
        depth = rng.uniform(*(_CLOTHES_DEPTH_M if hanging else _SHELF_DEPTH_M))
        while depth >= 0.2:
            frame = (starts[k], directions[k], inward[k], lengths[k], depth)
            footprint = _unit_footprint(*frame)
            if not footprint.intersects(camera_zone) and not footprint.intersects(doors):
                maker = _hanging_clothes if hanging else _shelving
                solids.extend(maker(rng, *frame, min(2.1, ceiling_m - 0.1)))
                break
            depth -= 0.1
    return tuple(solids)


def _door_clearance(opening: Opening) -> Polygon:
    along = np.array([opening.inward_normal[1], -opening.inward_normal[0]])
    half = (opening.end_m - opening.start_m) / 2 + _DOOR_CLEARANCE_M
    reach = (opening.end_m - opening.start_m) + _DOOR_CLEARANCE_M
    return Polygon(
        [
            opening.centre_xy + s * half * along + d * opening.inward_normal
            for s, d in ((-1, -0.05), (1, -0.05), (1, reach), (-1, reach))
        ]
    )


def _unit_footprint(start: NDArray, direction: NDArray, inward: NDArray, length: float, depth: float) -> Polygon:
    a, b = start + direction * 0.05, start + direction * (length - 0.05)
    return Polygon([a, b, b + inward * depth, a + inward * depth])


def _box_along(
    start: NDArray,
    direction: NDArray,
    inward: NDArray,
    along: tuple[float, float],
    out: tuple[float, float],
    heights: tuple[float, float],
    albedo: NDArray,
    grain: tuple[float, float],
) -> Solid:
    """A box spanning ``along`` (m from the wall's start) × ``out`` (m from the wall) × ``heights``."""
    centre = start + direction * (sum(along) / 2) + inward * (sum(out) / 2 + 0.005)
    half = np.array([(along[1] - along[0]) / 2, (out[1] - out[0]) / 2])
    yaw = float(np.arctan2(direction[1], direction[0]))
    return Solid(centre, half, yaw, 0.0, heights[0], heights[1], albedo, grain_m=grain[0], grain_amplitude=grain[1])


def _shelf_colour(rng: np.random.Generator) -> NDArray[np.float32]:
    """Mostly white, like wire and melamine closet shelves; sometimes wood."""
    return textures.pick_colour(rng, textures.WOODS + ((238, 238, 234),) * 6, jitter=0.05)


def _shelving(
    rng: np.random.Generator,
    start: NDArray,
    direction: NDArray,
    inward: NDArray,
    length: float,
    depth: float,
    top_m: float,
) -> list[Solid]:
    wood, ends = _shelf_colour(rng), (0.05, length - 0.05)
    solids = [
        _box_along(start, direction, inward, (end - 0.01, end + 0.01), (0.0, depth), (0.0, top_m), wood, (0.02, 0.03))
        for end in ends
    ]
    heights = np.linspace(0.1, top_m - _BOARD_M, int(rng.integers(4, 8)))
    for low, high in zip(heights[:-1], heights[1:]):
        solids.append(
            _box_along(start, direction, inward, ends, (0.0, depth), (low, low + _BOARD_M), wood, (0.02, 0.03))
        )
        position = ends[0] + 0.03
        while position < ends[1] - 0.15:
            width = rng.uniform(0.12, 0.45)
            if rng.random() < 0.7 and position + width < ends[1] - 0.03:
                colour = textures.pick_colour(rng, FABRICS + ((180, 40, 40), (40, 70, 140), (210, 190, 150)), 0.15)
                top = low + _BOARD_M + rng.uniform(0.3, 0.9) * (high - low - _BOARD_M)
                solids.append(
                    _box_along(
                        start,
                        direction,
                        inward,
                        (position, position + width),
                        (0.02, depth * rng.uniform(0.6, 0.95)),
                        (low + _BOARD_M, top),
                        colour,
                        (0.01, 0.15),
                    )
                )
            position += width + rng.uniform(0.01, 0.1)
    return solids


def _hanging_clothes(
    rng: np.random.Generator,
    start: NDArray,
    direction: NDArray,
    inward: NDArray,
    length: float,
    depth: float,
    top_m: float,
) -> list[Solid]:
    wood, ends = _shelf_colour(rng), (0.05, length - 0.05)
    solids = [_box_along(start, direction, inward, ends, (0.0, depth), (0.0, 0.12), wood, (0.02, 0.03))]
    position = ends[0]
    while position < ends[1] - 0.05:
        width = min(rng.uniform(0.2, 0.9), ends[1] - position)
        bottom = rng.uniform(0.9, 1.1) if rng.random() < 0.7 else rng.uniform(0.3, 0.6)
        colour = textures.pick_colour(rng, FABRICS + ((150, 30, 40), (30, 50, 110), (220, 220, 215)), 0.2)
        solids.append(
            _box_along(
                start,
                direction,
                inward,
                (position, position + width),
                (0.03, depth),
                (bottom, min(top_m, rng.uniform(1.8, 1.95))),
                colour,
                (0.015, 0.3),
            )
        )
        position += width
    return solids
