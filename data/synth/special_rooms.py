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
* **Plain closet** (``SynthConfig.plain_closet_probability`` of the closets): what the closets of
  the ZInD tour look like beside the renders above, which had their opening as a small door at
  the far end and coloured, decorated walls. Here the one opening spans 60–90 % of a wall and
  reaches 2.0–2.4 m or the ceiling (``plain_closet_opening``), so the lit room beyond fills a
  third of the view; the walls are plain white paint without decor (``PLAIN_CLOSET_WALLS``), the
  floor mostly carpet, and the shelving is white wire shelving (``wire_shelving``): thin boards
  high on the walls that leave the wall–floor line in view. With ``sliding_closet_probability``
  a plain closet's longest wall is all opening instead, its sliding leaves stacked at one end
  (``sliding_closet_openings``), as in the ZInD closets, whose plan then runs into the bedroom.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon, box

from seg2reg.data.synth import textures
from seg2reg.data.synth.furniture import FABRICS, Solid
from seg2reg.data.synth.openings import Opening, RoomShell, wall_frames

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
_PLAIN_OPENING_FRACTION = (0.6, 0.9)
_CASING_M = 0.12
_WIRE_DEPTH_M = (0.3, 0.4)
_WIRE_DOOR_REACH_M = 0.1

PLAIN_CLOSET_WALLS: textures.Material = ("paint", lambda r, s, t: textures.paint(r, s, t, textures.WALL_WHITES))
"""Plain white or off-white paint, the walls of the closets in real tours."""
PLAIN_CLOSET_FLOOR: textures.Material = ("carpet", textures.carpet)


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


def closet_fittings(rng: np.random.Generator, shell: RoomShell) -> tuple[Solid, ...]:
    """Shelving or hanging clothes along every wall without a door, clear of the camera and the door.

    Each wall gets one unit spanning the wall less 5 cm at each end: shelving (side panels, 4–7
    boards from 0.1 m up to 2.1 m, boxes and folded clothes on the boards) or a rail of hanging
    clothes (a fabric block from 0.9–1.1 m up to 1.8–1.95 m above a shoe shelf). A unit that
    would come within 0.3 m of the camera is made shallower, or left out.
    """

    def fitted_unit(rng: np.random.Generator) -> tuple[float, UnitMaker]:
        hanging = rng.random() < 0.5
        return rng.uniform(*(_CLOTHES_DEPTH_M if hanging else _SHELF_DEPTH_M)), (
            _hanging_clothes if hanging else _shelving
        )

    return _line_walls(rng, shell, min(2.1, shell.ceiling_m - 0.1), fitted_unit, None)


def plain_closet_opening(rng: np.random.Generator, polygon_m: NDArray[np.float64], ceiling_m: float) -> Opening:
    """The one wide opening of a plain closet: 60–90 % of a wall (chosen in proportion to its length squared),
    a cased doorway up to 2.0–2.4 m or an uncased opening up to the ceiling or a 10–35 cm soffit."""
    starts, directions, lengths, inward = wall_frames(polygon_m)
    k = int(rng.choice(len(lengths), p=lengths**2 / (lengths**2).sum()))
    widest = float(lengths[k]) - 2 * _CASING_M
    width = min(max(rng.uniform(*_PLAIN_OPENING_FRACTION) * float(lengths[k]), 0.8), widest)
    start = _CASING_M + (widest - width) * rng.random()
    if rng.random() < 0.5:
        kind, top = "doorway", min(rng.uniform(2.0, 2.4), ceiling_m - 0.08)
    else:
        kind, top = "opening", ceiling_m if rng.random() < 0.4 else ceiling_m - rng.uniform(0.1, 0.35)
    centre = starts[k] + directions[k] * (start + width / 2)
    return Opening(kind, k, float(start), float(start + width), 0.0, float(top), centre, inward[k])


def sliding_closet_openings(
    rng: np.random.Generator, polygon_m: NDArray[np.float64], ceiling_m: float
) -> tuple[Opening, Opening]:
    """A closet whose longest wall is all opening, as with sliding or bifold doors: from 5–15 cm
    returns at each end, floor to a header 5–30 cm below the ceiling, the door leaves (30–50 % of
    the width, a closed ``door``) stacked at one end and the rest an uncased ``opening``."""
    starts, directions, lengths, inward = wall_frames(polygon_m)
    k = int(np.argmax(lengths))
    return_m, top = rng.uniform(0.05, 0.15), ceiling_m - rng.uniform(0.05, 0.3)
    low, high = return_m, float(lengths[k]) - return_m
    split = low + (high - low) * rng.uniform(0.3, 0.5)
    if rng.random() < 0.5:  # the leaves at the wall's end instead of its start
        split = low + high - split
        parts = (("opening", low, split), ("door", split, high))
    else:
        parts = (("door", low, split), ("opening", split, high))
    door, opening = sorted(
        (Opening(kind, k, a, b, 0.0, top, starts[k] + directions[k] * (a + b) / 2, inward[k]) for kind, a, b in parts),
        key=lambda o: o.kind,
    )
    return door, opening


def wire_shelving(rng: np.random.Generator, shell: RoomShell) -> tuple[Solid, ...]:
    """White wire shelving along the walls without the opening, as in the walk-in closets of real
    tours: per wall (each with probability 0.8), a top shelf at 1.55–1.85 m, often a second at
    0.95–1.1 m and sometimes a shoe shelf, each a 2 cm board with a 5 cm front lip, 30–40 cm deep,
    nearly empty. The boards hide little of the wall–floor line, unlike ``closet_fittings``."""

    def wire_unit(rng: np.random.Generator) -> tuple[float, UnitMaker] | None:
        return (rng.uniform(*_WIRE_DEPTH_M), _wire_unit) if rng.random() < 0.8 else None

    return _line_walls(rng, shell, min(1.85, shell.ceiling_m - 0.3), wire_unit, _WIRE_DOOR_REACH_M)


@dataclass(frozen=True)
class _Unit:
    """Where a unit stands: along the wall from ``start`` (unit ``direction``, ``inward`` normal,
    ``length`` m), 5 cm short of each end, ``depth`` m into the room."""

    start: NDArray
    direction: NDArray
    inward: NDArray
    length: float
    depth: float

    @property
    def ends(self) -> tuple[float, float]:
        """The unit's extent along the wall, m from its start."""
        return 0.05, self.length - 0.05

    def footprint(self) -> Polygon:
        a, b = self.start + self.direction * 0.05, self.start + self.direction * (self.length - 0.05)
        return Polygon([a, b, b + self.inward * self.depth, a + self.inward * self.depth])

    def box(
        self,
        along: tuple[float, float],
        out: tuple[float, float],
        heights: tuple[float, float],
        albedo: NDArray,
        grain: tuple[float, float],
    ) -> Solid:
        """A box spanning ``along`` (m from the wall's start) × ``out`` (m from the wall) × ``heights``."""
        centre = self.start + self.direction * (sum(along) / 2) + self.inward * (sum(out) / 2 + 0.005)
        half = np.array([(along[1] - along[0]) / 2, (out[1] - out[0]) / 2])
        yaw = float(np.arctan2(self.direction[1], self.direction[0]))
        return Solid(centre, half, yaw, heights[0], heights[1], albedo, grain_m=grain[0], grain_amplitude=grain[1])


UnitMaker = Callable[[np.random.Generator, _Unit, float], list[Solid]]
"""Builds one unit along a wall: (rng, where it stands, top_m) → solids."""


def _line_walls(
    rng: np.random.Generator,
    shell: RoomShell,
    top_m: float,
    draw_unit: Callable[[np.random.Generator], tuple[float, UnitMaker] | None],
    door_reach_m: float | None,
) -> tuple[Solid, ...]:
    """One unit (``draw_unit``: its depth and maker, or None for a bare wall) along every wall of at
    least 0.5 m without a door, made 10 cm shallower until it keeps 0.3 m from the camera and clear
    of the doors, or left out below 0.2 m deep. A door's clear zone reaches ``door_reach_m`` into
    the room (None: its width + 0.15 m, a door leaf's swing)."""
    starts, directions, lengths, inward = wall_frames(shell.polygon_m)
    door_openings = [o for o in shell.openings if o.kind != "window"]
    door_walls = {o.edge for o in door_openings}
    camera_zone = shapely.Point(shell.camera_m).buffer(_CAMERA_CLEARANCE_M)
    doors = shapely.union_all([_door_clearance(o, door_reach_m) for o in door_openings] or [Polygon()])
    solids: list[Solid] = []
    for k in range(len(lengths)):
        if k in door_walls or lengths[k] < 0.5:
            continue
        unit = draw_unit(rng)
        if unit is None:
            continue
        depth, maker = unit
        while depth >= 0.2:
            unit = _Unit(starts[k], directions[k], inward[k], lengths[k], depth)
            footprint = unit.footprint()
            if not footprint.intersects(camera_zone) and not footprint.intersects(doors):
                solids.extend(maker(rng, unit, top_m))
                break
            depth -= 0.1
    return tuple(solids)


def _wire_unit(rng: np.random.Generator, unit: _Unit, top_m: float) -> list[Solid]:
    white = textures.pick_colour(rng, ((238, 238, 234), (226, 226, 222)), jitter=0.03)
    ends, depth = unit.ends, unit.depth
    heights = [min(top_m, rng.uniform(1.55, 1.85))]
    if rng.random() < 0.6:
        heights.append(rng.uniform(0.95, 1.1))
    if rng.random() < 0.3:
        heights.append(rng.uniform(0.25, 0.35))
    solids = []
    for height in heights:
        solids.append(unit.box(ends, (0.0, depth), (height, height + 0.02), white, (0.01, 0.1)))
        solids.append(unit.box(ends, (depth - 0.015, depth), (height - 0.05, height), white, (0.01, 0.1)))
    if rng.random() < 0.3:
        position = rng.uniform(ends[0], max(ends[0], ends[1] - 0.5))
        colour = textures.pick_colour(rng, FABRICS + ((210, 190, 150),), 0.15)
        low = heights[0] + 0.02
        along = (position, position + rng.uniform(0.25, 0.5))
        solids.append(unit.box(along, (0.02, depth * 0.9), (low, low + rng.uniform(0.15, 0.35)), colour, (0.01, 0.15)))
    return solids


def _door_clearance(opening: Opening, reach_m: float | None) -> Polygon:
    along = np.array([opening.inward_normal[1], -opening.inward_normal[0]])
    half = (opening.end_m - opening.start_m) / 2 + _DOOR_CLEARANCE_M
    reach = (opening.end_m - opening.start_m) + _DOOR_CLEARANCE_M if reach_m is None else reach_m
    return Polygon(
        [
            opening.centre_xy + s * half * along + d * opening.inward_normal
            for s, d in ((-1, -0.05), (1, -0.05), (1, reach), (-1, reach))
        ]
    )


def _shelf_colour(rng: np.random.Generator) -> NDArray[np.float32]:
    """Mostly white, like wire and melamine closet shelves; sometimes wood."""
    return textures.pick_colour(rng, textures.WOODS + ((238, 238, 234),) * 6, jitter=0.05)


def _shelving(rng: np.random.Generator, unit: _Unit, top_m: float) -> list[Solid]:
    wood, ends, depth = _shelf_colour(rng), unit.ends, unit.depth
    solids = [unit.box((end - 0.01, end + 0.01), (0.0, depth), (0.0, top_m), wood, (0.02, 0.03)) for end in ends]
    heights = np.linspace(0.1, top_m - _BOARD_M, int(rng.integers(4, 8)))
    for low, high in zip(heights[:-1], heights[1:]):
        solids.append(unit.box(ends, (0.0, depth), (low, low + _BOARD_M), wood, (0.02, 0.03)))
        position = ends[0] + 0.03
        while position < ends[1] - 0.15:
            width = rng.uniform(0.12, 0.45)
            if rng.random() < 0.7 and position + width < ends[1] - 0.03:
                colour = textures.pick_colour(rng, FABRICS + ((180, 40, 40), (40, 70, 140), (210, 190, 150)), 0.15)
                top = low + _BOARD_M + rng.uniform(0.3, 0.9) * (high - low - _BOARD_M)
                out = (0.02, depth * rng.uniform(0.6, 0.95))
                solids.append(unit.box((position, position + width), out, (low + _BOARD_M, top), colour, (0.01, 0.15)))
            position += width + rng.uniform(0.01, 0.1)
    return solids


def _hanging_clothes(rng: np.random.Generator, unit: _Unit, top_m: float) -> list[Solid]:
    wood, ends, depth = _shelf_colour(rng), unit.ends, unit.depth
    solids = [unit.box(ends, (0.0, depth), (0.0, 0.12), wood, (0.02, 0.03))]
    position = ends[0]
    while position < ends[1] - 0.05:
        width = min(rng.uniform(0.2, 0.9), ends[1] - position)
        bottom = rng.uniform(0.9, 1.1) if rng.random() < 0.7 else rng.uniform(0.3, 0.6)
        colour = textures.pick_colour(rng, FABRICS + ((150, 30, 40), (30, 50, 110), (220, 220, 215)), 0.2)
        heights = (bottom, min(top_m, rng.uniform(1.8, 1.95)))
        solids.append(unit.box((position, position + width), (0.03, depth), heights, colour, (0.015, 0.3)))
        position += width
    return solids
