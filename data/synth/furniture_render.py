"""Ray tracing of furniture solids into a room render (camera frame, metres, z down).

Each solid is traced only inside its conservative image bounding box; hits nearer than the
room surface replace the pixel, lit with the scene's lights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth.furniture import Solid
from seg2reg.data.synth.lighting import Lighting, irradiance
from seg2reg.data.synth.render import RoomRender, ViewRays
from seg2reg.data.synth.rooms import RoomGeometry
from seg2reg.service.core.geometry import equirect

_BEVEL_M = 0.025


def trace_furniture(
    solids: Sequence[Solid], room: RoomGeometry, rays: ViewRays, lighting: Lighting, render: RoomRender
) -> None:
    """In place: draw every solid into ``render.radiance`` / ``render.depth_m`` where it is nearest."""
    for solid in solids:
        window = _image_window(solid, room, rays)
        if window is None:
            continue
        rows, cols = window
        sin_v, cos_v = rays.sin_v[rows], rays.cos_v[rows]
        dirs = rays.directions[cols].astype(np.float32)
        centre = room.to_camera_frame(solid.centre).astype(np.float32)
        z_top = np.float32(room.camera_height_m - solid.top_m)
        z_bottom = np.float32(room.camera_height_m - solid.bottom_m)
        view = _Window(centre, dirs, sin_v, cos_v, z_top, z_bottom, room.yaw)
        t, normal, bevel = (_cylinder_hits if solid.radius > 0 else _box_hits)(solid, view)
        depth = render.depth_m[np.ix_(rows, cols)]
        hit = np.isfinite(t) & (t < depth)
        if not hit.any():
            continue
        hr, hc = np.nonzero(hit)
        th = t[hr, hc]
        xy_cam = (th * cos_v[hr, 0])[:, None] * dirs[hc]
        points = np.concatenate(
            [room.to_local_frame(xy_cam), (room.camera_height_m - th * sin_v[hr, 0])[:, None]], axis=1
        )
        light = irradiance(lighting, points.astype(np.float32), normal[hr, hc])
        edge_shade = 0.72 + 0.28 * np.clip(bevel[hr, hc] / _BEVEL_M, 0.0, 1.0)
        variation = _surface_variation(points, solid.grain_m, solid.grain_amplitude)
        colour = solid.albedo[None, :] * light * (edge_shade * variation)[:, None]
        render.radiance[rows[hr], cols[hc]] = colour
        render.depth_m[rows[hr], cols[hc]] = th


def _surface_variation(points: NDArray, cell_m: float, amplitude: float) -> NDArray[np.float32]:
    """(N,) factors 1 ± amplitude, constant per ``cell_m`` cube of the local hit point (fabric/wood grain)."""
    cells = np.floor(points / cell_m)
    hashed = np.sin(cells @ np.array([12.9898, 78.233, 37.719])) * 43758.5453
    return (1.0 + amplitude * 2.0 * (hashed - np.floor(hashed) - 0.5)).astype(np.float32)


def _image_window(solid: Solid, room: RoomGeometry, rays: ViewRays) -> tuple[NDArray, NDArray] | None:
    """Conservative (rows, cols) index arrays covering the solid's projection (columns wrap)."""
    height, width = len(rays.tan_v), len(rays.directions)
    footprint = room.to_camera_frame(solid.footprint())
    centre = room.to_camera_frame(solid.centre)
    u_centre = float(np.arctan2(centre[0], centre[1]))
    rel = np.angle(np.exp(1j * (np.arctan2(footprint[:, 0], footprint[:, 1]) - u_centre)))
    distances = np.hypot(footprint[:, 0], footprint[:, 1])
    r_min = max(_distance_to_polygon(footprint), 1e-3)
    r_max = float(distances.max()) + solid.radius
    if solid.radius > 0:
        half_angle = float(np.arcsin(min(1.0, solid.radius / max(np.hypot(*centre), 1e-6))))
        rel = np.array([-half_angle, half_angle])
    first = int(np.floor(equirect.u_to_col(u_centre + rel.min(), width))) - 1
    last = int(np.ceil(equirect.u_to_col(u_centre + rel.max(), width))) + 1
    cols = np.arange(first, last + 1) % width
    zs = np.array([room.camera_height_m - solid.top_m, room.camera_height_m - solid.bottom_m])
    v = np.arctan2(zs[:, None], np.array([r_min, r_max])[None, :])
    top_row = int(np.floor(equirect.v_to_row(v.min(), height))) - 1
    bottom_row = int(np.ceil(equirect.v_to_row(v.max(), height))) + 1
    rows = np.arange(max(top_row, 0), min(bottom_row, height - 1) + 1)
    if len(rows) == 0 or len(cols) == 0:
        return None
    if len(cols) > width:  # the solid surrounds more than the full circle of view directions
        cols = np.arange(width)
    return rows, cols


def _distance_to_polygon(polygon: NDArray[np.float64]) -> float:
    """Distance from the origin to a convex polygon's boundary (the camera is outside it)."""
    starts, ends = polygon, np.roll(polygon, -1, axis=0)
    seg = ends - starts
    t = np.clip(np.sum(-starts * seg, axis=1) / np.maximum(np.sum(seg * seg, axis=1), 1e-12), 0, 1)
    closest = starts + t[:, None] * seg
    return float(np.hypot(closest[:, 0], closest[:, 1]).min())


@dataclass(frozen=True)
class _Window:
    """The rays of a solid's image window (R rows × C columns), camera frame, z down.

    Attributes:
        centre: (2,) float32 the solid's centre.
        dirs: (C, 2) float32 unit floor-plan direction of each column.
        sin_v, cos_v: (R, 1) of each row's elevation.
        z_top, z_bottom: the solid's top and bottom planes (z down: top < bottom).
        room_yaw: the room's local frame's rotation from the camera frame.
    """

    centre: NDArray
    dirs: NDArray
    sin_v: NDArray
    cos_v: NDArray
    z_top: np.float32
    z_bottom: np.float32
    room_yaw: float

    def rays(self) -> tuple[NDArray, NDArray, NDArray, NDArray, np.float32, np.float32]:
        """(centre, dirs, sin_v, cos_v, z_top, z_bottom)."""
        return self.centre, self.dirs, self.sin_v, self.cos_v, self.z_top, self.z_bottom


def _box_hits(solid: Solid, view: _Window) -> tuple[NDArray, NDArray, NDArray]:
    """Slab test. Returns t (R, C) (inf = miss), local normals (R, C, 3), distance to the face edge (R, C)."""
    centre, dirs, sin_v, cos_v, z_top, z_bottom = view.rays()
    yaw = solid.yaw + view.room_yaw
    a1 = np.array([np.cos(yaw), np.sin(yaw)], dtype=np.float32)
    a2 = np.array([-np.sin(yaw), np.cos(yaw)], dtype=np.float32)
    origin = (-float(centre @ a1), -float(centre @ a2), 0.0)
    direction = (
        (dirs @ a1)[None, :] * cos_v,
        (dirs @ a2)[None, :] * cos_v,
        np.broadcast_to(sin_v, (len(sin_v), len(dirs))),
    )
    bounds = ((-solid.half_size[0], solid.half_size[0]), (-solid.half_size[1], solid.half_size[1]), (z_top, z_bottom))
    near = np.full(direction[0].shape, -np.inf, dtype=np.float32)
    far = np.full(direction[0].shape, np.inf, dtype=np.float32)
    axis = np.zeros(direction[0].shape, dtype=np.int8)
    sign = np.zeros(direction[0].shape, dtype=np.float32)
    for k in range(3):
        d = np.where(np.abs(direction[k]) < 1e-9, 1e-9, direction[k]).astype(np.float32)
        t0, t1 = (bounds[k][0] - origin[k]) / d, (bounds[k][1] - origin[k]) / d
        entry, leave = np.minimum(t0, t1), np.maximum(t0, t1)
        better = entry > near
        axis[better] = k
        sign[better] = np.where(d > 0, -1.0, 1.0)[better]
        near = np.maximum(near, entry)
        far = np.minimum(far, leave)
    t = np.where((near <= far) & (near > 0), near, np.inf).astype(np.float32)
    q = [origin[k] + t * direction[k] for k in range(3)]
    slack = (
        solid.half_size[0] - np.abs(q[0]),
        solid.half_size[1] - np.abs(q[1]),
        np.minimum(q[2] - z_top, z_bottom - q[2]),
    )
    bevel = np.where(
        axis == 0,
        np.minimum(slack[1], slack[2]),
        np.where(axis == 1, np.minimum(slack[0], slack[2]), np.minimum(slack[0], slack[1])),
    )
    local_a1 = np.array([np.cos(solid.yaw), np.sin(solid.yaw), 0.0], dtype=np.float32)
    local_a2 = np.array([-np.sin(solid.yaw), np.cos(solid.yaw), 0.0], dtype=np.float32)
    up = np.array([0.0, 0.0, 1.0], dtype=np.float32)
    basis = np.stack([local_a1, local_a2, -up])  # z down in the box frame → height-up normal flips
    normal = basis[axis] * sign[..., None]
    return t, normal.astype(np.float32), bevel.astype(np.float32)


def _cylinder_hits(solid: Solid, view: _Window) -> tuple[NDArray, NDArray, NDArray]:
    """Vertical cylinder side and top cap. Same returns as ``_box_hits``."""
    centre, dirs, sin_v, cos_v, z_top, z_bottom = view.rays()
    a = cos_v**2
    along = (dirs @ centre)[None, :] * cos_v
    disc = along**2 - a * (float(centre @ centre) - solid.radius**2)
    with np.errstate(invalid="ignore"):
        t_side = (along - np.sqrt(disc)) / np.maximum(a, 1e-9)
    z_side = t_side * sin_v
    side_ok = (disc >= 0) & (t_side > 0) & (z_side >= z_top) & (z_side <= z_bottom)
    t = np.where(side_ok, t_side, np.inf).astype(np.float32)
    bevel = np.where(side_ok, np.minimum(z_side - z_top, z_bottom - z_side), 0.0)
    is_cap = np.zeros(t.shape, dtype=bool)
    if z_top > 0:
        t_cap = np.broadcast_to(z_top / np.maximum(sin_v, 1e-9), t.shape)
        px = t_cap * cos_v * dirs[None, :, 0] - centre[0]
        py = t_cap * cos_v * dirs[None, :, 1] - centre[1]
        radial = np.hypot(px, py)
        cap_ok = (sin_v > 0) & (radial <= solid.radius) & (t_cap < t)
        t = np.where(cap_ok, t_cap, t).astype(np.float32)
        bevel = np.where(cap_ok, solid.radius - radial, bevel)
        is_cap = cap_ok
    finite_t = np.where(np.isfinite(t), t, 0.0)
    hit_x = finite_t * cos_v * dirs[None, :, 0] - centre[0]
    hit_y = finite_t * cos_v * dirs[None, :, 1] - centre[1]
    c, s = np.cos(-view.room_yaw), np.sin(-view.room_yaw)
    nx, ny = (c * hit_x - s * hit_y) / solid.radius, (s * hit_x + c * hit_y) / solid.radius
    normal = np.stack([nx, ny, np.zeros_like(nx)], axis=-1)
    normal[is_cap] = (0.0, 0.0, 1.0)
    return t, normal.astype(np.float32), bevel.astype(np.float32)
