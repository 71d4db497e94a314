"""Furniture-like boxes and cylinders: placement in the room and per-pixel ray tracing.

Objects stand on the floor (local frame, metres, heights above the floor). They occlude the
wall–floor boundary exactly as real furniture does; the layout labels ignore them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from seg2reg.data.synth import textures
from seg2reg.data.synth.openings import Opening, RoomShell, wall_frames

FABRICS = ((120, 112, 104), (70, 76, 88), (150, 138, 120), (200, 196, 188), (96, 60, 50), (60, 80, 70), (40, 40, 42))


@dataclass(frozen=True)
class Solid:
    """A box (``radius`` = 0) or a vertical cylinder (``half_size`` unused) on the floor.

    Attributes:
        centre: (2,) local xy of the footprint centre, metres.
        half_size: (2,) half extents along the box's own axes, metres.
        yaw: angle of the box's first axis in the local frame, radians.
        bottom_m, top_m: height range above the floor, metres.
        albedo: (3,) linear RGB.
        radius: cylinder radius (0, the default, for a box), metres.
        grain_m: cell size of the surface's fabric/wood-like variation, metres.
        grain_amplitude: relative strength of that variation.
    """

    centre: NDArray[np.float64]
    half_size: NDArray[np.float64]
    yaw: float
    bottom_m: float
    top_m: float
    albedo: NDArray[np.float32]
    radius: float = 0.0
    grain_m: float = 0.02
    grain_amplitude: float = 0.05

    def footprint(self) -> NDArray[np.float64]:
        """(N, 2) local footprint polygon."""
        if self.radius > 0:
            angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            return self.centre + self.radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        axes = np.array([[np.cos(self.yaw), np.sin(self.yaw)], [-np.sin(self.yaw), np.cos(self.yaw)]])
        signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
        return self.centre + (signs * self.half_size) @ axes


_WALL_PIECES = (  # (width, depth, height) ranges in metres: beds, sofas, cabinets, wardrobes, shelves, desks
    ((1.4, 2.0), (1.9, 2.1), (0.45, 0.65)),
    ((1.5, 2.4), (0.8, 1.0), (0.75, 0.95)),
    ((0.6, 1.8), (0.4, 0.6), (0.7, 1.0)),
    ((0.9, 2.2), (0.55, 0.65), (1.8, 2.2)),
    ((0.6, 1.2), (0.3, 0.4), (1.2, 2.0)),
    ((1.0, 1.6), (0.55, 0.75), (0.72, 0.78)),
)


def sample_furniture(rng: np.random.Generator, shell: RoomShell, count: tuple[int, int]) -> tuple[Solid, ...]:
    """Up to ``count`` non-overlapping pieces inside the room, below the ceiling, clear of the camera and doors."""
    polygon_m, ceiling_m = shell.polygon_m, shell.ceiling_m
    room = Polygon(polygon_m).buffer(-0.02)
    blocked = [shapely.Point(shell.camera_m).buffer(0.45)]
    blocked += [_door_zone(o) for o in shell.openings if o.kind != "window"]
    pieces: list[Solid] = []
    for _ in range(int(rng.integers(count[0], count[1] + 1)) * 3):
        if len(pieces) >= count[1]:
            break
        group = _against_wall(rng, polygon_m, ceiling_m) if rng.random() < 0.6 else _free_standing(rng, polygon_m)
        grain = (float(rng.uniform(0.005, 0.04)), float(rng.uniform(0.02, 0.12)))
        group = [dataclasses.replace(solid, grain_m=grain[0], grain_amplitude=grain[1]) for solid in group]
        shapes = [Polygon(s.footprint()) for s in group]
        union = shapely.union_all(shapes)
        if room.contains(union) and not any(union.intersects(b) for b in blocked):
            pieces.extend(group)
            blocked.append(union.buffer(0.05))
    camera_zone = shapely.Point(shell.camera_m).buffer(0.3)
    for leaf in _open_door_leaves(rng, shell.openings):
        shape = Polygon(leaf.footprint())
        if room.contains(shape) and not shape.intersects(camera_zone):
            pieces.append(leaf)
    return tuple(pieces)


def _open_door_leaves(rng: np.random.Generator, openings: Sequence[Opening]) -> list[Solid]:
    """Door leaves swung 60–110° into the room at half of the narrow open doorways."""
    leaves = []
    for opening in openings:
        width = opening.end_m - opening.start_m
        if opening.kind != "doorway" or width > 1.0 or rng.random() < 0.5:
            continue
        wall = np.array([opening.inward_normal[1], -opening.inward_normal[0]])
        angle = rng.uniform(np.deg2rad(60), np.deg2rad(110))
        at_start = rng.random() < 0.5
        hinge = opening.centre_xy + wall * (-width / 2 if at_start else width / 2)
        leaf_dir = (1 if at_start else -1) * np.cos(angle) * wall + np.sin(angle) * opening.inward_normal
        centre = hinge + leaf_dir * (width / 2 + 0.01)
        albedo = textures.pick_colour(rng, textures.WOODS + ((244, 244, 240),) * 3, jitter=0.05)
        yaw = float(np.arctan2(leaf_dir[1], leaf_dir[0]))
        leaves.append(Solid(centre, np.array([width / 2 - 0.01, 0.02]), yaw, 0.01, opening.top_m - 0.01, albedo))
    return leaves


def _door_zone(opening: Opening) -> Polygon:
    along = np.array([opening.inward_normal[1], -opening.inward_normal[0]])
    half = (opening.end_m - opening.start_m) / 2 + 0.1
    corners = [
        opening.centre_xy + s * half * along + d * opening.inward_normal
        for s, d in ((-1, -0.1), (1, -0.1), (1, 0.9), (-1, 0.9))
    ]
    return Polygon(corners)


def _against_wall(rng: np.random.Generator, polygon_m: NDArray, ceiling_m: float) -> list[Solid]:
    starts, directions, lengths, inward = wall_frames(polygon_m)
    k = int(rng.integers(len(lengths)))
    width_r, depth_r, height_r = _WALL_PIECES[int(rng.integers(len(_WALL_PIECES)))]
    width, depth = rng.uniform(*width_r), rng.uniform(*depth_r)
    height = min(rng.uniform(*height_r), ceiling_m - rng.uniform(0.15, 0.5))
    if lengths[k] < width + 0.1:
        return []
    if rng.random() < 0.15:
        return [_upper_cabinet(rng, starts[k], directions[k], inward[k], lengths[k], ceiling_m)]
    along = rng.uniform(width / 2 + 0.05, lengths[k] - width / 2 - 0.05)
    centre = starts[k] + directions[k] * along + inward[k] * (depth / 2 + rng.uniform(0.02, 0.08))
    yaw = float(np.arctan2(directions[k][1], directions[k][0]))
    albedo = textures.pick_colour(rng, FABRICS + textures.WOODS + ((235, 235, 232),), jitter=0.1)
    body = Solid(centre, np.array([width / 2, depth / 2]), yaw, 0.0, height, albedo)
    if rng.random() < 0.3 or height > 1.2:
        return [body]
    gap = rng.uniform(0.08, 0.15)
    plinth = Solid(centre, np.array([width / 2 - 0.04, depth / 2 - 0.04]), yaw, 0.0, gap, albedo * 0.3)
    top = Solid(centre, np.array([width / 2, depth / 2]), yaw, gap, height, albedo)
    return [plinth, top]


def _upper_cabinet(
    rng: np.random.Generator, start: NDArray, direction: NDArray, inward: NDArray, length: float, ceiling_m: float
) -> Solid:
    """Kitchen-style wall cabinet hanging from ~1.45 m up to (or near) the ceiling."""
    width = rng.uniform(0.6, min(3.0, length - 0.1))
    depth = rng.uniform(0.3, 0.4)
    along = rng.uniform(width / 2 + 0.05, length - width / 2 - 0.05)
    centre = start + direction * along + inward * (depth / 2 + 0.01)
    top = ceiling_m - (0.0 if rng.random() < 0.4 else rng.uniform(0.05, 0.4))
    albedo = textures.pick_colour(rng, textures.WOODS + ((240, 240, 236),) * 2, jitter=0.06)
    return Solid(
        centre,
        np.array([width / 2, depth / 2]),
        float(np.arctan2(direction[1], direction[0])),
        rng.uniform(1.35, 1.6),
        min(top, ceiling_m - 0.005),
        albedo,
    )


def _free_standing(rng: np.random.Generator, polygon_m: NDArray) -> list[Solid]:
    low, high = polygon_m.min(axis=0), polygon_m.max(axis=0)
    centre = rng.uniform(low, high)
    albedo = textures.pick_colour(rng, textures.WOODS + FABRICS, jitter=0.1)
    kind = rng.random()
    if kind < 0.35:
        radius = rng.uniform(0.15, 0.35)
        return [Solid(centre, np.zeros(2), 0.0, 0.0, rng.uniform(0.3, 0.9), albedo, radius=radius)]
    yaw = float(rng.uniform(0, np.pi)) if rng.random() < 0.3 else float(rng.integers(4) * np.pi / 2)
    half = np.array([rng.uniform(0.3, 0.9), rng.uniform(0.25, 0.6)])
    top_h = rng.uniform(0.4, 0.8)
    table = [Solid(centre, half, yaw, top_h - 0.04, top_h, albedo)]
    axes = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        leg_centre = centre + (np.array([sx, sy]) * (half - 0.05)) @ axes
        table.append(Solid(leg_centre, np.array([0.025, 0.025]), yaw, 0.0, top_h - 0.04, albedo * 0.8))
    return table
