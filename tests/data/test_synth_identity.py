"""The synthetic renderer draws bit for bit what generator version 3 drew before its wall loop was
rewritten as one helper over ``walls.WallStrip`` (``GENERATOR_VERSION`` unchanged).

The reference digests were produced by the previous implementation (commit 6e16eb2, per-wall
functions taking 9–13 positional arguments) with NumPy 2.4.6 and OpenCV 5.1.0 on x86-64: the first
16 hex digits of the SHA-256 of the uint8 photo of ``generate_sample`` and of the float32 linear
radiance of the rendered scene before the photo. Another NumPy or OpenCV build may round
differently; then regenerate them from the commit named here, never from the code under test.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from seg2reg.data.synth import GENERATOR_VERSION, SynthConfig, generate_sample
from seg2reg.data.synth.generator import _render_scene
from seg2reg.data.synth.rooms import sample_room
from seg2reg.data.synth.special_rooms import draw_room_type

H, W = 64, 128
SUNNY = SynthConfig(
    sun_probability=1.0,
    night_probability=0.0,
    adjacent_room_probability=0.6,
    adjacent_wall_probability=0.5,
    open_doorway_probability=0.8,
)
SPECIAL_KINDS = ("hallway", "closet", "plain_closet", "sliding_closet", "adjacent_floor", "adjacent_wall")
SPECIAL = SynthConfig(**{f"{kind}_probability": 0.5 for kind in SPECIAL_KINDS})
"""Hallways and closets (plain, sliding), neighbouring rooms with their own floors and walls: each half the time."""
PHOTOS = ("723727c392e96581", "f2368e3feb55439f", "f9e28197f9f7eb68", "3bef24eb0d6dc0c1", "8f349035b85a3d46")
SUNNY_RADIANCE = ("657b0eaec97769e6", "07082fca742d45e0", "3a3b784d89a9c4b6", "3963de228acaba37", "063bf4b71c805b0b")
SPECIAL_RADIANCE = ("6dc802303ce09cd1", "81f0dabdf6324df7", "367c188592c6b109", "4ace5e7ded83cff9", "b016f798670eae46")


def _digest(array: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()[:16]


def _radiance(seed: int, config: SynthConfig) -> np.ndarray:
    """The scene's linear radiance, drawn from the seed's generator as ``generate_sample`` draws it."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, int(GENERATOR_VERSION)]))
    room = sample_room(rng, config, draw_room_type(rng, config.hallway_probability, config.closet_probability))
    return _render_scene(rng, room, config, H, W)[0].radiance


def test_the_generator_version_is_the_one_the_digests_were_made_with() -> None:
    assert GENERATOR_VERSION == "3"


@pytest.mark.parametrize("seed", range(len(PHOTOS)))
def test_default_photos_are_unchanged(seed: int) -> None:
    assert _digest(generate_sample(seed, H, W).image) == PHOTOS[seed]


@pytest.mark.parametrize("seed", range(len(SUNNY_RADIANCE)))
def test_sunlit_rooms_with_spaces_beyond_their_doorways_are_unchanged(seed: int) -> None:
    radiance = _radiance(seed, SUNNY)
    assert radiance.dtype == np.float32 and radiance.shape == (H, W, 3)
    assert _digest(radiance) == SUNNY_RADIANCE[seed]


@pytest.mark.parametrize("seed", range(len(SPECIAL_RADIANCE)))
def test_hallways_and_closets_are_unchanged(seed: int) -> None:
    assert _digest(_radiance(seed, SPECIAL)) == SPECIAL_RADIANCE[seed]
