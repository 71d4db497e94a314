"""Rooms behind openings: hand-computed exits from the rectangle, their own materials, and generator 3 kept when off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from seg2reg.data.synth import SynthConfig, generate_sample, generator, render
from seg2reg.data.synth.adjacent import AdjacentRoom, BeyondSurfaces, beyond_columns, sample_adjacent_rooms
from seg2reg.data.synth.openings import Opening
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.layout_maps import WALL

SQUARE = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
CAMERA = np.array([2.0, 2.0])
GAINS = (0.6, 0.8, 1.1)
OPEN_PLAN_SEED = 5000030  # the v3 test room with two open-plan openings
ROOMS_ONLY = SynthConfig(furniture=False, decor=False, adjacent_room_probability=1.0)
OWN_MATERIALS = dataclasses.replace(ROOMS_ONLY, adjacent_floor_probability=1.0, adjacent_wall_probability=1.0)


def _opening(kind: str = "opening") -> Opening:
    """1.5 … 2.5 m along the wall y = 0 (edge 0, inward normal +y)."""
    return Opening(kind, 0, 1.5, 2.5, 0.0, 2.0, np.array([2.0, 0.0]), np.array([0.0, 1.0]))


def _columns(targets: list[tuple[float, float]], left_m: float, right_m: float):
    room = AdjacentRoom(_opening(), left_m, right_m, 2.0, GAINS)
    directions = np.array(targets) - CAMERA
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    perimeter = np.array([x if y == 0.0 else 8.0 for x, y in targets])  # edge 0 runs along x from 0
    return beyond_columns(
        [room], SQUARE, CAMERA, directions.astype(np.float32), perimeter, np.array([0.0, 4.0, 8.0, 12.0, 16.0])
    )


def test_rays_through_the_opening_leave_by_the_back_wall_or_a_side_computed_by_hand() -> None:
    # The room behind spans x ∈ [1.3, 2.7], y ∈ [−2, 0]. From the camera (2, 2): the ray through
    # (2, 0) meets the back wall y = −2 at x = 2. The ray (2 + 0.4 s, 2 − 2 s) through (2.4, 0)
    # would meet it at x = 2.8, past the end side x = 2.7, which it meets first at s = 1.75, y = −1.5.
    # The rays through (1.5, 0) and (2.5, 0) meet the sides x = 1.3 / 2.7 at s = 1.4, y = −0.8.
    beyond = _columns([(2.0, 0.0), (2.4, 0.0), (1.5, 0.0), (2.5, 0.0)], left_m=0.2, right_m=0.2)
    assert beyond.covered.tolist() == [True, True, True, True]
    np.testing.assert_allclose(
        beyond.back_r, [4.0, 1.75 * np.hypot(0.4, 2), 1.4 * np.hypot(0.5, 2), 1.4 * np.hypot(0.5, 2)], rtol=1e-6
    )
    # Unrolled from the opening's start (1.5): start side 0 … 2, back 2 … 3.4, end side 3.4 … 5.4.
    np.testing.assert_allclose(beyond.wall_m, [1.5 + 2 + 0.7, 1.5 + 3.4 + 0.5, 1.5 + 0.8, 1.5 + 3.4 + 1.2], rtol=1e-6)
    np.testing.assert_allclose(beyond.gain, [0.8, 1.1, 0.6, 1.1])


def test_columns_that_miss_every_opening_are_left_to_the_shell() -> None:
    beyond = _columns([(2.0, 0.0), (4.0, 2.0)], left_m=1.0, right_m=1.0)
    assert beyond.covered.tolist() == [True, False]
    assert beyond.gain[1] == 1.0


def test_no_random_draws_when_off_and_only_see_through_openings_get_rooms() -> None:
    openings = [_opening("door"), _opening("window"), _opening("doorway"), _opening("opening")]
    rng = np.random.default_rng(3)
    assert sample_adjacent_rooms(rng, openings, 0.0) == ()
    assert rng.random() == np.random.default_rng(3).random()
    rooms = sample_adjacent_rooms(np.random.default_rng(3), openings, 1.0)
    assert [room.opening.kind for room in rooms] == ["doorway", "opening"]
    for room in rooms:
        assert 0.0 <= room.left_m <= 2.5 and 0.0 <= room.right_m <= 2.5 and 0.9 <= room.depth_m <= 7.0


def _rendered_radiance(monkeypatch, config: SynthConfig, seed: int):
    sample, rendered, _ = _rendered_scene(monkeypatch, config, seed)
    return sample, rendered


def _rendered_scene(monkeypatch, config: SynthConfig, seed: int):
    """The sample, its ``RoomRender`` before furniture and photo effects, and ``render_room``'s arguments."""
    captured = []

    def capture(*args, **kwargs):
        rendered = render.render_room(*args, **kwargs)
        captured.append((rendered, args))
        return rendered

    monkeypatch.setattr(generator, "render_room", capture)
    sample = generate_sample(seed, 64, 128, config)
    return sample, *captured[0]


def test_adjacent_rooms_change_only_the_pixels_seen_through_openings(monkeypatch) -> None:
    plain = dataclasses.replace(ROOMS_ONLY, adjacent_room_probability=0.0)
    shell_sample, shell = _rendered_radiance(monkeypatch, plain, OPEN_PLAN_SEED)
    rooms_sample, rooms = _rendered_radiance(monkeypatch, ROOMS_ONLY, OPEN_PLAN_SEED)
    assert rooms_sample.extra["adjacent_rooms"] >= 1 and shell_sample.extra["adjacent_rooms"] == 0
    np.testing.assert_array_equal(rooms_sample.floor_polygon, shell_sample.floor_polygon)
    np.testing.assert_array_equal(rooms.labels, shell.labels)
    changed = np.abs(rooms.radiance - shell.radiance).max(axis=2) > 1e-6
    assert 0.005 < changed.mean() < 0.3
    assert (rooms.labels[changed] == WALL).all()


def test_own_materials_change_only_the_pixels_seen_through_openings(monkeypatch) -> None:
    same_sample, same = _rendered_radiance(monkeypatch, ROOMS_ONLY, OPEN_PLAN_SEED)
    own_sample, own = _rendered_radiance(monkeypatch, OWN_MATERIALS, OPEN_PLAN_SEED)
    assert same_sample.extra["adjacent_floor_material"] is None and same_sample.extra["adjacent_wall_material"] is None
    assert own_sample.extra["adjacent_floor_material"] and own_sample.extra["adjacent_wall_material"]
    np.testing.assert_array_equal(own_sample.floor_polygon, same_sample.floor_polygon)
    np.testing.assert_array_equal(own.labels, same.labels)
    changed = np.abs(own.radiance - same.radiance).max(axis=2) > 1e-6
    assert 0.002 < changed.mean() < 0.3
    assert (own.labels[changed] == WALL).all()


def _constant(raster, value: float):
    return dataclasses.replace(raster, radiance=np.full_like(raster.radiance, value))


@pytest.mark.parametrize("surface", ["floor", "walls"])
def test_pixels_through_openings_take_the_own_material_computed_by_hand(monkeypatch, surface: str) -> None:
    # A constant raster of value c behind the openings: a floor pixel seen there is c · dimming; a
    # wall pixel is c · 0.8 · (the face's gain) · dimming (``render._back_wall``).
    value = 0.37
    original = generator._beyond_surfaces

    def constant_surface(*args):
        made = original(*args)
        return BeyondSurfaces(**{surface: _constant(getattr(made, surface), value)})

    _, same, _ = _rendered_scene(monkeypatch, ROOMS_ONLY, OPEN_PLAN_SEED)
    monkeypatch.setattr(generator, "_beyond_surfaces", constant_surface)
    _, own, args = _rendered_scene(monkeypatch, OWN_MATERIALS, OPEN_PLAN_SEED)
    exterior, adjacent = args[5], args[6]
    changed = np.abs(own.radiance - same.radiance).max(axis=2) > 1e-6
    assert changed.sum() > 10
    pixels = own.radiance[changed] / np.float32(exterior.beyond_dimming)
    if surface == "floor":
        expected = np.full(len(pixels), value)
    else:
        gains = np.array([g for room in adjacent for g in room.face_gains])
        ratios = pixels[:, 0] / (value * 0.8)
        expected = value * 0.8 * gains[np.abs(ratios[:, None] - gains[None, :]).argmin(axis=1)]
    np.testing.assert_allclose(pixels, np.repeat(expected[:, None], 3, axis=1), rtol=1e-5)


@pytest.mark.parametrize(
    "name", ["adjacent_room_probability", "adjacent_floor_probability", "adjacent_wall_probability"]
)
def test_probability_out_of_range_is_a_clear_error(name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        SynthConfig(**{name: 1.5})
