"""Procedural material albedos (linear RGB, float32) for walls, floors and ceilings.

Every generator fills a raster whose texels are ``texel_m`` metres wide, so texture scale
is physical (planks 8–22 cm, bricks 21.5 × 6.5 cm, tiles 10–80 cm, …) whatever the image
size. Noise is value noise: small Gaussian grids upsampled with ``cv2.resize``.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

Albedo = NDArray[np.float32]
"""(h, w, 3) float32 linear RGB in [0, 1]."""

WALL_WHITES = ((246, 244, 239), (240, 235, 224), (242, 231, 205), (222, 221, 216), (232, 230, 226))
WALL_TINTS = (
    (228, 214, 190),
    (206, 219, 228),
    (210, 224, 204),
    (196, 182, 166),
    (236, 221, 160),
    (176, 72, 60),
    (74, 98, 128),
    (232, 205, 190),
)
WALL_PAINTS = WALL_WHITES * 3 + WALL_TINTS
"""Whites and off-whites dominate (about 2 walls in 3), as in real homes."""
WOODS = ((156, 100, 58), (192, 144, 94), (112, 72, 42), (212, 178, 134), (164, 152, 140), (134, 84, 50))
CARPETS = ((172, 153, 128), (142, 137, 131), (122, 103, 84), (112, 121, 131), (186, 176, 160))
FLOOR_TILES = ((224, 218, 208), (184, 172, 160), (92, 92, 96), (204, 192, 172), (236, 236, 236))
CEILINGS = ((247, 247, 244), (240, 238, 232), (236, 236, 236), (226, 222, 214))


def srgb_to_linear(rgb: NDArray) -> NDArray[np.float32]:
    """sRGB 0–255 colour(s) → linear RGB in [0, 1] (gamma 2.2 approximation)."""
    return (np.asarray(rgb, dtype=np.float32) / 255.0) ** 2.2


def pick_colour(rng: np.random.Generator, palette: tuple, jitter: float = 0.06) -> NDArray[np.float32]:
    """A linear (3,) colour from a palette with multiplicative per-channel jitter."""
    base = srgb_to_linear(palette[rng.integers(len(palette))])
    gain = 1.0 + rng.normal(0.0, jitter, 3) + rng.normal(0.0, jitter)
    return np.clip(base * gain, 0.005, 0.95).astype(np.float32)


def value_noise(
    rng: np.random.Generator, shape: tuple[int, int], feature_px: tuple[float, float]
) -> NDArray[np.float32]:
    """Smooth zero-mean noise of about unit amplitude with features ``feature_px`` = (rows, cols) px."""
    h, w = shape
    gh = int(np.clip(h / max(feature_px[0], 1.0), 1, h)) + 2
    gw = int(np.clip(w / max(feature_px[1], 1.0), 1, w)) + 2
    grid = rng.standard_normal((gh, gw)).astype(np.float32)
    return cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC if gh < h and gw < w else cv2.INTER_LINEAR)


def fractal_noise(
    rng: np.random.Generator, shape: tuple[int, int], feature_px: float, octaves: int = 3
) -> NDArray[np.float32]:
    """Sum of ``octaves`` value-noise layers, each half the feature size and amplitude."""
    total = np.zeros(shape, dtype=np.float32)
    for octave in range(octaves):
        size = feature_px / 2**octave
        total += value_noise(rng, shape, (size, size)) * (0.5**octave)
    return total


def _grid_coords(shape: tuple[int, int], texel_m: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(rows (h, 1), cols (1, w)) texel-centre coordinates in metres."""
    rows = ((np.arange(shape[0], dtype=np.float32) + 0.5) * texel_m)[:, None]
    cols = ((np.arange(shape[1], dtype=np.float32) + 0.5) * texel_m)[None, :]
    return rows, cols


def _modulate(colour: NDArray[np.float32], variation: NDArray[np.float32]) -> Albedo:
    return np.clip(colour[None, None, :] * (1.0 + variation[..., None]), 0.0, 1.0).astype(np.float32)


def _cells(rng: np.random.Generator, row_index: NDArray, col_index: NDArray, spread: float) -> NDArray[np.float32]:
    """Per-cell random variation looked up from integer cell indices (any shape, broadcast)."""
    table = rng.normal(0.0, spread, 4096).astype(np.float32)
    return table[(row_index.astype(np.int64) * 7919 + col_index.astype(np.int64) * 104729) % 4096]


def _grout(frac_rows: NDArray, frac_cols: NDArray, line: float) -> NDArray[np.bool_]:
    return (frac_rows < line) | (frac_cols < line)


def paint(rng: np.random.Generator, shape: tuple[int, int], texel_m: float, palette: tuple = WALL_PAINTS) -> Albedo:
    """Painted plaster: a colour with gentle blotches and an orange-peel fine grain."""
    colour = pick_colour(rng, palette)
    blotch = fractal_noise(rng, shape, 0.6 / texel_m, octaves=2) * rng.uniform(0.01, 0.035)
    grain = value_noise(rng, shape, (0.012 / texel_m, 0.012 / texel_m)) * rng.uniform(0.004, 0.025)
    return _modulate(colour, blotch + grain)


def stripes(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Wallpaper with vertical stripes (period 4–30 cm) of two related colours."""
    _, cols = _grid_coords(shape, texel_m)
    base = pick_colour(rng, WALL_PAINTS)
    other = np.clip(base * rng.uniform(0.7, 1.2, 3), 0, 1).astype(np.float32)
    period = rng.uniform(0.04, 0.30)
    duty = rng.uniform(0.2, 0.6)
    phase = (cols / period) % 1.0
    mask = np.clip((np.abs(phase - 0.5) - duty / 2) / 0.04 + 0.5, 0, 1)
    mask = np.broadcast_to(mask, shape)[..., None]
    grain = value_noise(rng, shape, (0.02 / texel_m, 0.02 / texel_m))[..., None] * 0.02
    return np.clip((base * mask + other * (1 - mask)) * (1 + grain), 0, 1).astype(np.float32)


def pattern_wallpaper(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Wallpaper with a repeating diamond/dot motif (period 6–25 cm)."""
    rows, cols = _grid_coords(shape, texel_m)
    period = rng.uniform(0.06, 0.25)
    motif = np.sin(2 * np.pi * cols / period) * np.sin(2 * np.pi * rows / (period * rng.uniform(0.8, 1.6)))
    sharp = np.clip(motif * rng.uniform(1.5, 4.0), -1, 1)
    base = pick_colour(rng, WALL_PAINTS)
    contrast = rng.uniform(0.05, 0.3)
    return _modulate(base, sharp * contrast + value_noise(rng, shape, (0.5 / texel_m,) * 2) * 0.02)


def tiles(
    rng: np.random.Generator, shape: tuple[int, int], texel_m: float, palette: tuple, size_m: tuple[float, float]
) -> Albedo:
    """Square-ish tiles with grout lines and per-tile tone variation."""
    rows, cols = _grid_coords(shape, texel_m)
    tile_w = rng.uniform(*size_m)
    tile_h = tile_w * (rng.choice([1.0, 1.0, 0.5, 2.0]))
    base = pick_colour(rng, palette)
    grout_colour = np.clip(base * rng.uniform(0.55, 1.1), 0, 1)
    cell = _cells(rng, rows // tile_h, cols // tile_w, rng.uniform(0.02, 0.08))
    grout = _grout((rows / tile_h) % 1.0, (cols / tile_w) % 1.0, 0.004 / min(tile_w, tile_h) + 0.01)
    albedo = _modulate(base, cell + value_noise(rng, shape, (0.3 / texel_m,) * 2) * 0.02)
    albedo[grout] = grout_colour
    return albedo


def brick(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Running-bond brick (21.5 × 6.5 cm, 1 cm mortar), painted or raw."""
    rows, cols = _grid_coords(shape, texel_m)
    course = rows // 0.075
    shifted = cols + (course % 2) * 0.1125
    painted = rng.random() < 0.5
    base = pick_colour(rng, WALL_PAINTS if painted else ((150, 72, 52), (170, 96, 70), (128, 66, 50)))
    cell = _cells(rng, course, shifted // 0.225, 0.03 if painted else 0.15)
    mortar = _grout((rows / 0.075) % 1.0, (shifted / 0.225) % 1.0, 0.012 / 0.075)
    albedo = _modulate(base, cell + fractal_noise(rng, shape, 0.03 / texel_m, 2) * 0.05)
    albedo[mortar] = np.clip(base * (1.05 if painted else 1.6), 0, 1) * 0.9
    return albedo


def wood_planks(rng: np.random.Generator, shape: tuple[int, int], texel_m: float, along_rows: bool) -> Albedo:
    """Wood boards 8–22 cm wide, 0.5–2 m long, staggered, with grain and dark seams."""
    rows, cols = _grid_coords(shape, texel_m)
    across, along = (cols, rows) if along_rows else (rows, cols)
    width, length = rng.uniform(0.08, 0.22), rng.uniform(0.9, 2.4)
    board = across // width
    offsets = rng.uniform(0, length, 4096).astype(np.float32)
    shifted = along + offsets[board.astype(np.int64) % 4096]
    segment = shifted // length
    base = pick_colour(rng, WOODS, jitter=0.1)
    grain_shape = (0.3, 0.004) if along_rows else (0.004, 0.3)
    grain = value_noise(rng, shape, (grain_shape[0] / texel_m, grain_shape[1] / texel_m))
    tone = _cells(rng, board, segment, rng.uniform(0.03, 0.1))
    streaks = value_noise(rng, shape, (grain_shape[0] * 4 / texel_m, grain_shape[1] * 6 / texel_m))
    albedo = _modulate(base, tone + grain * rng.uniform(0.04, 0.1) + streaks * rng.uniform(0.04, 0.1))
    seam_across = (across / width) % 1.0 < max(0.004, 0.7 * texel_m) / width
    seam_along = (shifted / length) % 1.0 < max(0.004, 0.7 * texel_m) / length
    albedo[np.broadcast_to(seam_across, shape)] *= 0.7
    albedo[np.broadcast_to(seam_along, shape)] *= 0.8
    return albedo


def carpet(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Carpet: fine fibre noise and soft mottling."""
    base = pick_colour(rng, CARPETS, jitter=0.08)
    fibre = rng.standard_normal(shape).astype(np.float32) * rng.uniform(0.1, 0.22)
    tufts = value_noise(rng, shape, (0.02 / texel_m,) * 2) * rng.uniform(0.05, 0.12)
    mottle = fractal_noise(rng, shape, 0.4 / texel_m, 2) * 0.04
    return _modulate(base, fibre + tufts + mottle)


def concrete(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Polished concrete or screed: mottled grey with speckles."""
    base = pick_colour(rng, ((150, 148, 145), (120, 118, 114), (176, 170, 160)))
    mottle = fractal_noise(rng, shape, 1.0 / texel_m, 4) * 0.09
    speckle = (rng.random(shape, dtype=np.float32) < 0.02) * -0.2
    return _modulate(base, mottle + speckle)


WallMaterial = Callable[[np.random.Generator, tuple[int, int], float], Albedo]
Material = tuple[str, WallMaterial]
"""A material's name and the generator of its albedo raster."""


def wall_material(rng: np.random.Generator) -> Material:
    """A random wall material name and generator (plain paint dominates, as in real homes)."""
    options: list[tuple[str, float, WallMaterial]] = [
        ("paint", 0.62, paint),
        ("stripes", 0.08, stripes),
        ("wallpaper", 0.08, pattern_wallpaper),
        ("tiles", 0.08, lambda r, s, t: tiles(r, s, t, WALL_PAINTS + FLOOR_TILES, (0.1, 0.3))),
        ("brick", 0.07, brick),
        ("panelling", 0.07, lambda r, s, t: wood_planks(r, s, t, along_rows=True)),
    ]
    weights = np.array([w for _, w, _ in options])
    name, _, make = options[rng.choice(len(options), p=weights / weights.sum())]
    return name, make


def floor_material(rng: np.random.Generator) -> Material:
    """A random floor material name and generator."""
    options: list[tuple[str, float, WallMaterial]] = [
        ("wood", 0.38, lambda r, s, t: wood_planks(r, s, t, along_rows=bool(r.random() < 0.5))),
        ("carpet", 0.3, carpet),
        ("tiles", 0.2, lambda r, s, t: tiles(r, s, t, FLOOR_TILES, (0.3, 0.8))),
        ("concrete", 0.12, concrete),
    ]
    weights = np.array([w for _, w, _ in options])
    name, _, make = options[rng.choice(len(options), p=weights / weights.sum())]
    return name, make


def ceiling_material(rng: np.random.Generator, shape: tuple[int, int], texel_m: float) -> Albedo:
    """Ceiling: white paint, popcorn texture, or a 60 cm drop-ceiling grid."""
    choice = rng.random()
    if choice < 0.12:
        return tiles(rng, shape, texel_m, CEILINGS, (0.58, 0.62))
    albedo = paint(rng, shape, texel_m, CEILINGS)
    if choice < 0.45:
        popcorn = value_noise(rng, shape, (0.01 / texel_m,) * 2) * rng.uniform(0.03, 0.07)
        albedo = np.clip(albedo * (1.0 + popcorn[..., None]), 0, 1).astype(np.float32)
    return albedo
