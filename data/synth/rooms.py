"""Random room footprints and camera positions, in metres.

A footprint is generated in a *local* frame whose axes follow the room's main walls, then
the camera is placed inside it; ``RoomGeometry`` keeps both frames so that textures stay
aligned with the walls while the image sees the room at a random yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon, box

from seg2reg.data.synth.config import SynthConfig
from seg2reg.data.synth.special_rooms import closet_footprint, hallway_footprint
from seg2reg.service.core.geometry.polygon import orient_counterclockwise

_GRID_M = 0.05
_MIN_WALL_M = 0.25
_MIN_INTERIOR_ANGLE = np.deg2rad(60.0)
_MAX_TRIES = 60
_NARROW_PROBABILITY = 0.2
_NARROW_ASPECT = (0.12, 0.45)
_MIN_NARROW_WIDTH_M = 0.9
_MIN_CHAMFER_M = 0.3
_MIN_WALL_GAP_M = 0.01
"""Walls (non-adjacent edges) closer than this meet: the room is pinched and is drawn again."""
SHAPE_KINDS = ("cuboid", "ltu", "manhattan", "non_manhattan")


@dataclass(frozen=True)
class RoomGeometry:
    """One room.

    Attributes:
        local_polygon_m: (K, 2) float64 CCW footprint in the room's local frame, metres.
        camera_local_m: (2,) camera position in the local frame, metres.
        yaw: rotation (radians) from the local frame to the camera frame.
        ceiling_height_m: floor-to-ceiling height.
        camera_height_m: camera-above-floor height.
        kind: which of ``SHAPE_KINDS`` generated it, or "hallway" / "closet".
    """

    local_polygon_m: NDArray[np.float64]
    camera_local_m: NDArray[np.float64]
    yaw: float
    ceiling_height_m: float
    camera_height_m: float
    kind: str

    def to_camera_frame(self, points_local_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 2) local-frame points → camera frame (paper frame, camera at the origin), metres."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rel = np.asarray(points_local_m, dtype=np.float64) - self.camera_local_m
        return np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1)

    def to_local_frame(self, points_camera_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 2) camera-frame points → local frame, metres; the inverse of ``to_camera_frame``."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        p = np.asarray(points_camera_m, dtype=np.float64)
        local = np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)
        return local + self.camera_local_m

    @property
    def polygon_m(self) -> NDArray[np.float64]:
        """(K, 2) CCW footprint in the camera frame, metres (rotation keeps the orientation)."""
        return self.to_camera_frame(self.local_polygon_m)


def sample_room(rng: np.random.Generator, config: SynthConfig, room_type: str = "room") -> RoomGeometry:
    """Draw a room footprint, heights, a camera position inside it and a yaw.

    ``room_type`` (``special_rooms.ROOM_TYPES``): "room" draws the footprint kind from
    ``config.shape_weights``; "hallway" and "closet" use their own footprints."""
    if room_type == "room":
        weights = np.asarray(config.shape_weights, dtype=np.float64)
        kind = SHAPE_KINDS[rng.choice(len(SHAPE_KINDS), p=weights / weights.sum())]
    else:
        kind = room_type
    for attempt in range(_MAX_TRIES):
        if attempt == _MAX_TRIES // 2 and room_type == "room":
            kind = "cuboid"
        scale = float(np.exp(rng.uniform(*np.log(config.room_scale_m))))
        vertices = _clean_vertices(_FOOTPRINTS[kind](rng, scale))
        if vertices is None or not 4 <= len(vertices) <= config.max_corners:
            continue
        camera = _camera_position(rng, Polygon(vertices), config.camera_wall_margin_m)
        if camera is None:
            continue
        ceiling = rng.uniform(*config.ceiling_height_m)
        camera_height = rng.uniform(config.camera_height_m[0], min(config.camera_height_m[1], ceiling - 0.3))
        return RoomGeometry(
            local_polygon_m=vertices,
            camera_local_m=camera,
            yaw=float(rng.uniform(-np.pi, np.pi)),
            ceiling_height_m=float(ceiling),
            camera_height_m=float(camera_height),
            kind=kind,
        )
    raise RuntimeError("synthetic room generation did not converge; SynthConfig ranges are too narrow")


def _snap(value: float) -> float:
    return round(value / _GRID_M) * _GRID_M


def _cuboid(rng: np.random.Generator, scale: float) -> Polygon:
    """A box ``scale`` long; one in ``_NARROW_PROBABILITY`` is a corridor-like narrow room."""
    if rng.random() < _NARROW_PROBABILITY:
        return box(0.0, 0.0, _snap(scale), _snap(max(scale * rng.uniform(*_NARROW_ASPECT), _MIN_NARROW_WIDTH_M)))
    return box(0.0, 0.0, _snap(scale), _snap(scale * rng.uniform(0.45, 1.0)))


def _notch(rng: np.random.Generator, w: float, d: float, corner: bool) -> Polygon:
    """A rectangle cut out of the (w × d) base at a corner or in the middle of a side."""
    nw, nd = _snap(w * rng.uniform(0.2, 0.6)), _snap(d * rng.uniform(0.2, 0.6))
    side = rng.integers(4)
    if corner:
        x0 = 0.0 if side in (0, 3) else w - nw
        y0 = 0.0 if side in (0, 1) else d - nd
        return box(x0 - 1.0 * (x0 == 0), y0 - 1.0 * (y0 == 0), x0 + nw + 1.0 * (x0 > 0), y0 + nd + 1.0 * (y0 > 0))
    if side % 2 == 0:
        x0 = _snap(rng.uniform(0.15, 0.85 - nw / w) * w)
        y0 = -1.0 if side == 0 else d - nd
        return box(x0, y0, x0 + nw, y0 + nd + 1.0)
    y0 = _snap(rng.uniform(0.15, 0.85 - nd / d) * d)
    x0 = -1.0 if side == 1 else w - nw
    return box(x0, y0, x0 + nw + 1.0, y0 + nd)


def _ltu(rng: np.random.Generator, scale: float) -> Polygon:
    base = _cuboid(rng, scale)
    _, _, w, d = base.bounds
    pattern = rng.choice(["L", "T", "U"])
    if pattern == "L":
        return base.difference(_notch(rng, w, d, corner=True))
    if pattern == "U":
        return base.difference(_notch(rng, w, d, corner=False))
    first = _notch(rng, w, d, corner=True)
    mirrored = shapely.affinity.scale(first, xfact=-1.0, origin=((w / 2), 0.0))
    return base.difference(first).difference(mirrored)


def _manhattan(rng: np.random.Generator, scale: float) -> Polygon:
    shape = _cuboid(rng, scale)
    for _ in range(int(rng.integers(2, 13))):
        minx, miny, maxx, maxy = shape.bounds
        w, d = maxx - minx, maxy - miny
        if rng.random() < 0.5:
            cut = shapely.affinity.translate(_notch(rng, w, d, corner=rng.random() < 0.5), minx, miny)
            candidate = shape.difference(cut)
        else:
            pw, pd = _snap(w * rng.uniform(0.15, 0.5)), _snap(d * rng.uniform(0.15, 0.5))
            x0 = _snap(rng.uniform(minx - pw * 0.6, maxx - pw * 0.4))
            y0 = _snap(rng.uniform(miny - pd * 0.6, maxy - pd * 0.4))
            candidate = shape.union(box(x0, y0, x0 + pw, y0 + pd))
        if isinstance(candidate, Polygon) and candidate.is_valid:
            shape = Polygon(candidate.exterior)
    return shape


def _non_manhattan(rng: np.random.Generator, scale: float) -> Polygon:
    shape = _cuboid(rng, scale) if rng.random() < 0.55 else _ltu(rng, scale)
    if not isinstance(shape, Polygon):
        return shape
    for _ in range(int(rng.integers(1, 3))):
        shape = _NON_MANHATTAN_EDITS[rng.integers(len(_NON_MANHATTAN_EDITS))](rng, shape)
        if not isinstance(shape, Polygon):
            return shape
    return shape


def _chamfer(rng: np.random.Generator, shape: Polygon) -> Polygon:
    """Cut a corner with a straight wall (45° cuts make the 135° corners of many rooms)."""
    corner = np.asarray(shape.exterior.coords[int(rng.integers(len(shape.exterior.coords) - 1))])
    largest = 0.35 * np.sqrt(shape.area)
    if largest < _MIN_CHAMFER_M:  # a room under 0.73 m² keeps its corners
        return shape
    size = rng.uniform(_MIN_CHAMFER_M, largest)
    angle = rng.uniform(0.0, 2.0 * np.pi) if rng.random() < 0.3 else rng.integers(8) * np.pi / 4 + np.pi / 8
    direction = np.array([np.cos(angle), np.sin(angle)])
    normal = np.array([-direction[1], direction[0]])
    far = 3.0 * np.sqrt(shape.area)
    origin = corner + size * normal
    cutter = Polygon(
        [
            origin - far * direction,
            origin + far * direction,
            origin + far * direction + far * normal,
            origin - far * direction + far * normal,
        ]
    )
    if not cutter.buffer(-0.01).contains(shapely.Point(corner)):
        cutter = Polygon(
            [
                origin - far * direction,
                origin + far * direction,
                origin + far * direction - far * normal,
                origin - far * direction - far * normal,
            ]
        )
    result = shape.difference(cutter)
    return result if result.area > 0.55 * shape.area else shape


def _bay(rng: np.random.Generator, shape: Polygon) -> Polygon:
    """Add a trapezoidal bay on a long wall (its side walls meet the wall at ~135°)."""
    coords = np.asarray(shape.exterior.coords)
    edges = coords[1:] - coords[:-1]
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    k = int(np.argmax(lengths * rng.uniform(0.5, 1.0, len(lengths))))
    if lengths[k] < 1.8:
        return shape
    along = edges[k] / lengths[k]
    outward = np.array([along[1], -along[0]]) * (1.0 if shape.exterior.is_ccw else -1.0)
    width = rng.uniform(1.2, min(3.0, lengths[k] - 0.5))
    depth = rng.uniform(0.35, 0.9)
    splay = min(depth * np.tan(rng.uniform(np.deg2rad(30), np.deg2rad(50))), 0.4 * width)
    start = coords[k] + along * rng.uniform(0.2, lengths[k] - width - 0.2) - outward * 0.01
    bay = Polygon(
        [
            start,
            start + along * width,
            start + along * (width - splay) + outward * depth,
            start + along * splay + outward * depth,
        ]
    )
    if not (bay.is_valid and shape.is_valid):
        return shape
    return shape.union(bay)


def _angled_wall(rng: np.random.Generator, shape: Polygon) -> Polygon:
    """Move one vertex so that two walls become oblique."""
    coords = np.asarray(shape.exterior.coords)[:-1].copy()
    k = int(rng.integers(len(coords)))
    coords[k] += rng.uniform(-0.25, 0.25, 2) * np.sqrt(shape.area)
    candidate = Polygon(coords)
    return candidate if candidate.is_valid and candidate.area > 0.5 * shape.area else shape


_NON_MANHATTAN_EDITS = (_chamfer, _chamfer, _bay, _angled_wall)
_FOOTPRINTS = {
    "cuboid": _cuboid,
    "ltu": _ltu,
    "manhattan": _manhattan,
    "non_manhattan": _non_manhattan,
    "hallway": hallway_footprint,
    "closet": closet_footprint,
}


def _clean_vertices(shape: object) -> NDArray[np.float64] | None:
    """Exterior ring without collinear/duplicate vertices, CCW; None if the room is unusable."""
    if not isinstance(shape, Polygon) or not shape.is_valid or shape.is_empty:
        return None
    ring = np.asarray(shape.exterior.coords)[:-1]
    for _ in range(len(ring)):
        prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        a, b = ring - prev, nxt - ring
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        short = np.hypot(a[:, 0], a[:, 1]) < 1e-6
        drop = (np.abs(cross) < 1e-6 * (np.hypot(*a.T) * np.hypot(*b.T) + 1e-12)) | short
        if not drop.any():
            break
        ring = ring[~drop]
    if len(ring) < 4:
        return None
    ring = orient_counterclockwise(ring)
    edges = np.roll(ring, -1, axis=0) - ring
    if np.hypot(edges[:, 0], edges[:, 1]).min() < _MIN_WALL_M:
        return None
    incoming, outgoing = -np.roll(edges, 1, axis=0), edges
    cos_angle = np.sum(incoming * outgoing, axis=1) / (np.hypot(*incoming.T) * np.hypot(*outgoing.T))
    if np.arccos(np.clip(cos_angle, -1, 1)).min() < _MIN_INTERIOR_ANGLE:
        return None
    if _min_wall_gap(ring) < _MIN_WALL_GAP_M:
        return None
    return ring.astype(np.float64)


def _min_wall_gap(ring: NDArray[np.float64]) -> float:
    """Smallest distance from a vertex of the (K, 2) ring to an edge not ending at it.

    Union and difference of boxes can leave a vertex on another wall, or two walls overlapping
    along a line, in exact arithmetic; rounding makes GEOS call the ring simple, but a rotation
    of it may not be (such rooms stopped training runs)."""
    starts, vectors = ring, np.roll(ring, -1, axis=0) - ring
    rel = ring[:, None, :] - starts[None, :, :]  # (vertex, edge, 2)
    t = np.clip(np.einsum("vek,ek->ve", rel, vectors) / np.einsum("ek,ek->e", vectors, vectors), 0.0, 1.0)
    distance = np.linalg.norm(rel - t[..., None] * vectors[None], axis=2)
    k = len(ring)
    own = (np.arange(k)[:, None] == np.arange(k)[None, :]) | (np.arange(k)[:, None] == (np.arange(k)[None, :] + 1) % k)
    return float(distance[~own].min())


def _camera_position(rng: np.random.Generator, footprint: Polygon, margin_m: float) -> NDArray[np.float64] | None:
    """A random point at least ``margin_m`` inside the footprint, or None.

    Half of the time the best of three uniform candidates (farthest from the walls) is kept,
    which biases toward the open middle of the room as photographers do, without excluding
    positions near walls or behind corners.
    """
    inner = footprint.buffer(-margin_m)
    if inner.is_empty or inner.area < 0.05:
        return None
    minx, miny, maxx, maxy = inner.bounds
    wanted = 3 if rng.random() < 0.5 else 1
    candidates: list[NDArray[np.float64]] = []
    for _ in range(200):
        point = np.array([rng.uniform(minx, maxx), rng.uniform(miny, maxy)])
        if inner.contains(shapely.Point(point)):
            candidates.append(point)
            if len(candidates) == wanted:
                break
    if not candidates:
        return None
    return max(candidates, key=lambda p: footprint.exterior.distance(shapely.Point(p)))
