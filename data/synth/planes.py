"""Floor and ceiling rasters in the room's local frame: texture, rugs (``decor.py``), light, sun, occlusion.

Texel (r, c) covers local x = x0 + (c + 0.5) · texel_m, y = y0 + (r + 0.5) · texel_m.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth import textures
from seg2reg.data.synth.decor import Rug, paint_rugs
from seg2reg.data.synth.lighting import Lighting, irradiance, sunlit
from seg2reg.data.synth.openings import Opening

_MARGIN_M = 0.3
"""How far a plane's raster reaches beyond the room polygon's bounding box."""
_SHADING_STEP_M = 0.1
"""Spacing of the points where lamp light is evaluated before it is upsampled to texels."""
_SUN_STEP_M = 0.03
"""Spacing of the points where sunlight is evaluated: finer, for the patches' sharp edges."""


@dataclass(frozen=True)
class PlaneRaster:
    """A lit horizontal surface (floor or ceiling).

    Attributes:
        radiance: (h, w, 3) float32 linear RGB.
        origin_m: (2,) local (x0, y0) of the raster's corner.
        texel_m: texel size, metres.
        material: material name.
        gloss: strength (0 = matte … 1 = polished) of the mirror reflection of the walls.
        roughness_m: blur of that reflection, metres on the wall.
    """

    radiance: NDArray[np.float32]
    origin_m: NDArray[np.float64]
    texel_m: float
    material: str
    gloss: float = 0.0
    roughness_m: float = 0.1


def _frame(
    polygon_m: NDArray[np.float64], max_texels: int, min_texel_m: float
) -> tuple[NDArray, float, tuple[int, int]]:
    low = polygon_m.min(axis=0) - _MARGIN_M
    size = polygon_m.max(axis=0) + _MARGIN_M - low
    texel = max(min_texel_m, float(np.sqrt(size[0] * size[1] / max_texels)))
    return low, texel, (int(np.ceil(size[1] / texel)), int(np.ceil(size[0] / texel)))


def _plane_points(origin: NDArray, step: float, shape: tuple[int, int], height_m: float) -> NDArray[np.float32]:
    ys = origin[1] + (np.arange(shape[0]) + 0.5) * step
    xs = origin[0] + (np.arange(shape[1]) + 0.5) * step
    grid = np.stack(np.meshgrid(xs, ys), axis=-1)
    return np.concatenate([grid, np.full(shape + (1,), height_m)], axis=-1).astype(np.float32)


def _coarse_points(
    origin: NDArray, shape: tuple[int, int], texel: float, spacing_m: float, height_m: float
) -> tuple[NDArray[np.float32], tuple[int, int]]:
    """(n, 3) points about ``spacing_m`` apart over an (h, w) = ``shape`` raster, and their grid's shape."""
    coarse_shape = (max(2, int(shape[0] * texel / spacing_m)), max(2, int(shape[1] * texel / spacing_m)))
    step = shape[0] * texel / coarse_shape[0]
    return _plane_points(origin, step, coarse_shape, height_m).reshape(-1, 3), coarse_shape


def _upsample(values: NDArray[np.float32], shape: tuple[int, int]) -> NDArray[np.float32]:
    """(h', w'[, c]) values of a coarse grid → (h, w[, c]) = ``shape``, bilinear."""
    return cv2.resize(values, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def _coarse_irradiance(
    lighting: Lighting, origin: NDArray, shape: tuple[int, int], texel: float, height_m: float, normal_up: float
) -> NDArray[np.float32]:
    points, coarse_shape = _coarse_points(origin, shape, texel, _SHADING_STEP_M, height_m)
    light = irradiance(lighting, points, np.array([0.0, 0.0, normal_up], dtype=np.float32))
    return _upsample(light.reshape(coarse_shape + (3,)), shape)


def _polygon_mask(polygon_m: NDArray, origin: NDArray, texel: float, shape: tuple[int, int]) -> NDArray[np.uint8]:
    mask = np.zeros(shape, dtype=np.uint8)
    cv2.fillPoly(mask, [np.round((polygon_m - origin) / texel * 8).astype(np.int32)], 255, shift=3)
    return mask


def _occlusion(
    polygon_m: NDArray,
    origin: NDArray,
    texel: float,
    shape: tuple[int, int],
    footprints: Sequence[NDArray],
    strength: float,
    sigma_m: float,
) -> NDArray[np.float32]:
    """Darkening toward the walls (distance transform) and under furniture footprints."""
    mask = _polygon_mask(polygon_m, origin, texel, shape)
    distance = cv2.distanceTransform(mask, cv2.DIST_L2, 3) * texel
    factor = 1.0 - strength * np.exp(-distance / sigma_m)
    if footprints:
        shadow = np.zeros(shape, dtype=np.uint8)
        for footprint in footprints:
            cv2.fillPoly(shadow, [np.round((footprint - origin) / texel * 8).astype(np.int32)], 255, shift=3)
        blur = max(3, int(0.12 / texel)) | 1
        soft = cv2.GaussianBlur(shadow, (blur * 2 + 1, blur * 2 + 1), 0).astype(np.float32) / 255.0
        factor *= 1.0 - 0.55 * soft
    return factor.astype(np.float32)


def _sun_patches(
    lighting: Lighting, openings: Sequence[Opening], origin: NDArray, texel: float, shape: tuple[int, int]
) -> NDArray[np.float32]:
    """(h, w) sun irradiance factor on the floor (evaluated every 3 cm, then upsampled)."""
    points, coarse_shape = _coarse_points(origin, shape, texel, _SUN_STEP_M, 0.0)
    lit = sunlit(lighting, openings, points, np.array([0.0, 0.0, 1.0])).reshape(coarse_shape)
    return _upsample(lit, shape)


def build_floor(
    rng: np.random.Generator,
    polygon_m: NDArray[np.float64],
    openings: Sequence[Opening],
    lighting: Lighting,
    footprints: Sequence[NDArray[np.float64]],
    rugs: Sequence[Rug] = (),
    material: textures.Material | None = None,
) -> PlaneRaster:
    """Floor radiance: material (``material``, else a random ``textures.floor_material``), ``rugs``,
    direct light, sun patches, occlusion."""
    origin, texel, shape = _frame(polygon_m, 600_000, 0.015)
    name, make = material or textures.floor_material(rng)
    albedo = make(rng, shape, texel)
    paint_rugs(albedo, rugs, origin, texel)
    light = _coarse_irradiance(lighting, origin, shape, texel, 0.0, 1.0)
    light *= _occlusion(polygon_m, origin, texel, shape, footprints, rng.uniform(0.2, 0.45), rng.uniform(0.1, 0.35))[
        ..., None
    ]
    if lighting.sun_direction is not None:
        light += _sun_patches(lighting, openings, origin, texel, shape)[..., None] * lighting.sun_colour
    gloss = {"carpet": 0.0, "wood": rng.uniform(0.1, 0.7), "tiles": rng.uniform(0.3, 0.9)}.get(
        name, rng.uniform(0.1, 0.6)
    )
    return PlaneRaster(albedo * light, origin, texel, name, float(gloss), float(rng.uniform(0.04, 0.25)))


def _draw_fixture(rng: np.random.Generator, radiance: NDArray[np.float32], centre_px: NDArray, texel: float) -> None:
    """In place: a glowing disc (flush light, 5–25 cm radius) with a soft rim, or a small recessed spot."""
    radius = rng.uniform(0.05, 0.25) / texel
    reach = int(np.ceil(radius * 1.6)) + 2
    c0, r0 = int(centre_px[0]) - reach, int(centre_px[1]) - reach
    rows = np.arange(max(r0, 0), min(r0 + 2 * reach + 1, radiance.shape[0]))
    cols = np.arange(max(c0, 0), min(c0 + 2 * reach + 1, radiance.shape[1]))
    if len(rows) == 0 or len(cols) == 0:
        return
    distance = np.hypot(rows[:, None] + 0.5 - centre_px[1], cols[None, :] + 0.5 - centre_px[0])
    disc = np.clip(radius + 0.5 - distance, 0.0, 1.0)
    halo = np.exp(-np.maximum(distance - radius, 0.0) / max(radius * 0.25, 1.0)) * (1 - disc)
    glow = np.float32(rng.uniform(20.0, 60.0)) * np.array([1.0, 0.95, 0.85], dtype=np.float32)
    block = radiance[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    block[:] = block * (1 - disc[..., None]) + glow * disc[..., None] + 0.15 * glow * halo[..., None]


def build_ceiling(
    rng: np.random.Generator,
    polygon_m: NDArray[np.float64],
    ceiling_m: float,
    lighting: Lighting,
    fixtures: Sequence[NDArray[np.float64]],
) -> PlaneRaster:
    """Ceiling radiance with glowing fixtures (emissive discs, overexposed like in real photos).

    The ceiling sees the fixtures edge-on, so most of its light is bounced from the floor and
    walls: its ambient term is raised accordingly.
    """
    origin, texel, shape = _frame(polygon_m, 200_000, 0.025)
    albedo = textures.ceiling_material(rng, shape, texel)
    bounce = dataclasses.replace(lighting, ambient=lighting.ambient * np.float32(rng.uniform(1.8, 3.5)))
    light = _coarse_irradiance(bounce, origin, shape, texel, ceiling_m, -1.0)
    light *= _occlusion(polygon_m, origin, texel, shape, (), rng.uniform(0.15, 0.35), rng.uniform(0.1, 0.3))[..., None]
    radiance = albedo * light
    for position in fixtures:
        _draw_fixture(rng, radiance, (position[:2] - origin) / texel, texel)
    return PlaneRaster(radiance, origin, texel, "ceiling")
