"""Painted rooms: box and L-shaped rooms whose panorama is their surface-label map in flat colours.

A deterministic, instant data source for smoke tests, tiny configs and overfitting checks:
ceiling, floor and each wall get their own colour, so the layout is exactly visible in the
image and a network can learn it in a few dozen steps. Not a substitute for the synthetic
generator (``seg2reg.data.synth``) or real data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Union, overload

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect, layout_maps
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection

_CEILING_RGB = (235, 235, 225)
_FLOOR_RGB = (120, 80, 50)
_WALL_RGB = ((200, 60, 60), (60, 160, 60), (60, 90, 200), (210, 180, 50), (150, 70, 170), (60, 180, 190))


def painted_room_polygon(rng: np.random.Generator) -> tuple[NDArray[np.float64], float]:
    """A random cuboid (half the time) or L-shaped room around the camera, and its height.

    Returns:
        (K, 2) counter-clockwise polygon (K = 4 or 6) and the layout height, canonical units.
    """
    x0, y0 = -rng.uniform(1.0, 4.0, size=2)
    x1, y1 = rng.uniform(1.0, 4.0, size=2)
    if rng.random() < 0.5:
        polygon = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    else:
        cut_x, cut_y = rng.uniform(0.2, 0.7, size=2) * (x1, y1)
        polygon = np.array([[x0, y0], [x1, y0], [x1, y1 - cut_y], [x1 - cut_x, y1 - cut_y], [x1 - cut_x, y1], [x0, y1]])
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return polygon @ rotation.T, float(rng.uniform(2.6, 3.8))


def paint_room(polygon: NDArray[np.float64], layout_height: float, height: int) -> NDArray[np.uint8]:
    """The (H, 2H, 3) uint8 panorama of a layout: flat ceiling, floor and per-wall colours."""
    width = 2 * height
    labels = layout_maps.surface_labels(polygon, layout_height, height, width)
    _, edges = ray_polygon_intersection(equirect.u_to_direction(equirect.col_to_u(np.arange(width), width)), polygon)
    wall_colours = np.asarray(_WALL_RGB, dtype=np.uint8)[edges % len(_WALL_RGB)]  # (W, 3)
    image = np.broadcast_to(wall_colours[None], (height, width, 3)).copy()
    image[labels == layout_maps.CEILING] = _CEILING_RGB
    image[labels == layout_maps.FLOOR] = _FLOOR_RGB
    return image


class PaintedRooms(Sequence[LayoutSample]):
    """``n`` painted rooms; room i is a pure function of (seed, i, height).

    Args:
        n: number of rooms.
        seed: base seed.
        height: image height H (the width is 2H).
    """

    def __init__(self, n: int, seed: int, height: int) -> None:
        if n < 1 or height < 4 or height % 2:
            raise InvalidParameterError(f"painted rooms need n ≥ 1 and an even height ≥ 4, got n={n}, height={height}")
        self.n, self.seed, self.height = n, seed, height

    def __len__(self) -> int:
        return self.n

    @overload
    def __getitem__(self, index: int) -> LayoutSample: ...

    @overload
    def __getitem__(self, index: slice) -> list[LayoutSample]: ...

    def __getitem__(self, index: Union[int, slice]) -> Union[LayoutSample, list[LayoutSample]]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self.n))]
        if not -self.n <= index < self.n:
            raise IndexError(f"painted room {index} out of range (n={self.n})")
        index %= self.n
        polygon, layout_height = painted_room_polygon(np.random.default_rng([self.seed, index]))
        return LayoutSample(
            image=paint_room(polygon, layout_height, self.height),
            floor_polygon=polygon,
            layout_height=layout_height,
            name=f"painted-{self.seed}-{index}",
            extra={"source": "painted", "seed": self.seed, "index": index},
        )
