"""The unrolled wall raster: every wall side by side, lit, with trim, doors and windows.

Column c covers perimeter position p = (c + 0.5) · texel_m along the CCW polygon; row r covers
height above the floor h = ceiling_m − (r + 0.5) · texel_m. The renderer samples it with
``cv2.remap`` at each wall pixel's (p, h).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth import textures
from seg2reg.data.synth.decor import WallItem, paint_wall_decor
from seg2reg.data.synth.furniture import Solid
from seg2reg.data.synth.lighting import Lighting, irradiance, sunlit
from seg2reg.data.synth.openings import Opening, wall_frames

PORTAL_NONE, PORTAL_WINDOW, PORTAL_DOORWAY = 0, 1, 2
_SHADING_STEP_M = 0.12
_SUN_STEP_M = 0.04
_MAX_TEXELS = 700_000
TRIM = ((248, 248, 246), (240, 238, 232), (150, 100, 60), (196, 150, 104), (90, 60, 40))


@dataclass(frozen=True)
class WallRaster:
    """Lit wall radiance and portal ids.

    Attributes:
        radiance: (h, w, 3) float32 linear RGB.
        portal: (h, w) uint8, ``PORTAL_*`` per texel.
        texel_m: texel size, metres.
        edge_offsets_m: (K + 1,) perimeter position of each wall's start (last = perimeter).
        ceiling_m: wall height (floor to ceiling), metres.
        material: name of the wall material.
    """

    radiance: NDArray[np.float32]
    portal: NDArray[np.uint8]
    texel_m: float
    edge_offsets_m: NDArray[np.float64]
    ceiling_m: float
    material: str


@dataclass(frozen=True)
class WallStrip:
    """The walls of a CCW local-frame polygon unrolled side by side into one raster.

    Attributes:
        starts, directions, inward: (K, 2) each wall's start vertex, unit direction and unit
            normal into the room.
        lengths: (K,) wall lengths, metres.
        offsets_m: (K + 1,) perimeter position of each wall's start (last = perimeter).
        texel_m: texel size, metres.
        ceiling_m: wall height (floor to ceiling), metres.
        shape: (rows, columns) of the raster.
    """

    starts: NDArray[np.float64]
    directions: NDArray[np.float64]
    inward: NDArray[np.float64]
    lengths: NDArray[np.float64]
    offsets_m: NDArray[np.float64]
    texel_m: float
    ceiling_m: float
    shape: tuple[int, int]

    @classmethod
    def of(cls, polygon_m: NDArray[np.float64], ceiling_m: float) -> "WallStrip":
        """The strip of ``polygon_m``'s walls, its texel as fine as ``_MAX_TEXELS`` allows (≥ 1.8 cm)."""
        starts, directions, lengths, inward = wall_frames(polygon_m)
        offsets = np.concatenate([[0.0], np.cumsum(lengths)])
        texel = max(0.018, float(np.sqrt(offsets[-1] * ceiling_m / _MAX_TEXELS)))
        shape = (int(np.ceil(ceiling_m / texel)), int(np.ceil(offsets[-1] / texel)) + 1)
        return cls(starts, directions, inward, lengths, offsets, texel, ceiling_m, shape)

    def columns(self, k: int) -> slice:
        """The raster columns of wall ``k`` (clipped to the raster; empty past its end)."""
        cols = _span(self.offsets_m[k], 0.0, self.lengths[k], self.texel_m)
        return slice(cols.start, cols.start + max(min(cols.stop, self.shape[1]) - cols.start, 0))


def build_walls(
    rng: np.random.Generator,
    polygon_m: NDArray[np.float64],
    ceiling_m: float,
    openings: Sequence[Opening],
    lighting: Lighting,
    solids: Sequence[Solid] = (),
    decor: Sequence[WallItem] = (),
    material: textures.Material | None = None,
) -> WallRaster:
    """Texture, decorate (``decor`` items) and light every wall of the local-frame CCW polygon
    (darkened behind ``solids``); ``material`` (name, generator) replaces the random draw of
    ``textures.wall_material``."""
    strip = WallStrip.of(polygon_m, ceiling_m)
    name, make = material or textures.wall_material(rng)
    albedo = make(rng, strip.shape, strip.texel_m)
    _accent_wall(rng, albedo, strip)
    trim = textures.pick_colour(rng, TRIM, jitter=0.03)
    _skirting_and_moulding(rng, albedo, strip.texel_m, trim)
    portal = np.zeros(strip.shape, dtype=np.uint8)
    for opening in openings:
        _draw_opening(rng, albedo, portal, opening, strip, trim)
    paint_wall_decor(albedo, decor, strip.offsets_m, strip.texel_m, ceiling_m)
    light = _wall_irradiance(lighting, strip)
    light *= _wall_occlusion(rng, polygon_m, strip)[..., None]
    if solids:
        light *= _furniture_shadows(solids, strip)[..., None]
    if lighting.sun_direction is not None:
        light += _wall_sun(lighting, openings, strip)
    return WallRaster(albedo * light, portal, strip.texel_m, strip.offsets_m, ceiling_m, name)


def _coarse_per_wall(
    strip: WallStrip, step_m: float, shade: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray | None]
) -> Iterator[tuple[slice, NDArray]]:
    """Per wall: ``shade(points, normal)`` on a grid every ``step_m`` over the wall ((rows, cols, 3)
    local points from the ceiling down, its (3,) inward normal), resized to the wall's raster columns.

    Yields:
        (columns, (rows, width[, C]) resized shading) of each wall in the raster whose shade is not None.
    """
    heights = np.linspace(strip.ceiling_m, 0.0, max(2, int(strip.ceiling_m / step_m) + 1))
    for k in range(len(strip.lengths)):
        along = np.linspace(0.0, strip.lengths[k], max(2, int(strip.lengths[k] / step_m) + 1))
        xy = strip.starts[k] + along[:, None] * strip.directions[k]
        points = np.concatenate(
            [
                np.broadcast_to(xy[None], (len(heights), len(along), 2)),
                np.broadcast_to(heights[:, None, None], (len(heights), len(along), 1)),
            ],
            axis=-1,
        )
        coarse = shade(points, np.append(strip.inward[k], 0.0))
        cols = strip.columns(k)
        if cols.stop > cols.start and coarse is not None:
            size = (cols.stop - cols.start, strip.shape[0])
            yield cols, cv2.resize(coarse, size, interpolation=cv2.INTER_LINEAR)


def _span(offset_m: float, a_m: float, b_m: float, texel: float) -> slice:
    return slice(
        int(round((offset_m + a_m) / texel)),
        max(int(round((offset_m + b_m) / texel)), int(round((offset_m + a_m) / texel)) + 1),
    )


def _rows(ceiling_m: float, bottom_m: float, top_m: float, texel: float) -> slice:
    return slice(max(0, int(round((ceiling_m - top_m) / texel))), max(1, int(round((ceiling_m - bottom_m) / texel))))


def _accent_wall(rng: np.random.Generator, albedo: NDArray[np.float32], strip: WallStrip) -> None:
    offsets, texel = strip.offsets_m, strip.texel_m
    if rng.random() < 0.15:
        k = int(rng.integers(len(offsets) - 1))
        tint = textures.pick_colour(rng, textures.WALL_PAINTS) / np.maximum(albedo.reshape(-1, 3).mean(axis=0), 1e-3)
        albedo[:, _span(offsets[k], 0.0, offsets[k + 1] - offsets[k], texel)] *= tint.astype(np.float32)
        np.clip(albedo, 0, 1, out=albedo)


def _skirting_and_moulding(rng: np.random.Generator, albedo: NDArray[np.float32], texel: float, trim: NDArray) -> None:
    h = albedo.shape[0]
    if rng.random() < 0.8:
        board = max(2, int(rng.uniform(0.05, 0.16) / texel))
        colour = trim if rng.random() < 0.7 else textures.pick_colour(rng, textures.WOODS)
        albedo[h - board :] = colour
        albedo[h - board : h - board + 1] *= 0.7
    if rng.random() < 0.3:
        crown = max(2, int(rng.uniform(0.04, 0.12) / texel))
        gradient = np.linspace(1.0, 0.75, crown, dtype=np.float32)[:, None, None]
        albedo[:crown] = trim * gradient


def _draw_opening(
    rng: np.random.Generator,
    albedo: NDArray[np.float32],
    portal: NDArray[np.uint8],
    opening: Opening,
    strip: WallStrip,
    trim: NDArray,
) -> None:
    """Casing around the opening, then the door leaf or the portal (window glass / doorway)."""
    offset_m, texel, ceiling_m = strip.offsets_m[opening.edge], strip.texel_m, strip.ceiling_m
    casing = 0.0 if opening.kind == "opening" else rng.uniform(0.04, 0.09)
    top_casing = min(opening.top_m + casing, ceiling_m)
    cols = _span(offset_m, opening.start_m - casing, opening.end_m + casing, texel)
    albedo[
        _rows(ceiling_m, max(opening.bottom_m - casing * (opening.kind == "window"), 0.0), top_casing, texel), cols
    ] = trim
    inner_cols = _span(offset_m, opening.start_m, opening.end_m, texel)
    inner_rows = _rows(ceiling_m, opening.bottom_m, opening.top_m, texel)
    if opening.kind == "door":
        leaf = textures.pick_colour(rng, textures.WOODS + ((244, 244, 240),) * 3, jitter=0.05)
        block = albedo[inner_rows, inner_cols]
        block[:] = leaf * (
            1.0 + textures.value_noise(rng, block.shape[:2], (0.5 / texel, 0.01 / texel))[..., None] * 0.04
        )
        _door_panels(rng, block, texel)
        handle_row = int(round((ceiling_m - 1.0) / texel))
        side = inner_cols.start + 3 if rng.random() < 0.5 else inner_cols.stop - 4
        albedo[handle_row - 1 : handle_row + 2, max(side - 2, 0) : side + 2] = textures.srgb_to_linear((60, 55, 50))
        return
    portal[inner_rows, inner_cols] = PORTAL_WINDOW if opening.kind == "window" else PORTAL_DOORWAY
    if opening.kind == "window":
        bar = max(1, int(0.035 / texel))
        portal[inner_rows, inner_cols][:, :bar] = PORTAL_NONE
        portal[inner_rows, inner_cols][:, -bar:] = PORTAL_NONE
        panes = max(1, int(round((opening.end_m - opening.start_m) / rng.uniform(0.5, 1.4))))
        for split in range(1, panes):
            c = inner_cols.start + split * (inner_cols.stop - inner_cols.start) // panes
            portal[inner_rows, c - bar // 2 : c + bar - bar // 2] = PORTAL_NONE
        albedo[inner_rows, inner_cols][portal[inner_rows, inner_cols] == PORTAL_NONE] = trim


def _door_panels(rng: np.random.Generator, block: NDArray[np.float32], texel: float) -> None:
    """Recessed panel outlines on a door leaf (2–6 panels) or a flat slab."""
    if rng.random() < 0.35:
        return
    h, w = block.shape[:2]
    rows, cols = (2, 1) if rng.random() < 0.5 else (3, 2)
    margin = max(1, int(0.1 / texel))
    line = max(1, int(0.012 / texel))
    for r in range(rows):
        for c in range(cols):
            r0 = margin + r * (h - margin) // rows
            r1 = (r + 1) * (h - margin) // rows
            c0 = margin + c * (w - margin) // cols
            c1 = (c + 1) * (w - margin) // cols
            block[r0 : r0 + line, c0:c1] *= 0.8
            block[r1 - line : r1, c0:c1] *= 1.08
            block[r0:r1, c0 : c0 + line] *= 0.85
            block[r0:r1, c1 - line : c1] *= 1.05


def _wall_irradiance(lighting: Lighting, strip: WallStrip) -> NDArray[np.float32]:
    """Irradiance per wall texel, evaluated on a coarse grid per wall and upsampled per wall."""
    out = np.empty(strip.shape + (3,), dtype=np.float32)

    def shade(points: NDArray[np.float64], normal: NDArray[np.float64]) -> NDArray[np.float32]:
        flat = points.reshape(-1, 3).astype(np.float32)
        return irradiance(lighting, flat, normal.astype(np.float32)).reshape(points.shape[:2] + (3,))

    for cols, patch in _coarse_per_wall(strip, _SHADING_STEP_M, shade):
        out[:, cols] = patch
    out[:, min(int(round(strip.offsets_m[-1] / strip.texel_m)), strip.shape[1] - 1) :] = out[:, :1]
    return out


def _wall_sun(lighting: Lighting, openings: Sequence[Opening], strip: WallStrip) -> NDArray[np.float32]:
    """(h, w, 3) sunlight on the walls through the windows, evaluated every 4 cm per wall."""
    out = np.zeros(strip.shape + (3,), dtype=np.float32)

    def shade(points: NDArray[np.float64], normal: NDArray[np.float64]) -> NDArray | None:
        lit = sunlit(lighting, openings, points.reshape(-1, 3), normal).reshape(points.shape[:2])
        return lit if lit.any() else None

    for cols, patch in _coarse_per_wall(strip, _SUN_STEP_M, shade):
        out[:, cols] = patch[..., None] * lighting.sun_colour
    return out


def _furniture_shadows(solids: Sequence[Solid], strip: WallStrip) -> NDArray[np.float32]:
    """(h, w) darkening of the wall behind furniture standing close to it (soft, 1/4-resolution mask)."""
    starts, directions, inward, lengths = strip.starts, strip.directions, strip.inward, strip.lengths
    offsets, texel, shape, ceiling_m = strip.offsets_m, strip.texel_m, strip.shape, strip.ceiling_m
    small = (max(shape[0] // 4, 1), max(shape[1] // 4, 1))
    shadow = np.zeros(small, dtype=np.float32)
    coarse = 4 * texel
    for solid in solids:
        points = solid.footprint()
        for k in range(len(lengths)):
            depth = (points - starts[k]) @ inward[k]
            along = (points - starts[k]) @ directions[k]
            gap = float(depth.min())
            if not -0.01 < gap < 0.25 or along.max() < 0 or along.min() > lengths[k]:
                continue
            a, b = max(along.min(), 0.0), min(along.max(), lengths[k])
            cols = slice(int((offsets[k] + a) / coarse), int(np.ceil((offsets[k] + b) / coarse)))
            rows = slice(max(int((ceiling_m - solid.top_m - 0.05) / coarse), 0), small[0])
            shadow[rows, cols] = np.maximum(shadow[rows, cols], 0.45 * np.exp(-gap / 0.12))
    soft = cv2.GaussianBlur(shadow, (0, 0), max(0.08 / coarse, 0.7))
    return 1.0 - cv2.resize(soft, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def _wall_occlusion(rng: np.random.Generator, polygon_m: NDArray, strip: WallStrip) -> NDArray[np.float32]:
    """Ambient-occlusion-like darkening toward the floor, the ceiling and inside corners."""
    offsets, texel, shape, ceiling_m = strip.offsets_m, strip.texel_m, strip.shape, strip.ceiling_m
    heights = ceiling_m - (np.arange(shape[0], dtype=np.float32) + 0.5) * texel
    sigma = rng.uniform(0.08, 0.3)
    vertical = (1 - 0.3 * np.exp(-heights / sigma)) * (1 - 0.25 * np.exp(-(ceiling_m - heights) / sigma))
    edges = np.roll(polygon_m, -1, axis=0) - polygon_m
    incoming = np.roll(edges, 1, axis=0)
    inside_corner = incoming[:, 0] * edges[:, 1] - incoming[:, 1] * edges[:, 0] > 0
    p = (np.arange(shape[1], dtype=np.float64) + 0.5) * texel
    k = np.clip(np.searchsorted(offsets, p, side="right") - 1, 0, len(edges) - 1)
    from_start, to_end = p - offsets[k], offsets[k + 1] - p
    strength = 0.3
    horizontal = (1 - strength * inside_corner[k] * np.exp(-from_start / sigma)) * (
        1 - strength * inside_corner[(k + 1) % len(edges)] * np.exp(-np.maximum(to_end, 0) / sigma)
    )
    return (vertical[:, None] * horizontal[None, :].astype(np.float32)).astype(np.float32)
