"""Door-lined hallways and walk-in closets: drawn only when asked, shaped as specified, labels unchanged."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely

from seg2reg.data.synth import SynthConfig, generate_sample
from seg2reg.data.synth.openings import RoomShell, sample_openings
from seg2reg.data.synth.rooms import sample_room
from seg2reg.data.synth.special_rooms import (
    CLOSET_DOORS,
    closet_fittings,
    draw_room_type,
    plain_closet_opening,
    sliding_closet_openings,
    wire_shelving,
)
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import metres_to_canonical

HALLWAYS = SynthConfig(hallway_probability=1.0)
CLOSETS = SynthConfig(closet_probability=1.0)


def test_no_random_draw_when_both_are_off_and_frequencies_when_on() -> None:
    rng = np.random.default_rng(5)
    assert draw_room_type(rng, 0.0, 0.0) == "room"
    assert rng.random() == np.random.default_rng(5).random()
    rng = np.random.default_rng(0)
    kinds = [draw_room_type(rng, 0.3, 0.2) for _ in range(4000)]
    assert kinds.count("hallway") / 4000 == pytest.approx(0.3, abs=0.025)
    assert kinds.count("closet") / 4000 == pytest.approx(0.2, abs=0.025)


def test_the_two_probabilities_are_exclusive() -> None:
    with pytest.raises(InvalidParameterError, match="at most 1"):
        SynthConfig(hallway_probability=0.7, closet_probability=0.4)


@pytest.mark.parametrize("seed", range(6))
def test_a_hallway_is_a_long_narrow_box_lined_with_doors(seed: int) -> None:
    rng = np.random.default_rng(seed)
    room = sample_room(rng, HALLWAYS, "hallway")
    low, high = room.local_polygon_m.min(axis=0), room.local_polygon_m.max(axis=0)
    width, length = sorted(high - low)
    assert len(room.local_polygon_m) == 4 and 1.0 <= width <= 1.8 and 3.5 <= length <= 11.0
    openings = sample_openings(rng, room.local_polygon_m, room.ceiling_height_m, (4, 9), (0, 1), 0.45)
    doors = [o for o in openings if o.kind != "window"]
    assert len(doors) >= 3  # up to 9 asked; a short end wall may refuse one


def test_hallway_scenes_have_more_doors_than_rooms() -> None:
    hall = [generate_sample(seed, 32, 64, HALLWAYS).extra for seed in range(8)]
    rooms = [generate_sample(seed, 32, 64).extra for seed in range(8)]
    assert {extra["room_kind"] for extra in hall} == {"hallway"}
    assert np.mean([e["openings"] for e in hall]) > np.mean([e["openings"] for e in rooms]) + 1.5


@pytest.mark.parametrize("seed", range(6))
def test_closet_fittings_line_the_walls_clear_of_camera_and_door(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    room = sample_room(rng, CLOSETS, "closet")
    polygon = room.local_polygon_m
    openings = sample_openings(rng, polygon, room.ceiling_height_m, CLOSET_DOORS, (0, 0), 0.45)
    solids = closet_fittings(rng, RoomShell(polygon, room.ceiling_height_m, room.camera_local_m, openings))
    area = shapely.Polygon(polygon).area
    assert len(polygon) == 4 and 1.0 <= area <= 2.6 * 2.2 + 1e-9
    inside = shapely.Polygon(polygon).buffer(1e-6)
    camera = shapely.Point(room.camera_local_m)
    for solid in solids:
        footprint = shapely.Polygon(solid.footprint())
        assert inside.contains(footprint)
        assert footprint.distance(camera) >= 0.3 - 1e-9
        assert 0.0 <= solid.bottom_m < solid.top_m <= room.ceiling_height_m
    door_walls = {o.edge for o in openings}
    lined = {k for k in range(4) if k not in door_walls}
    assert solids or not lined  # a wall without a door gets a unit unless the camera is too close


def test_closet_fittings_hide_the_floor_line_but_never_change_the_label() -> None:
    with_fittings = [generate_sample(seed, 64, 128, CLOSETS) for seed in range(4)]
    bare = [generate_sample(seed, 64, 128, dataclasses.replace(CLOSETS, furniture=False)) for seed in range(4)]
    assert sum(s.extra["furniture"] for s in with_fittings) > 8
    for fitted, empty in zip(with_fittings, bare):
        np.testing.assert_array_equal(fitted.floor_polygon, empty.floor_polygon)
        assert fitted.layout_height == empty.layout_height
        assert fitted.extra["room_kind"] == "closet" and fitted.extra["openings"] == 1
        assert fitted.extra["adjacent_rooms"] == 1  # the open doorway shows the room it opens onto
        assert not np.array_equal(fitted.image, empty.image)
    side = np.sqrt(shapely.Polygon(with_fittings[0].floor_polygon).area)
    assert side < metres_to_canonical(2.6, with_fittings[0].camera_height_m)


PLAIN_CLOSETS = SynthConfig(closet_probability=1.0, plain_closet_probability=1.0)


def test_plain_closets_are_drawn_only_in_closet_scenes_when_asked() -> None:
    off = [generate_sample(seed, 32, 64, CLOSETS).extra["plain_closet"] for seed in range(6)]
    half = [
        generate_sample(seed, 32, 64, dataclasses.replace(CLOSETS, plain_closet_probability=0.5)).extra["plain_closet"]
        for seed in range(40)
    ]
    rooms = [generate_sample(seed, 32, 64, SynthConfig(plain_closet_probability=1.0)) for seed in range(4)]
    assert not any(off)
    assert 10 <= sum(half) <= 30
    assert all(s.extra["room_kind"] != "closet" and not s.extra["plain_closet"] for s in rooms)
    with pytest.raises(InvalidParameterError, match="plain_closet_probability"):
        SynthConfig(plain_closet_probability=1.5)


@pytest.mark.parametrize("seed", range(12))
def test_a_plain_closet_opening_spans_most_of_one_wall(seed: int) -> None:
    rng = np.random.default_rng(seed)
    room = sample_room(rng, PLAIN_CLOSETS, "closet")
    opening = plain_closet_opening(rng, room.local_polygon_m, room.ceiling_height_m)
    wall = np.diff(np.vstack([room.local_polygon_m, room.local_polygon_m[:1]]), axis=0)[opening.edge]
    length, width = float(np.hypot(*wall)), opening.end_m - opening.start_m
    assert opening.kind in ("doorway", "opening") and opening.bottom_m == 0.0
    assert 0.12 - 1e-9 <= opening.start_m and opening.end_m <= length - 0.12 + 1e-9
    assert width >= min(0.6 * length, 0.8) - 1e-9 or width == pytest.approx(length - 0.24)
    assert 2.0 - 0.36 <= opening.top_m <= room.ceiling_height_m


def test_a_plain_closet_opening_may_fill_its_wall_to_the_casings() -> None:
    """A 2.35 m wall drawn at 90 % is clipped to the wall less its casings: seed 4968 (found by
    search) leaves no room to place it, which raised ``high - low < 0`` from float rounding."""
    polygon = np.array([[0.0, 0.0], [2.35, 0.0], [2.35, 1.0], [0.0, 1.0]])
    opening = plain_closet_opening(np.random.default_rng(4968), polygon, 2.5)
    assert opening.start_m == pytest.approx(0.12) and opening.end_m == pytest.approx(2.35 - 0.12)


@pytest.mark.parametrize("seed", range(8))
def test_wire_shelving_keeps_the_wall_floor_line_in_view(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    room = sample_room(rng, PLAIN_CLOSETS, "closet")
    polygon = room.local_polygon_m
    openings = (plain_closet_opening(rng, polygon, room.ceiling_height_m),)
    solids = wire_shelving(rng, RoomShell(polygon, room.ceiling_height_m, room.camera_local_m, openings))
    inside = shapely.Polygon(polygon).buffer(1e-6)
    for solid in solids:
        footprint = shapely.Polygon(solid.footprint())
        assert inside.contains(footprint)
        assert footprint.distance(shapely.Point(room.camera_local_m)) >= 0.3 - 1e-9
        assert 0.2 - 1e-9 <= solid.bottom_m < solid.top_m <= room.ceiling_height_m


def test_plain_closets_are_plain_and_keep_their_label() -> None:
    plain = [generate_sample(seed, 64, 128, PLAIN_CLOSETS) for seed in range(6)]
    bare = [generate_sample(seed, 64, 128, dataclasses.replace(PLAIN_CLOSETS, furniture=False)) for seed in range(6)]
    assert sum(s.extra["furniture"] for s in plain) > 0
    for fitted, empty in zip(plain, bare):
        assert fitted.extra["plain_closet"] and fitted.extra["wall_material"] == "paint"
        assert fitted.extra["wall_decor"] == 0 and fitted.extra["rugs"] == 0
        assert fitted.extra["openings"] == 1 and fitted.extra["adjacent_rooms"] == 1
        np.testing.assert_array_equal(fitted.floor_polygon, empty.floor_polygon)
        assert fitted.layout_height == empty.layout_height


@pytest.mark.parametrize("seed", range(8))
def test_a_sliding_closet_opens_its_longest_wall_but_for_the_stacked_leaves(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    room = sample_room(rng, PLAIN_CLOSETS, "closet")
    door, opening = sliding_closet_openings(rng, room.local_polygon_m, room.ceiling_height_m)
    lengths = np.hypot(*np.diff(np.vstack([room.local_polygon_m, room.local_polygon_m[:1]]), axis=0).T)
    k = int(np.argmax(lengths))
    assert (door.kind, opening.kind) == ("door", "opening") and door.edge == opening.edge == k
    spans = sorted([(door.start_m, door.end_m), (opening.start_m, opening.end_m)])
    assert spans[0][1] == pytest.approx(spans[1][0])  # the leaves and the opening meet
    assert 0.05 - 1e-9 <= spans[0][0] <= 0.15 + 1e-9 and spans[0][0] == pytest.approx(lengths[k] - spans[1][1])
    width = lengths[k] - 2 * spans[0][0]
    assert 0.3 * width - 1e-9 <= door.end_m - door.start_m <= 0.5 * width + 1e-9
    assert door.top_m == opening.top_m and room.ceiling_height_m - 0.3 <= door.top_m <= room.ceiling_height_m - 0.05


def test_sliding_closets_keep_their_label() -> None:
    config = dataclasses.replace(PLAIN_CLOSETS, sliding_closet_probability=1.0)
    sliding = [generate_sample(seed, 64, 128, config) for seed in range(4)]
    plain = [generate_sample(seed, 64, 128, PLAIN_CLOSETS) for seed in range(4)]
    for slid, unslid in zip(sliding, plain):
        assert slid.extra["openings"] == 2 and slid.extra["adjacent_rooms"] == 1
        np.testing.assert_array_equal(slid.floor_polygon, unslid.floor_polygon)
        assert slid.layout_height == unslid.layout_height
