"""Light sources of a synthetic room and the irradiance they cast (linear RGB).

Positions are in the room's local frame as (x, y, height above the floor), metres.
Ceiling fixtures emit mostly downward; windows are area-like sources just outside the wall
emitting into the room; an optional sun adds hard-edged patches below windows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth.openings import Opening, RoomShell
from seg2reg.service.core.geometry.polygon import points_in_polygon

_SOFTENING_M2 = 0.08


@dataclass(frozen=True)
class Light:
    """A point-like source.

    Attributes:
        position: (3,) local (x, y, height) metres.
        colour: (3,) linear RGB power (irradiance at 1 m on-axis).
        axis: (3,) unit main emission direction.
        directivity: 0 = isotropic … 1 = pure cosine lobe around ``axis``.
    """

    position: NDArray[np.float64]
    colour: NDArray[np.float32]
    axis: NDArray[np.float64]
    directivity: float


@dataclass(frozen=True)
class Lighting:
    """All light of a scene: point sources, ambient bounce light and the sun (or none)."""

    lights: tuple[Light, ...]
    ambient: NDArray[np.float32]
    sun_direction: Optional[NDArray[np.float64]]
    sun_colour: NDArray[np.float32]
    night: bool


def kelvin_to_rgb(kelvin: float) -> NDArray[np.float32]:
    """Approximate linear RGB (max channel 1) of a black body at ``kelvin`` (2000–10000 K)."""
    t = kelvin / 100.0
    red = 1.0 if t <= 66 else np.clip(1.292936 * (t - 60) ** -0.1332, 0, 1)
    green = (
        np.clip(0.3900816 * np.log(t) - 0.6318414, 0, 1) if t <= 66 else np.clip(1.1298909 * (t - 60) ** -0.0755, 0, 1)
    )
    blue = 1.0 if t >= 66 else (0.0 if t <= 19 else np.clip(0.5432068 * np.log(t - 10) - 1.1962541, 0, 1))
    rgb = np.array([red, green, blue], dtype=np.float32) ** 2.2
    return (rgb / rgb.max()).astype(np.float32)


def sample_lighting(
    rng: np.random.Generator,
    shell: RoomShell,
    light_count: tuple[int, int],
    night_probability: float,
    sun_probability: float,
) -> tuple[Lighting, tuple[NDArray[np.float64], ...]]:
    """Ceiling fixtures, window light, ambient and sun for one room.

    Returns:
        (lighting, fixture positions (3,) each, for drawing the fixtures on the ceiling).
    """
    polygon_m, ceiling_m = shell.polygon_m, shell.ceiling_m
    night = bool(rng.random() < night_probability)
    windows = [o for o in shell.openings if o.kind == "window"]
    count = int(rng.integers(light_count[0], light_count[1] + 1))
    if night or not windows:
        count = max(count, 1)
    warm = kelvin_to_rgb(rng.uniform(2700, 4200))
    fixture_power = rng.uniform(1.0, 3.0) * (1.6 if night else 1.0) * ceiling_m**2 / 6.0
    fixtures = tuple(_fixture_position(rng, polygon_m, ceiling_m) for _ in range(count))
    lights = [Light(p, (warm * fixture_power).astype(np.float32), np.array([0.0, 0.0, -1.0]), 0.6) for p in fixtures]
    daylight = kelvin_to_rgb(rng.uniform(5200, 8000))
    for window in windows if not night else ():
        area = (window.end_m - window.start_m) * (window.top_m - window.bottom_m)
        power = rng.uniform(1.2, 3.0) * area
        position = np.append(window.centre_xy - window.inward_normal * 0.15, (window.bottom_m + window.top_m) / 2)
        axis = np.append(window.inward_normal, -0.25)
        lights.append(Light(position, (daylight * power).astype(np.float32), axis / np.linalg.norm(axis), 0.9))
    total = sum(float(light.colour.mean()) for light in lights)
    ambient = (0.05 + 0.04 * total / max(1.0, len(lights))) * (warm if night else 0.5 * (warm + daylight))
    sun = None
    if windows and not night and rng.random() < sun_probability:
        elevation = rng.uniform(np.deg2rad(20), np.deg2rad(55))
        inward = windows[int(rng.integers(len(windows)))].inward_normal
        azimuth = np.arctan2(inward[1], inward[0]) + rng.uniform(-0.7, 0.7)
        sun = np.array([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation), -np.sin(elevation)])
    sun_colour = kelvin_to_rgb(rng.uniform(4800, 5800)) * rng.uniform(2.0, 5.0)
    return Lighting(tuple(lights), ambient.astype(np.float32), sun, sun_colour.astype(np.float32), night), fixtures


def _fixture_position(
    rng: np.random.Generator, polygon_m: NDArray[np.float64], ceiling_m: float
) -> NDArray[np.float64]:
    low, high = polygon_m.min(axis=0), polygon_m.max(axis=0)
    candidates = rng.uniform(low, high, size=(64, 2))
    inside = candidates[points_in_polygon(candidates, polygon_m)]
    xy = inside[0] if len(inside) else polygon_m.mean(axis=0)
    return np.append(xy, ceiling_m - rng.uniform(0.02, 0.25))


def irradiance(lighting: Lighting, points: NDArray[np.float32], normals: NDArray[np.float32]) -> NDArray[np.float32]:
    """Direct + ambient irradiance at surface points.

    Args:
        points: (N, 3) local (x, y, height) metres.
        normals: (N, 3) or (3,) unit surface normals pointing into the room.

    Returns:
        (N, 3) float32 linear RGB.
    """
    total = np.broadcast_to(lighting.ambient, (len(points), 3)).astype(np.float32).copy()
    for light in lighting.lights:
        delta = light.position.astype(np.float32)[None, :] - points
        dist2 = np.einsum("ij,ij->i", delta, delta) + _SOFTENING_M2
        inv = 1.0 / np.sqrt(dist2)
        cos_surface = np.clip(np.sum(delta * normals, axis=-1) * inv, 0.0, None)
        cos_light = np.clip(-(delta @ light.axis.astype(np.float32)) * inv, 0.0, None)
        lobe = (1.0 - light.directivity) + light.directivity * cos_light
        total += (cos_surface * lobe / dist2)[:, None] * light.colour[None, :]
    return total


def sunlit(lighting: Lighting, openings: Sequence[Opening], points: NDArray, normal: NDArray) -> NDArray[np.float32]:
    """Sun irradiance factor (N,) at points (N, 3) with a shared normal (3,): cos term where the
    straight path toward the sun leaves the room through a window, 0 elsewhere (or with no sun)."""
    sun = lighting.sun_direction
    lit = np.zeros(len(points), dtype=np.float32)
    cos_term = float(-np.dot(sun, normal)) if sun is not None else 0.0
    if sun is None or cos_term <= 0:
        return lit
    toward_sun = -sun
    for window in (o for o in openings if o.kind == "window"):
        facing = -float(np.dot(toward_sun[:2], window.inward_normal))
        if facing <= 1e-3:
            continue
        depth = (points[:, :2] - window.centre_xy) @ window.inward_normal
        t = depth / facing
        along = np.array([window.inward_normal[1], -window.inward_normal[0]])
        offset = (points[:, :2] + t[:, None] * toward_sun[:2] - window.centre_xy) @ along
        height = points[:, 2] + t * toward_sun[2]
        inside = (depth > 0.01) & (np.abs(offset) < (window.end_m - window.start_m) / 2)
        inside &= (height > window.bottom_m) & (height < window.top_m)
        lit[inside] = cos_term
    return lit
