"""Clutter that leaves the layout unchanged: wall decor, curtains and rugs painted into albedos.

Wall items live in wall-local coordinates (wall ``edge``, ``start_m``/``end_m`` along it from its
start vertex, ``bottom_m``/``top_m`` above the floor) and are painted into the unrolled wall
albedo of ``walls.py``; rugs live in the room's local floor frame and are painted into the floor
albedo of ``planes.py``. Neither touches the room geometry, so the surface labels are unchanged.
Each item carries its own texture seed, so painting it never shifts the scene's random stream.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth import textures
from seg2reg.data.synth.openings import Opening, WallRectangle
from seg2reg.service.core.geometry.polygon import points_in_polygon, polygon_edges

WALL_DECOR_KINDS = ("picture", "mirror", "tv", "switch", "outlet")
_KIND_WEIGHTS = (0.45, 0.1, 0.12, 0.2, 0.13)
_OPENING_CLEARANCE_M = 0.15
_WALL_END_CLEARANCE_M = 0.1
_ITEM_GAP_M = 0.08
_RUG_WALL_MARGIN_M = 0.2
_TRIES_PER_ITEM = 10
POSTER_COLOURS = (
    (200, 60, 50),
    (40, 90, 160),
    (230, 190, 60),
    (60, 130, 80),
    (30, 30, 34),
    (236, 232, 222),
    (150, 80, 140),
    (210, 120, 70),
)


@dataclass(frozen=True)
class WallItem(WallRectangle):
    """A flat rectangle painted on one wall: a ``WallRectangle`` (its fields first).

    Attributes:
        kind: one of ``WALL_DECOR_KINDS`` or "curtain".
        colour: (3,) float32 linear RGB main colour.
        texture_seed: seed of the item's own texture randomness.
    """

    colour: NDArray[np.float32]
    texture_seed: int


@dataclass(frozen=True)
class Rug:
    """A rug on the floor, axis-aligned in the room's local frame.

    Attributes:
        centre_m: (2,) local (x, y) centre, metres.
        half_size_m: (2,) half extents along local x and y, metres.
        elliptic: an ellipse inscribed in that rectangle instead of the rectangle.
        colour: (3,) float32 linear RGB main colour.
        texture_seed: seed of the rug's own texture randomness.
    """

    centre_m: NDArray[np.float64]
    half_size_m: NDArray[np.float64]
    elliptic: bool
    colour: NDArray[np.float32]
    texture_seed: int


def _item_size(rng: np.random.Generator, kind: str, ceiling_m: float) -> tuple[float, float, float]:
    """(width, height, centre height) of a new item, metres, at a plausible height."""
    if kind == "picture":
        width = rng.uniform(0.25, 1.2)
        height = width * rng.uniform(0.6, 1.45)
        centre = rng.uniform(1.2, 2.0)
    elif kind == "mirror":
        width, height, centre = rng.uniform(0.35, 0.9), rng.uniform(0.5, 1.2), rng.uniform(1.3, 1.7)
    elif kind == "tv":
        width = rng.uniform(0.7, 1.6)
        height, centre = width * 9 / 16, rng.uniform(0.8, 1.6)
    elif kind == "switch":
        width, height, centre = 0.08, 0.12, rng.uniform(1.05, 1.3)
    else:
        width, height, centre = 0.08, 0.08, rng.uniform(0.25, 0.4)
    height = min(height, ceiling_m - 0.3)
    centre = float(np.clip(centre, height / 2 + 0.05, ceiling_m - height / 2 - 0.15))
    return float(width), float(height), centre


def _overlaps(item: WallItem, others: Sequence[WallItem], openings: Sequence[Opening]) -> bool:
    for o in openings:
        if (
            o.edge == item.edge
            and item.start_m < o.end_m + _OPENING_CLEARANCE_M
            and item.end_m > o.start_m - _OPENING_CLEARANCE_M
        ):
            return True
    return any(
        o.edge == item.edge
        and item.start_m < o.end_m + _ITEM_GAP_M
        and item.end_m > o.start_m - _ITEM_GAP_M
        and item.bottom_m < o.top_m + _ITEM_GAP_M
        and item.top_m > o.bottom_m - _ITEM_GAP_M
        for o in others
    )


def sample_wall_decor(
    rng: np.random.Generator,
    lengths_m: NDArray[np.float64],
    ceiling_m: float,
    openings: Sequence[Opening],
    count: tuple[int, int],
    curtain_probability: float,
) -> tuple[WallItem, ...]:
    """Curtains beside windows, then ``count``-range pictures, mirrors, TVs, switches and outlets.

    Items never overlap openings (``_OPENING_CLEARANCE_M`` either side), each other or a wall end.
    """
    placed = list(_curtains(rng, lengths_m, ceiling_m, openings, curtain_probability))
    for _ in range(int(rng.integers(count[0], count[1] + 1))):
        kind = str(rng.choice(WALL_DECOR_KINDS, p=_KIND_WEIGHTS))
        width, height, centre = _item_size(rng, kind, ceiling_m)
        for _ in range(_TRIES_PER_ITEM):
            k = int(rng.integers(len(lengths_m)))
            free = lengths_m[k] - width - 2 * _WALL_END_CLEARANCE_M
            if free <= 0:
                continue
            start = _WALL_END_CLEARANCE_M + rng.uniform(0.0, free)
            item = WallItem(
                kind,
                k,
                float(start),
                float(start + width),
                centre - height / 2,
                centre + height / 2,
                _item_colour(rng, kind),
                int(rng.integers(2**31)),
            )
            if not _overlaps(item, placed, openings):
                placed.append(item)
                break
    return tuple(placed)


def _item_colour(rng: np.random.Generator, kind: str) -> NDArray[np.float32]:
    if kind == "picture":
        return textures.pick_colour(rng, POSTER_COLOURS + textures.WOODS, jitter=0.15)
    if kind == "mirror":
        return textures.pick_colour(rng, ((225, 230, 232), (200, 206, 210)), jitter=0.03)
    if kind == "tv":
        return textures.pick_colour(rng, ((14, 15, 18), (24, 24, 26)), jitter=0.05)
    return textures.pick_colour(rng, ((240, 240, 236), (226, 226, 222)), jitter=0.02)


def _curtains(
    rng: np.random.Generator, lengths_m: NDArray, ceiling_m: float, openings: Sequence[Opening], probability: float
) -> list[WallItem]:
    """A pair of fabric strips beside each curtained window, clipped to the wall and clear of other openings."""
    items: list[WallItem] = []
    for window in openings:
        if window.kind != "window" or rng.random() >= probability:
            continue
        colour = textures.pick_colour(rng, textures.WALL_TINTS + textures.CARPETS + POSTER_COLOURS[:4], jitter=0.1)
        width = rng.uniform(0.2, 0.5)
        top = min(ceiling_m - 0.02, window.top_m + rng.uniform(0.1, 0.3))
        bottom = rng.uniform(0.0, 0.05) if rng.random() < 0.6 else max(0.0, window.bottom_m - 0.15)
        seed = int(rng.integers(2**31))
        others = [o for o in openings if o is not window]
        for a, b in ((window.start_m - width, window.start_m - 0.02), (window.end_m + 0.02, window.end_m + width)):
            a, b = max(a, 0.02), min(b, float(lengths_m[window.edge]) - 0.02)
            item = WallItem("curtain", window.edge, float(a), float(b), float(bottom), float(top), colour, seed)
            if b - a > 0.08 and not _overlaps(item, items, others):
                items.append(item)
    return items


def _rows_cols(
    item: WallItem, offset_m: float, texel_m: float, ceiling_m: float, shape: tuple[int, int]
) -> tuple[slice, slice]:
    rows = slice(
        max(0, int(round((ceiling_m - item.top_m) / texel_m))),
        min(shape[0], int(round((ceiling_m - item.bottom_m) / texel_m))),
    )
    cols = slice(
        max(0, int(round((offset_m + item.start_m) / texel_m))),
        min(shape[1], int(round((offset_m + item.end_m) / texel_m))),
    )
    return rows, cols


def paint_wall_decor(
    albedo: NDArray[np.float32],
    items: Sequence[WallItem],
    offsets_m: NDArray[np.float64],
    texel_m: float,
    ceiling_m: float,
) -> None:
    """In place: paint ``items`` into the (h, w, 3) float32 unrolled wall albedo (see ``walls.py``)."""
    for item in items:
        rows, cols = _rows_cols(item, offsets_m[item.edge], texel_m, ceiling_m, albedo.shape[:2])
        block = albedo[rows, cols]
        if block.shape[0] < 1 or block.shape[1] < 1:
            continue
        rng = np.random.default_rng(item.texture_seed)
        painter = {"picture": _paint_picture, "mirror": _paint_mirror, "tv": _paint_tv, "curtain": _paint_curtain}
        painter.get(item.kind, _paint_plate)(rng, block, item, texel_m)


def _frame_px(rng: np.random.Generator, block: NDArray, low_m: float, high_m: float, texel_m: float) -> int:
    return int(min(max(1, round(rng.uniform(low_m, high_m) / texel_m)), (min(block.shape[:2]) - 1) // 2))


def _paint_picture(rng: np.random.Generator, block: NDArray[np.float32], item: WallItem, texel_m: float) -> None:
    """A frame, sometimes a white mat, and a painting/poster-like inner image around the item colour."""
    block[:] = textures.pick_colour(rng, textures.WOODS + ((28, 28, 28), (236, 236, 232), (180, 150, 80)))
    frame = _frame_px(rng, block, 0.015, 0.05, texel_m)
    inner = block[frame : block.shape[0] - frame, frame : block.shape[1] - frame]
    if rng.random() < 0.35:
        inner[:] = textures.srgb_to_linear((240, 238, 232))
        mat = _frame_px(rng, inner, 0.03, 0.08, texel_m)
        inner = inner[mat : inner.shape[0] - mat, mat : inner.shape[1] - mat]
    if inner.size == 0:
        return
    second = textures.pick_colour(rng, POSTER_COLOURS + textures.WALL_TINTS, jitter=0.2)
    blend = np.linspace(0.0, 1.0, inner.shape[0], dtype=np.float32)[:, None, None] ** rng.uniform(0.5, 2.0)
    blobs = textures.fractal_noise(rng, inner.shape[:2], max(2.0, 0.08 / texel_m), 2)[..., None]
    image = item.colour * (1 - 0.4 * blend) + second * (0.4 * blend)
    inner[:] = np.clip(image * (1 + rng.uniform(0.15, 0.4) * blobs), 0.005, 0.95)


def _paint_mirror(rng: np.random.Generator, block: NDArray[np.float32], item: WallItem, texel_m: float) -> None:
    """A bright, nearly flat patch with a diagonal sheen inside a thin frame."""
    block[:] = textures.pick_colour(rng, ((200, 200, 198), (40, 36, 32), (180, 150, 80)))
    frame = _frame_px(rng, block, 0.01, 0.03, texel_m)
    inner = block[frame : block.shape[0] - frame, frame : block.shape[1] - frame]
    rows, cols = np.mgrid[0 : inner.shape[0], 0 : inner.shape[1]].astype(np.float32)
    sheen = 1.0 + 0.08 * np.sin((rows + cols) / max(inner.shape[1], 1) * np.pi * rng.uniform(0.5, 1.5))
    inner[:] = np.clip(item.colour * sheen[..., None], 0.0, 0.95)


def _paint_tv(rng: np.random.Generator, block: NDArray[np.float32], item: WallItem, texel_m: float) -> None:
    """A near-black screen with a slightly lighter bezel and a faint reflection gradient."""
    block[:] = item.colour * np.float32(1.6)
    bezel = _frame_px(rng, block, 0.008, 0.025, texel_m)
    screen = block[bezel : block.shape[0] - bezel, bezel : block.shape[1] - bezel]
    gradient = np.linspace(1.4, 0.8, screen.shape[1], dtype=np.float32)[None, :, None]
    screen[:] = item.colour * gradient


def _paint_plate(rng: np.random.Generator, block: NDArray[np.float32], item: WallItem, texel_m: float) -> None:
    """A light switch or an outlet: an off-white plate with a darker centre."""
    block[:] = item.colour
    h, w = block.shape[:2]
    if h >= 3 and w >= 3:
        block[h // 3 : h - h // 3, w // 3 : w - w // 3] *= np.float32(rng.uniform(0.6, 0.85))


def _paint_curtain(rng: np.random.Generator, block: NDArray[np.float32], item: WallItem, texel_m: float) -> None:
    """Fabric with soft vertical folds (periodic shading across the strip) and a fine weave."""
    cols = np.arange(block.shape[1], dtype=np.float32) * np.float32(texel_m)
    period = rng.uniform(0.07, 0.16)
    folds = 0.78 + 0.22 * np.sin(cols * np.float32(2 * np.pi / period) + rng.uniform(0, 2 * np.pi))
    weave = 1 + 0.05 * textures.value_noise(rng, block.shape[:2], (0.3 / texel_m, 0.01 / texel_m))
    block[:] = np.clip(item.colour * (folds[None, :] * weave)[..., None], 0.005, 0.95)


def _distance_to_walls(points: NDArray[np.float64], polygon_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,) distance of each point to the nearest polygon edge, metres."""
    starts, vectors = polygon_edges(polygon_m)
    rel = points[:, None, :] - starts[None]
    t = np.clip((rel * vectors[None]).sum(-1) / (vectors * vectors).sum(-1)[None], 0.0, 1.0)
    return np.hypot(*(rel - t[..., None] * vectors[None]).transpose(2, 0, 1)).min(axis=1)


def rug_outline(rug: Rug, n: int = 32) -> NDArray[np.float64]:
    """(n, 2) local points on the rug's edge (its rectangle or ellipse), metres."""
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    unit = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    if not rug.elliptic:
        unit = unit / np.abs(unit).max(axis=1, keepdims=True)
    return rug.centre_m + unit * rug.half_size_m


def sample_rugs(
    rng: np.random.Generator, polygon_m: NDArray[np.float64], count: tuple[int, int], probability: float
) -> tuple[Rug, ...]:
    """With ``probability``, ``count``-range rugs inside the floor, ≥ 0.2 m from every wall."""
    if rng.random() >= probability:
        return ()
    rugs = []
    low, high = polygon_m.min(axis=0), polygon_m.max(axis=0)
    wanted = int(rng.integers(max(count[0], 1), count[1] + 1)) if count[1] > 0 else 0
    for _ in range(wanted):
        for _ in range(_TRIES_PER_ITEM):
            half = rng.uniform(0.35, 1.6, 2) * rng.uniform(0.5, 1.0)
            rug = Rug(
                rng.uniform(low, high),
                half,
                bool(rng.random() < 0.25),
                textures.pick_colour(rng, textures.CARPETS + POSTER_COLOURS + textures.WALL_TINTS, jitter=0.12),
                int(rng.integers(2**31)),
            )
            outline = rug_outline(rug)
            if (
                points_in_polygon(outline, polygon_m).all()
                and _distance_to_walls(outline, polygon_m).min() >= _RUG_WALL_MARGIN_M
            ):
                rugs.append(rug)
                break
    return tuple(rugs)


def paint_rugs(albedo: NDArray[np.float32], rugs: Sequence[Rug], origin_m: NDArray[np.float64], texel_m: float) -> None:
    """In place: paint ``rugs`` into the (h, w, 3) floor albedo whose texel (r, c) centre is
    origin + (c, r) + 0.5 texels."""
    for rug in rugs:
        c0, r0 = np.floor((rug.centre_m - rug.half_size_m - origin_m) / texel_m).astype(int)
        c1, r1 = np.ceil((rug.centre_m + rug.half_size_m - origin_m) / texel_m).astype(int)
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = min(r1, albedo.shape[0]), min(c1, albedo.shape[1])
        if r1 <= r0 or c1 <= c0:
            continue
        ys = origin_m[1] + (np.arange(r0, r1) + 0.5) * texel_m
        xs = origin_m[0] + (np.arange(c0, c1) + 0.5) * texel_m
        dx = np.abs(xs[None, :] - rug.centre_m[0]) / rug.half_size_m[0]
        dy = np.abs(ys[:, None] - rug.centre_m[1]) / rug.half_size_m[1]
        radius = np.hypot(dx, dy) if rug.elliptic else np.maximum(dx, dy)
        inside = radius <= 1.0
        rng = np.random.default_rng(rug.texture_seed)
        border = rng.uniform(0.03, 0.12) / float(rug.half_size_m.min())
        pattern = _rug_pattern(rng, (r1 - r0, c1 - c0), rug, texel_m, radius, border)
        region = albedo[r0:r1, c0:c1]
        region[inside] = pattern[inside]


def _rug_pattern(
    rng: np.random.Generator, shape: tuple[int, int], rug: Rug, texel_m: float, radius: NDArray, border: float
) -> NDArray[np.float32]:
    """Pile texture around the rug colour, optional concentric bands, and a darker thin border."""
    pile = 1 + 0.12 * textures.fractal_noise(rng, shape, max(1.5, 0.05 / texel_m), 2)
    colour = np.broadcast_to(rug.colour, shape + (3,)).copy()
    if rng.random() < 0.5:
        band_colour = textures.pick_colour(rng, POSTER_COLOURS + textures.CARPETS, jitter=0.1)
        bands = np.sin(radius * np.pi * rng.integers(2, 6)) > 0.4
        colour[bands] = band_colour
    colour[radius > 1.0 - border] *= np.float32(rng.uniform(0.45, 0.75))
    return np.clip(colour * pile[..., None], 0.005, 0.95).astype(np.float32)
