"""The space beyond open doorways: its back wall shows the room's own wall raster, shifted along it."""

from __future__ import annotations

import numpy as np

from seg2reg.data.synth.render import Exterior, _back_wall
from seg2reg.data.synth.walls import PORTAL_DOORWAY, WallRaster

TEXEL_M = 0.05


def _ramp_walls() -> WallRaster:
    """A 60 × 200 texel wall (3 m high, 10 m of perimeter) whose radiance encodes (column, row)."""
    rows, cols = np.mgrid[0:60, 0:200].astype(np.float32)
    radiance = np.stack([cols / 200, rows / 60, np.full_like(cols, 0.5)], axis=-1)
    portal = np.zeros((60, 200), dtype=np.uint8)
    portal[10:20, 150:160] = PORTAL_DOORWAY
    return WallRaster(radiance, portal, TEXEL_M, np.array([0.0, 10.0]), 3.0, "paint")


def _exterior(shift_m: float) -> Exterior:
    grey = np.full(3, 0.5, dtype=np.float32)
    return Exterior(2.0, 1.0, shift_m, grey, grey, False, 0.05)


def test_back_wall_samples_the_shifted_texel_at_its_height() -> None:
    walls = _ramp_walls()
    ceiling_z = -1.4  # camera 1.6 m above the floor, 3 m ceiling
    wall_x = np.array([20.0, 195.0], dtype=np.float32)
    # Texel rows 30 and 45: z = ceiling_z + (row + 0.5) · texel.
    z = np.array([ceiling_z + 30.5 * TEXEL_M, ceiling_z + 45.5 * TEXEL_M], dtype=np.float32)
    colour = _back_wall(walls, _exterior(1.0), wall_x, z, ceiling_z)
    # 1 m = 20 texels further along; 195 + 20 wraps around the 200-texel perimeter to 15.
    expected = 0.8 * np.array([[40 / 200, 30 / 60, 0.5], [15 / 200, 45 / 60, 0.5]], dtype=np.float32)
    np.testing.assert_allclose(colour, expected, atol=1e-3)


def test_back_wall_replaces_portal_texels_by_the_mean_wall_colour() -> None:
    walls = _ramp_walls()
    ceiling_z = -1.4
    z = np.array([ceiling_z + 15.5 * TEXEL_M], dtype=np.float32)
    colour = _back_wall(walls, _exterior(2.0), np.array([115.0], dtype=np.float32), z, ceiling_z)  # lands on texel 155
    mean = walls.radiance.reshape(-1, 3)[::97].mean(axis=0)
    np.testing.assert_allclose(colour[0], 0.8 * mean, atol=1e-6)
    assert abs(colour[0, 0] - 0.8 * 155 / 200) > 0.05
