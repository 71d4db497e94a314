"""Doors, open doorways and windows placed along the walls of a room (local frame, metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.geometry.polygon import polygon_edges

_CLEARANCE_M = 0.12
_WIDE_OPENING_PROBABILITY = 0.25


@dataclass(frozen=True)
class WallRectangle:
    """A rectangle in one wall (an ``Opening``, or a ``decor.WallItem`` painted on it).

    Attributes:
        kind: what it is (the subclass lists the kinds).
        edge: index k of the wall (vertex k → k+1 of the local polygon).
        start_m, end_m: extent along the wall from its start vertex, metres.
        bottom_m, top_m: extent above the floor, metres.
    """

    kind: str
    edge: int
    start_m: float
    end_m: float
    bottom_m: float
    top_m: float


@dataclass(frozen=True)
class Opening(WallRectangle):
    """A door, doorway, open-plan opening or window: a ``WallRectangle`` (its fields first).

    Attributes:
        kind: "door" (a closed door leaf), "doorway" (open, showing the space beyond), "opening"
            (a wide uncased open-plan passage, possibly up to the ceiling) or "window".
        centre_xy: (2,) local position of the opening's centre on the wall line.
        inward_normal: (2,) unit normal of the wall pointing into the room.
    """

    centre_xy: NDArray[np.float64]
    inward_normal: NDArray[np.float64]


@dataclass(frozen=True)
class RoomShell:
    """The empty room that furniture, closet fittings and lights are placed in (local frame, metres).

    Attributes:
        polygon_m: (K, 2) CCW footprint.
        ceiling_m: floor-to-ceiling height.
        camera_m: (2,) camera position, which placed furniture keeps clear of.
        openings: the doors, doorways, openings and windows along the walls.
    """

    polygon_m: NDArray[np.float64]
    ceiling_m: float
    camera_m: NDArray[np.float64]
    openings: tuple[Opening, ...]


def wall_frames(polygon_m: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Per-wall geometry of a CCW polygon.

    Returns:
        starts (K, 2), unit directions (K, 2), lengths (K,), inward normals (K, 2).
    """
    starts, vectors = polygon_edges(polygon_m)
    lengths = np.hypot(vectors[:, 0], vectors[:, 1])
    directions = vectors / lengths[:, None]
    inward = np.stack([-directions[:, 1], directions[:, 0]], axis=1)
    return starts, directions, lengths, inward


def sample_openings(
    rng: np.random.Generator,
    polygon_m: NDArray[np.float64],
    ceiling_m: float,
    doors: tuple[int, int],
    windows: tuple[int, int],
    open_probability: float,
) -> tuple[Opening, ...]:
    """Non-overlapping doors/doorways and windows on walls long enough to hold them."""
    starts, directions, lengths, inward = wall_frames(polygon_m)
    occupied: list[list[tuple[float, float]]] = [[] for _ in lengths]
    wanted = ["door"] * int(rng.integers(doors[0], doors[1] + 1)) + ["window"] * int(
        rng.integers(windows[0], windows[1] + 1)
    )
    placed = []
    for kind in wanted:
        if kind == "door" and rng.random() < _WIDE_OPENING_PROBABILITY:
            # Open-plan opening: no casing, up to the ceiling or a shallow soffit; the layout still closes it.
            width = rng.uniform(1.2, 4.5)
            bottom, top = 0.0, ceiling_m if rng.random() < 0.5 else ceiling_m - rng.uniform(0.1, 0.35)
            kind = "opening"
        elif kind == "door":
            width = rng.choice([rng.uniform(0.7, 0.95), rng.uniform(1.0, 1.8)], p=[0.8, 0.2])
            bottom, top = 0.0, min(rng.uniform(1.98, 2.15) if width < 1.0 else rng.uniform(2.0, 2.4), ceiling_m - 0.08)
            kind = "doorway" if rng.random() < open_probability or width >= 1.0 else "door"
        else:
            width = rng.uniform(0.5, 2.6)
            top = min(rng.uniform(1.9, 2.4), ceiling_m - 0.12)
            bottom = rng.uniform(0.0, 0.2) if rng.random() < 0.15 else rng.uniform(0.5, min(1.1, top - 0.5))
        for _ in range(8):
            k = int(rng.integers(len(lengths)))
            if lengths[k] < width + 2 * _CLEARANCE_M:
                continue
            start = rng.uniform(_CLEARANCE_M, lengths[k] - width - _CLEARANCE_M)
            if any(start < b + _CLEARANCE_M and start + width > a - _CLEARANCE_M for a, b in occupied[k]):
                continue
            occupied[k].append((start, start + width))
            centre = starts[k] + directions[k] * (start + width / 2)
            placed.append(
                Opening(kind, k, float(start), float(start + width), float(bottom), float(top), centre, inward[k])
            )
            break
    return tuple(placed)
