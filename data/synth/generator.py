"""``generate_sample``: one synthetic room panorama with its exact layout, from a seed."""

from __future__ import annotations

from typing import Optional

import numpy as np

from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth import photo
from seg2reg.data.synth.adjacent import BeyondSurfaces, sample_adjacent_rooms
from seg2reg.data.synth.config import GENERATOR_VERSION, SynthConfig
from seg2reg.data.synth.decor import Rug, WallItem, sample_rugs, sample_wall_decor
from seg2reg.data.synth.furniture import Solid, sample_furniture
from seg2reg.data.synth.furniture_render import trace_furniture
from seg2reg.data.synth.lighting import Lighting, sample_lighting
from seg2reg.data.synth.openings import Opening, RoomShell, sample_openings, wall_frames
from seg2reg.data.synth.planes import build_ceiling, build_floor
from seg2reg.data.synth.render import RoomRender, ViewRays, render_room, sample_exterior
from seg2reg.data.synth.rooms import RoomGeometry, sample_room
from seg2reg.data.synth.special_rooms import (
    CLOSET_DOORS,
    HALLWAY_DOORS,
    PLAIN_CLOSET_FLOOR,
    PLAIN_CLOSET_WALLS,
    closet_fittings,
    draw_room_type,
    plain_closet_opening,
    sliding_closet_openings,
    wire_shelving,
)
from seg2reg.data.synth.walls import build_walls
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import metres_to_canonical

_MIN_HEIGHT = 8


def _check_size(seed: int, height: int, width: int) -> None:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed must be a non-negative integer, got {seed!r}")
    if height < _MIN_HEIGHT or width != 2 * height:
        raise InvalidParameterError(f"image size must be H × 2H with H ≥ {_MIN_HEIGHT}, got {height}×{width}")


def generate_sample(
    seed: int, height: int = 512, width: int = 1024, config: Optional[SynthConfig] = None
) -> LayoutSample:
    """Render the synthetic room of ``seed``; the same arguments always give the same sample.

    Args:
        seed: non-negative integer; selects the room, its appearance and the photo effects.
        height, width: image size in pixels, width = 2 · height.
        config: ranges of everything random (defaults to ``SynthConfig()``).

    Returns:
        A ``LayoutSample`` whose polygon (the walls, camera at the origin) and layout height are
        in canonical units (camera 1.6 above the floor), with ``camera_height_m`` in metres and
        ``extra`` holding the seed, generator version, room kind and materials (and, with
        ``config.include_surface_labels``, the rendered (H, W) uint8 surface labels).
    """
    _check_size(seed, height, width)
    config = config or SynthConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(GENERATOR_VERSION)]))
    room_type = draw_room_type(rng, config.hallway_probability, config.closet_probability)
    room = sample_room(rng, config, room_type)
    rendered, extra = _render_scene(rng, room, config, height, width)
    image = _photograph(rng, rendered.radiance, config)
    extra.update({"seed": int(seed), "generator_version": GENERATOR_VERSION, "room_kind": room.kind})
    if config.include_surface_labels:
        extra["surface_labels"] = rendered.labels
    return LayoutSample(
        image=image,
        floor_polygon=metres_to_canonical(room.polygon_m, room.camera_height_m),
        layout_height=float(metres_to_canonical(room.ceiling_height_m, room.camera_height_m)),
        camera_height_m=room.camera_height_m,
        name=f"synth-{int(seed)}",
        extra=extra,
    )


def _render_scene(
    rng: np.random.Generator, room: RoomGeometry, config: SynthConfig, height: int, width: int
) -> tuple[RoomRender, dict[str, object]]:
    """Openings, lights, furniture and surfaces of the room, rendered to linear radiance."""
    local = room.local_polygon_m
    closet = room.kind == "closet"
    plain = closet and config.plain_closet_probability > 0 and rng.random() < config.plain_closet_probability
    openings = _sample_openings(rng, room, config, plain)
    shell = RoomShell(local, room.ceiling_height_m, room.camera_local_m, openings)
    lighting, fixtures = sample_lighting(
        rng, shell, config.lights_per_room, config.night_probability, config.sun_probability
    )
    solids = _sample_solids(rng, shell, config, room.kind, plain)
    wall_items, rugs = ((), ()) if plain else _sample_decor(rng, shell, config)
    surfaces = (PLAIN_CLOSET_WALLS, PLAIN_CLOSET_FLOOR if rng.random() < 0.7 else None) if plain else (None, None)
    walls = build_walls(rng, local, room.ceiling_height_m, openings, lighting, solids, wall_items, surfaces[0])
    floor = build_floor(rng, local, openings, lighting, [s.footprint() for s in solids], rugs, surfaces[1])
    ceiling = build_ceiling(rng, local, room.ceiling_height_m, lighting, fixtures)
    rays = ViewRays.create(height, width)
    exterior = sample_exterior(rng, lighting.night)
    adjacent = sample_adjacent_rooms(rng, openings, 1.0 if closet else config.adjacent_room_probability)
    beyond = _beyond_surfaces(rng, local, room.ceiling_height_m, lighting, config) if adjacent else BeyondSurfaces()
    rendered = render_room(room, rays, walls, floor, ceiling, exterior, adjacent, beyond)
    trace_furniture(solids, room, rays, lighting, rendered)
    extra = {
        "wall_material": walls.material,
        "floor_material": floor.material,
        "night": lighting.night,
        "openings": len(openings),
        "adjacent_rooms": len(adjacent),
        "adjacent_floor_material": beyond.floor.material if beyond.floor else None,
        "adjacent_wall_material": beyond.walls.material if beyond.walls else None,
        "plain_closet": plain,
        "furniture": len(solids),
        "wall_decor": len(wall_items),
        "rugs": len(rugs),
    }
    return rendered, extra


def _sample_openings(
    rng: np.random.Generator, room: RoomGeometry, config: SynthConfig, plain_closet: bool
) -> tuple[Opening, ...]:
    """Doors, doorways and windows by room kind: a hallway's many doors, a closet's one open doorway
    (a plain closet's one wide opening, or its wall of sliding doors), a room's ``config`` counts."""
    if plain_closet:
        sliding = config.sliding_closet_probability > 0 and rng.random() < config.sliding_closet_probability
        if sliding:
            return sliding_closet_openings(rng, room.local_polygon_m, room.ceiling_height_m)
        return (plain_closet_opening(rng, room.local_polygon_m, room.ceiling_height_m),)
    doors, windows = {"hallway": (HALLWAY_DOORS, (0, 1)), "closet": (CLOSET_DOORS, (0, 0))}.get(
        room.kind, (config.doors_per_room, config.windows_per_room)
    )
    open_probability = 1.0 if room.kind == "closet" else config.open_doorway_probability  # a closet opens onto its room
    return sample_openings(rng, room.local_polygon_m, room.ceiling_height_m, doors, windows, open_probability)


def _sample_solids(
    rng: np.random.Generator, shell: RoomShell, config: SynthConfig, room_kind: str, plain_closet: bool
) -> tuple[Solid, ...]:
    """Furniture by room kind (none when ``config.furniture`` is off): a closet's shelving and
    clothes (a plain closet's wire shelving), a room's furniture."""
    if not config.furniture:
        return ()
    if room_kind == "closet":
        return wire_shelving(rng, shell) if plain_closet else closet_fittings(rng, shell)
    return sample_furniture(rng, shell, config.furniture_per_room)


def _beyond_surfaces(
    rng: np.random.Generator, local_polygon_m: np.ndarray, ceiling_m: float, lighting: Lighting, config: SynthConfig
) -> BeyondSurfaces:
    """Own floor and walls of the rooms behind the openings, each with its configured probability (no
    draws for a probability of 0). Both are laid out like the room's (its frame, its perimeter) and lit
    by its lights, without openings, furniture or decor."""
    floor = walls = None
    if config.adjacent_floor_probability > 0 and rng.random() < config.adjacent_floor_probability:
        floor = build_floor(rng, local_polygon_m, (), lighting, ())
    if config.adjacent_wall_probability > 0 and rng.random() < config.adjacent_wall_probability:
        walls = build_walls(rng, local_polygon_m, ceiling_m, (), lighting)
    return BeyondSurfaces(floor, walls)


def _sample_decor(
    rng: np.random.Generator, shell: RoomShell, config: SynthConfig
) -> tuple[tuple[WallItem, ...], tuple[Rug, ...]]:
    """Wall decor, curtains and rugs of the room (none when ``config.decor`` is off)."""
    if not config.decor:
        return (), ()
    lengths = wall_frames(shell.polygon_m)[2]
    items = sample_wall_decor(
        rng, lengths, shell.ceiling_m, shell.openings, config.wall_decor_per_room, config.curtain_probability
    )
    return items, sample_rugs(rng, shell.polygon_m, config.rugs_per_room, config.rug_probability)


def _photograph(rng: np.random.Generator, radiance: np.ndarray, config: SynthConfig) -> np.ndarray:
    """Develop the radiance into a uint8 photo with the configured camera defects."""
    image = photo.develop(rng, radiance, config)
    if not config.camera_effects:
        return image
    if rng.random() < config.nadir_blob_probability:
        photo.add_nadir_blob(rng, image)
    if rng.random() < config.black_band_probability:
        photo.add_black_band(rng, image)
    return photo.jpeg_round_trip(rng, image, config.jpeg_quality)
