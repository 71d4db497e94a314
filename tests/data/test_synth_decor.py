"""Wall decor, curtains and rugs: where they land, that they never touch the labels, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from seg2reg.data.synth import SynthConfig, generate_sample, generator
from seg2reg.data.synth.decor import Rug, WallItem, paint_rugs, rug_outline, sample_rugs, sample_wall_decor
from seg2reg.data.synth.openings import Opening
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import WALL, surface_labels

H, W = 64, 128
BUSY = SynthConfig(
    furniture=False,
    camera_effects=False,
    include_surface_labels=True,
    wall_decor_per_room=(5, 5),
    curtain_probability=1.0,
    rug_probability=1.0,
    rugs_per_room=(2, 2),
    windows_per_room=(1, 4),
)
RED = np.array([0.8, 0.02, 0.02], dtype=np.float32)


@pytest.mark.parametrize("seed", range(6))
def test_decor_forced_on_keeps_the_exact_layout_labels(seed: int) -> None:
    sample = generate_sample(seed, H, W, BUSY)
    assert sample.extra["wall_decor"] + sample.extra["rugs"] > 0
    expected = surface_labels(sample.floor_polygon, sample.layout_height, H, W)
    assert np.array_equal(sample.extra["surface_labels"], expected)


def test_decor_is_deterministic_and_changes_the_image_not_the_labels() -> None:
    a, b = generate_sample(4, H, W, BUSY), generate_sample(4, H, W, BUSY)
    plain = generate_sample(
        4,
        H,
        W,
        SynthConfig(
            furniture=False, camera_effects=False, include_surface_labels=True, windows_per_room=(1, 4), decor=False
        ),
    )
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.extra["surface_labels"], plain.extra["surface_labels"])
    assert not np.array_equal(a.image, plain.image)


def _render_with(monkeypatch, items_for) -> tuple:
    """Render one cuboid room with no openings/furniture/rugs, the wall decor replaced by
    ``items_for(lengths, ceiling)``.

    The photo step (auto-exposure, white balance: global) is replaced by keeping the linear radiance.
    """
    captured = {}

    def fake(rng, lengths, ceiling_m, openings, count, probability):
        captured["lengths"], captured["ceiling_m"] = lengths, ceiling_m
        captured["items"] = items_for(lengths, ceiling_m)
        return captured["items"]

    def keep_radiance(rng, radiance, config):
        captured["radiance"] = radiance.copy()
        return np.zeros(radiance.shape, dtype=np.uint8)

    monkeypatch.setattr(generator, "sample_wall_decor", fake)
    monkeypatch.setattr(generator, "_photograph", keep_radiance)
    config = SynthConfig(
        furniture=False,
        camera_effects=False,
        include_surface_labels=True,
        shape_weights=(1, 0, 0, 0),
        doors_per_room=(0, 0),
        windows_per_room=(0, 0),
        rug_probability=0.0,
        night_probability=0.0,
    )
    return generate_sample(7, 128, 256, config), captured


def _item_pixels(sample, item: WallItem, lengths: np.ndarray, fraction_s: np.ndarray, height_m: np.ndarray) -> tuple:
    """(col, row) of points on ``item`` at fractions of its width and heights above the floor (metres)."""
    polygon = sample.floor_polygon
    start, end = polygon[item.edge], polygon[(item.edge + 1) % len(polygon)]
    s = item.start_m + fraction_s * (item.end_m - item.start_m)
    xy = start + (s / lengths[item.edge])[:, None] * (end - start)
    z = equirect.CANONICAL_CAMERA_HEIGHT * (1 - height_m / sample.camera_height_m)
    u, v = equirect.xyz_to_uv(np.concatenate([xy, z[:, None]], axis=1))
    return equirect.u_to_col(u, 256), equirect.v_to_row(v, 128)


def _picture(colour: np.ndarray):
    def items_for(lengths, ceiling_m):
        k = int(np.argmax(lengths))
        return (WallItem("picture", k, lengths[k] / 2 - 0.4, lengths[k] / 2 + 0.4, 1.2, 1.8, colour, 5),)

    return items_for


def test_a_red_picture_lands_in_the_direction_computed_from_the_geometry(monkeypatch) -> None:
    with_decor, captured = _render_with(monkeypatch, _picture(RED))
    _, green_captured = _render_with(monkeypatch, _picture(RED[[1, 0, 2]]))
    without, plain_captured = _render_with(monkeypatch, lambda lengths, ceiling_m: ())
    item, lengths = captured["items"][0], captured["lengths"]
    col, row = _item_pixels(with_decor, item, lengths, np.array([0.5]), np.array([1.5]))
    c, r = int(round(col[0])) % 256, int(round(row[0]))
    # Same (possibly tinted) light on albedo red − green = (0.78, −0.78, 0), whatever the wall's own colour;
    # a picture drawn anywhere else would leave the difference 0 here.
    difference = captured["radiance"][r, c] - green_captured["radiance"][r, c]
    assert difference[0] > 0.05 and difference[1] < -0.05 and abs(difference[2]) < 0.1 * difference[0]
    edge = np.linspace(0.0, 1.0, 40)
    cols, rows = _item_pixels(
        with_decor,
        item,
        lengths,
        np.concatenate([edge, edge, np.zeros(40), np.ones(40)]),
        np.concatenate([np.full(40, 1.2), np.full(40, 1.8), 1.2 + 0.6 * edge, 1.2 + 0.6 * edge]),
    )
    offset = (np.arange(256)[None, :] - c + 128) % 256 - 128
    rel_cols = (cols - c + 128) % 256 - 128
    inside = (
        (offset >= rel_cols.min() - 2)
        & (offset <= rel_cols.max() + 2)
        & (np.arange(128)[:, None] >= rows.min() - 2)
        & (np.arange(128)[:, None] <= rows.max() + 2)
    )
    changed = np.any(captured["radiance"] != plain_captured["radiance"], axis=-1)
    assert changed[inside].mean() > 0.5
    assert not changed[(with_decor.extra["surface_labels"] == WALL) & ~inside].any()
    assert np.array_equal(with_decor.extra["surface_labels"], without.extra["surface_labels"])


def test_wall_decor_stays_clear_of_openings_and_wall_ends_at_plausible_heights() -> None:
    lengths = np.array([4.0, 3.0, 4.0, 3.0])
    window = Opening("window", 0, 1.0, 2.5, 0.8, 2.1, np.zeros(2), np.array([0.0, 1.0]))
    door = Opening("door", 1, 0.5, 1.4, 0.0, 2.05, np.zeros(2), np.array([-1.0, 0.0]))
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(60):
        for item in sample_wall_decor(rng, lengths, 3.0, (window, door), (3, 5), 0.5):
            kinds.add(item.kind)
            assert 0.0 <= item.start_m < item.end_m <= lengths[item.edge]
            assert 0.0 <= item.bottom_m < item.top_m <= 3.0
            centre = (item.bottom_m + item.top_m) / 2
            if item.kind == "curtain":
                assert item.edge == 0 and (item.end_m <= window.start_m or item.start_m >= window.end_m)
                continue
            for opening in (window, door):
                if opening.edge == item.edge:
                    assert item.end_m <= opening.start_m - 0.15 or item.start_m >= opening.end_m + 0.15
            bounds = {"picture": (1.2, 2.0), "tv": (0.8, 1.6), "mirror": (1.3, 1.7)}.get(item.kind, (0.2, 1.35))
            assert bounds[0] - 1e-9 <= centre <= bounds[1] + 1e-9
    assert kinds == {"picture", "mirror", "tv", "switch", "outlet", "curtain"}


def test_rugs_lie_inside_the_floor_at_least_20_cm_from_every_wall() -> None:
    polygon = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 2.0], [2.5, 2.0], [2.5, 4.0], [0.0, 4.0]])
    inner = Polygon(polygon).buffer(-0.2 + 1e-6)
    rng = np.random.default_rng(1)
    rugs = [rug for _ in range(40) for rug in sample_rugs(rng, polygon, (1, 2), 1.0)]
    assert len(rugs) > 20 and any(r.elliptic for r in rugs)
    for rug in rugs:
        assert inner.contains(Polygon(rug_outline(rug, 64)))
    assert sample_rugs(np.random.default_rng(2), polygon, (1, 2), 0.0) == ()


def test_a_painted_rug_covers_its_rectangle_or_ellipse_only() -> None:
    albedo = np.full((100, 100, 3), 0.5, dtype=np.float32)
    origin, texel = np.array([-1.0, -1.0]), 0.02
    rug = Rug(np.array([0.0, 0.2]), np.array([0.5, 0.3]), True, RED, 3)
    paint_rugs(albedo, [rug], origin, texel)
    centre_col, centre_row = (rug.centre_m - origin) / texel
    assert albedo[int(centre_row), int(centre_col), 0] > 2 * albedo[int(centre_row), int(centre_col), 1]
    corner = ((rug.centre_m + 0.95 * rug.half_size_m - origin) / texel).astype(int)
    assert np.all(albedo[corner[1], corner[0]] == 0.5)
    ys = origin[1] + (np.arange(100) + 0.5) * texel
    xs = origin[0] + (np.arange(100) + 0.5) * texel
    outside = np.hypot((xs[None] - 0.0) / 0.5, (ys[:, None] - 0.2) / 0.3) > 1.0
    assert np.all(albedo[outside] == 0.5)


def test_decor_config_round_trips_and_rejects_bad_ranges() -> None:
    config = SynthConfig(
        wall_decor_per_room=(1, 3), curtain_probability=0.2, rug_probability=0.7, rugs_per_room=(1, 1), decor=False
    )
    assert SynthConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    for bad in (
        {"wall_decor_per_room": (3, 1)},
        {"rugs_per_room": (-1, 2)},
        {"rug_probability": 1.5},
        {"curtain_probability": -0.1},
    ):
        with pytest.raises(InvalidParameterError):
            SynthConfig(**bad)
