"""The per-pixel pass: which surface every pixel sees, where, and with what radiance.

Vectorised ray casting in the camera frame (paper frame, metres, z down, floor at
z = +camera height): per column the first wall hit, per pixel floor / wall / ceiling, then
``cv2.remap`` into the wall, floor and ceiling rasters. Open doorways and windows are
resolved per pixel (beyond a doorway: a shell at a constant depth past the wall, or an
``adjacent.AdjacentRoom``); furniture is ray-traced by ``furniture.trace_furniture``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth import textures
from seg2reg.data.synth.adjacent import AdjacentRoom, BeyondColumns, BeyondSurfaces, beyond_columns
from seg2reg.data.synth.planes import PlaneRaster
from seg2reg.data.synth.rooms import RoomGeometry
from seg2reg.data.synth.walls import PORTAL_DOORWAY, PORTAL_WINDOW, WallRaster
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import CEILING, FLOOR, WALL
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection


@dataclass(frozen=True)
class ViewRays:
    """Per-pixel ray geometry of an H × W equirectangular camera (float32 unless noted).

    Attributes:
        tan_v, sin_v, cos_v: (H, 1) of each row's elevation v.
        directions: (W, 2) float64 unit floor-plan direction of each column (camera frame).
    """

    tan_v: NDArray[np.float32]
    sin_v: NDArray[np.float32]
    cos_v: NDArray[np.float32]
    directions: NDArray[np.float64]

    @classmethod
    def create(cls, height: int, width: int) -> "ViewRays":
        v = equirect.row_to_v(np.arange(height), height)[:, None]
        u = equirect.col_to_u(np.arange(width), width)
        return cls(
            np.tan(v).astype(np.float32),
            np.sin(v).astype(np.float32),
            np.cos(v).astype(np.float32),
            equirect.u_to_direction(u),
        )


@dataclass(frozen=True)
class Exterior:
    """What open doorways and windows show: the space beyond (its depth past the wall in metres,
    its brightness relative to the room, and how far along the perimeter its back wall's pattern
    is taken from, metres) and the outdoors."""

    beyond_depth_m: float
    beyond_dimming: float
    beyond_shift_m: float
    sky: NDArray[np.float32]
    ground: NDArray[np.float32]
    blinds: bool
    slat_period_m: float


@dataclass(frozen=True)
class RoomRender:
    """Linear radiance (H, W, 3) float32, surface labels (H, W) uint8, ray length (H, W) float32 metres."""

    radiance: NDArray[np.float32]
    labels: NDArray[np.uint8]
    depth_m: NDArray[np.float32]


@dataclass(frozen=True)
class _Scene:
    """What ``render_room`` draws: the room, the camera's rays, the room's rasters, its exterior and
    the adjacent rooms' own floor and walls (``adjacent``; the room's where they have none)."""

    room: RoomGeometry
    rays: ViewRays
    walls: WallRaster
    floor: PlaneRaster
    ceiling: PlaneRaster
    exterior: Exterior
    adjacent: BeyondSurfaces


@dataclass(frozen=True)
class _Sight:
    """What each image column sees of the room's walls.

    Attributes:
        wall_r: (1, W) horizontal distance to the wall, metres.
        wall_x: (W,) wall-raster column.
        local_dirs: (W, 2) float32 direction in the room's local frame.
        beyond: where each column's ray leaves the adjacent room behind its opening, if any.
    """

    wall_r: NDArray[np.float32]
    wall_x: NDArray[np.float32]
    local_dirs: NDArray[np.float32]
    beyond: BeyondColumns


def _remap(
    raster: NDArray,
    map_x: NDArray[np.float32],
    map_y: NDArray[np.float32],
    border: int = cv2.BORDER_REPLICATE,
    interpolation: int = cv2.INTER_LINEAR,
) -> NDArray:
    return cv2.remap(raster, map_x, map_y, interpolation, borderMode=border)


def _gather(raster: NDArray, x: NDArray, y: NDArray, border: int) -> NDArray:
    """Bilinear samples of ``raster`` at N scattered points (N,) → (N, C); remap needs < 32767 rows."""
    n = len(x)
    cols = 1024
    rows = -(-n // cols)
    map_x = np.zeros(rows * cols, dtype=np.float32)
    map_y = np.zeros(rows * cols, dtype=np.float32)
    map_x[:n], map_y[:n] = x, y
    samples = _remap(raster, map_x.reshape(rows, cols), map_y.reshape(rows, cols), border)
    return samples.reshape(rows * cols, -1)[:n]


def _plane_maps(
    room: RoomGeometry, raster: PlaneRaster, distance: NDArray[np.float32], local_directions: NDArray[np.float32]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Raster coordinates of plane points at horizontal ``distance`` (rows, 1|W) along local directions."""
    scale = np.float32(1.0 / raster.texel_m)
    origin = (room.camera_local_m - raster.origin_m).astype(np.float32) * scale
    map_x = (distance * (local_directions[None, :, 0] * scale) + (origin[0] - 0.5)).astype(np.float32)
    map_y = (distance * (local_directions[None, :, 1] * scale) + (origin[1] - 0.5)).astype(np.float32)
    return map_x, map_y


def render_room(
    room: RoomGeometry,
    rays: ViewRays,
    walls: WallRaster,
    floor: PlaneRaster,
    ceiling: PlaneRaster,
    exterior: Exterior,
    adjacent: Sequence[AdjacentRoom] = (),
    surfaces: BeyondSurfaces = BeyondSurfaces(),
) -> RoomRender:
    """Render the empty room (no furniture) as seen from the camera; ``adjacent`` rooms show
    through the doorways they stand behind, in the materials of ``surfaces`` where it has them."""
    height, width = len(rays.tan_v), len(rays.directions)
    camera_h = room.camera_height_m
    ceiling_z = camera_h - room.ceiling_height_m
    distance, edge = ray_polygon_intersection(rays.directions, room.polygon_m)
    hits_local = room.to_local_frame(distance[:, None] * rays.directions)
    along = np.hypot(*(hits_local - room.local_polygon_m[edge]).T)
    perimeter = walls.edge_offsets_m[edge] + along
    wall_r = distance.astype(np.float32)[None, :]
    z = wall_r * rays.tan_v
    labels = np.full((height, width), WALL, dtype=np.uint8)
    labels[z > camera_h] = FLOOR
    labels[z < ceiling_z] = CEILING

    inv_texel = np.float32(1.0 / walls.texel_m)
    wall_x = np.broadcast_to((perimeter * inv_texel - 0.5).astype(np.float32)[None, :], (height, width))
    wall_y = ((z - np.float32(ceiling_z)) * inv_texel - 0.5).astype(np.float32)
    radiance = _remap(walls.radiance, np.ascontiguousarray(wall_x), wall_y)
    scene = _Scene(room, rays, walls, floor, ceiling, exterior, surfaces)
    depth = wall_r / rays.cos_v

    local_dirs = room.to_local_frame(rays.directions) - room.camera_local_m
    local_dirs = local_dirs.astype(np.float32)
    half = height // 2
    floor_r = np.float32(camera_h) / rays.tan_v[half:]
    floor_img = _remap(floor.radiance, *_plane_maps(room, floor, floor_r, local_dirs))
    ceiling_r = np.float32(ceiling_z) / rays.tan_v[:half]
    ceiling_img = _remap(ceiling.radiance, *_plane_maps(room, ceiling, ceiling_r, local_dirs))
    lower, upper = labels[half:] == FLOOR, labels[:half] == CEILING
    if floor.gloss > 0:
        floor_img = _with_reflection(floor_img, scene, wall_x[half:], z[half:])
    radiance[half:][lower] = floor_img[lower]
    radiance[:half][upper] = ceiling_img[upper]
    depth[half:] = np.where(lower, np.float32(camera_h) / rays.sin_v[half:], depth[half:])
    depth[:half] = np.where(upper, np.float32(ceiling_z) / rays.sin_v[:half], depth[:half])

    portal = _remap(walls.portal, np.ascontiguousarray(wall_x), wall_y, interpolation=cv2.INTER_NEAREST)
    portal[labels != WALL] = 0
    _fill_windows(radiance, portal == PORTAL_WINDOW, rays, z, camera_h, exterior)
    beyond = beyond_columns(
        adjacent, room.local_polygon_m, room.camera_local_m, local_dirs, perimeter, walls.edge_offsets_m
    )
    _fill_doorways(radiance, portal == PORTAL_DOORWAY, scene, _Sight(wall_r, wall_x[0], local_dirs, beyond))
    return RoomRender(radiance, labels, depth.astype(np.float32))


_REFLECTION_SCALE = 4


def _with_reflection(
    floor_img: NDArray[np.float32], scene: _Scene, wall_x: NDArray[np.float32], z: NDArray[np.float32]
) -> NDArray[np.float32]:
    """Blend the floor half's image with the blurred mirror image of the walls (Schlick Fresnel × gloss).

    A floor pixel whose column sees the wall at depth z (below the floor, z > camera height)
    reflects the wall point at height z − camera height, i.e. wall-raster row (mirror_z − z) / texel
    with mirror_z = camera height + ceiling height.
    """
    walls, exterior, floor = scene.walls, scene.exterior, scene.floor
    mirror_z = scene.room.camera_height_m + scene.room.ceiling_height_m
    sin_v = scene.rays.sin_v[len(scene.rays.sin_v) // 2 :]
    source = cv2.resize(
        walls.radiance, None, fx=1 / _REFLECTION_SCALE, fy=1 / _REFLECTION_SCALE, interpolation=cv2.INTER_AREA
    )
    portal = cv2.resize(walls.portal, (source.shape[1], source.shape[0]), interpolation=cv2.INTER_NEAREST)
    source[portal == PORTAL_WINDOW] = exterior.sky * np.float32(0.8)
    source[portal == PORTAL_DOORWAY] *= np.float32(exterior.beyond_dimming * 0.6)
    sigma = floor.roughness_m / (walls.texel_m * _REFLECTION_SCALE)
    source = cv2.GaussianBlur(source, (0, 0), max(sigma, 0.5))
    scale = np.float32(1.0 / _REFLECTION_SCALE)
    map_x = np.ascontiguousarray((wall_x + 0.5) * scale - 0.5)
    map_y = ((np.float32(mirror_z) - z) * np.float32(1.0 / walls.texel_m) * scale - 0.5).astype(np.float32)
    reflected = _remap(source, map_x, map_y)
    fresnel = np.float32(floor.gloss) * (np.float32(0.04) + np.float32(0.96) * (1 - sin_v) ** 5)
    return floor_img + fresnel[..., None] * (reflected - floor_img)


def _fill_windows(
    radiance: NDArray[np.float32],
    mask: NDArray[np.bool_],
    rays: ViewRays,
    z: NDArray[np.float32],
    camera_h: float,
    exterior: Exterior,
) -> None:
    """Bright outdoors: sky above a soft horizon, darker ground/greenery below; optional blinds."""
    if not mask.any():
        return
    rows, cols = np.nonzero(mask)
    tan_v = rays.tan_v[rows, 0]
    horizon = np.clip(0.5 + tan_v * 3.0, 0.0, 1.0)[:, None]
    wobble = 1.0 + 0.25 * np.sin(cols * 0.05 + rows * 0.01)[:, None]
    colour = exterior.sky[None, :] * (1 - horizon) + exterior.ground[None, :] * horizon * wobble
    if exterior.blinds:
        phase = np.sin((camera_h - z[rows, cols]) * np.float32(2 * np.pi / exterior.slat_period_m))
        slat = np.clip(phase * 2.0 + 0.6, 0.0, 1.0)[:, None]
        colour = colour * (1 - slat) + exterior.sky[None, :] * np.float32(0.3) * slat
    radiance[rows, cols] = colour.astype(np.float32)


def _fill_doorways(radiance: NDArray[np.float32], mask: NDArray[np.bool_], scene: _Scene, sight: _Sight) -> None:
    """The space beyond an open doorway: its floor and ceiling continue to walls like the room's own,
    an adjacent room's (in ``scene.adjacent``'s surfaces) where ``sight.beyond`` covers the column,
    else a back wall at a constant depth."""
    if not mask.any():
        return
    room, exterior, beyond = scene.room, scene.exterior, sight.beyond
    rows, cols = np.nonzero(mask)
    tan_v = scene.rays.tan_v[rows, 0]
    camera_h, ceiling_z = room.camera_height_m, room.camera_height_m - room.ceiling_height_m
    covered = beyond.covered[cols]
    back = np.where(covered, beyond.back_r[cols], sight.wall_r[0, cols] + exterior.beyond_depth_m)
    texture_x = np.where(covered, beyond.wall_m[cols] / np.float32(scene.walls.texel_m) - 0.5, sight.wall_x[cols])
    with np.errstate(divide="ignore"):
        plane_r = np.where(tan_v > 0, camera_h / tan_v, ceiling_z / tan_v).astype(np.float32)
    on_plane = plane_r < back
    dirs = sight.local_dirs[cols]
    result = np.empty((len(rows), 3), dtype=np.float32)
    on_floor = on_plane & (tan_v > 0)

    def plane(raster: PlaneRaster, select: NDArray[np.bool_]) -> NDArray[np.float32]:
        scale = 1.0 / raster.texel_m
        pos = room.camera_local_m[None, :] + plane_r[select, None] * dirs[select]
        map_x = (pos[:, 0] - raster.origin_m[0]) * scale - 0.5
        map_y = (pos[:, 1] - raster.origin_m[1]) * scale - 0.5
        return _gather(raster.radiance, map_x, map_y, cv2.BORDER_REFLECT)

    def wall(raster: WallRaster, select: NDArray[np.bool_]) -> NDArray[np.float32]:
        x, z = texture_x[select].astype(np.float32), back[select] * tan_v[select]
        return _back_wall(raster, exterior, x, z, ceiling_z) * beyond.gain[cols[select], None]

    floor, walls = scene.adjacent.floor or scene.floor, scene.adjacent.walls or scene.walls
    for sample, raster, select in (
        (plane, scene.floor, on_floor & ~covered),
        (plane, floor, on_floor & covered),
        (plane, scene.ceiling, on_plane & (tan_v <= 0)),
        (wall, scene.walls, ~on_plane & ~covered),
        (wall, walls, ~on_plane & covered),
    ):
        if select.any():
            result[select] = sample(raster, select)
    radiance[rows, cols] = result * np.float32(exterior.beyond_dimming)


def _back_wall(
    walls: WallRaster, exterior: Exterior, wall_x: NDArray[np.float32], z: NDArray[np.float32], ceiling_z: float
) -> NDArray[np.float32]:
    """Radiance (N, 3) of the wall behind a doorway: the room's own wall pattern (baseboard, paint,
    decor) from another part of its perimeter, ``exterior.beyond_shift_m`` along it, at 0.8 of its
    radiance (the caller applies ``beyond_dimming``); texels that are portals there are replaced
    by the mean wall colour.

    Args:
        wall_x: (N,) wall-raster column of the doorway each ray passes through.
        z: (N,) height of the back-wall point below the camera (z down), metres.
    """
    perimeter_texels = walls.radiance.shape[1]
    x = np.mod(wall_x + np.float32(exterior.beyond_shift_m / walls.texel_m), perimeter_texels).astype(np.float32)
    y = np.clip((z - np.float32(ceiling_z)) / np.float32(walls.texel_m) - 0.5, 0, walls.radiance.shape[0] - 1)
    y = y.astype(np.float32)
    colour = _gather(walls.radiance, x, y, cv2.BORDER_REFLECT)
    portal = _gather(walls.portal[..., None].astype(np.float32), np.round(x), np.round(y), cv2.BORDER_REFLECT)[:, 0]
    colour[portal > 0] = walls.radiance.reshape(-1, 3)[::97].mean(axis=0)
    return colour * np.float32(0.8)


def sample_exterior(rng: np.random.Generator, night: bool) -> Exterior:
    """Depth/dimming of the space beyond doorways and the outdoor colours seen through windows."""
    if night:
        sky = textures.srgb_to_linear((20, 24, 38)) * 0.3
        ground = textures.srgb_to_linear((12, 12, 14)) * 0.3
    else:
        sky = textures.srgb_to_linear((235, 242, 250)) * rng.uniform(6.0, 20.0)
        ground = textures.srgb_to_linear((120, 140, 100) if rng.random() < 0.6 else (160, 160, 160)) * rng.uniform(
            1.0, 4.0
        )
    return Exterior(
        float(rng.uniform(1.0, 7.0)),
        float(rng.uniform(0.45, 1.25)),
        float(rng.uniform(1.0, 50.0)),
        sky.astype(np.float32),
        ground.astype(np.float32),
        bool(rng.random() < 0.3),
        float(rng.uniform(0.04, 0.09)),
    )
