"""Synthetic room generator: determinism, exact ground truth, storage, CLI and Dataset."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Point, Polygon
from typer.testing import CliRunner

from seg2reg.data.errors import DatasetError
from seg2reg.data.synth import (
    GENERATOR_VERSION,
    SynthConfig,
    generate_sample,
    load_sample,
    load_synthetic_dir,
    rerender,
    write_sample,
)
from seg2reg.data.synth.batch import contact_sheet, parse_size
from seg2reg.data.synth.config import load_synth_config
from seg2reg.data.synth.rooms import _min_wall_gap, sample_room
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.layout_maps import FLOOR, WALL, surface_labels
from seg2reg.service.core.geometry.polygon import points_in_polygon, signed_area

H, W = 64, 128
PLAIN = SynthConfig(furniture=False, camera_effects=False, include_surface_labels=True)


def test_same_seed_same_sample_and_different_seeds_differ() -> None:
    a, b, c = generate_sample(11, H, W), generate_sample(11, H, W), generate_sample(12, H, W)
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.floor_polygon, b.floor_polygon)
    assert a.layout_height == b.layout_height and a.camera_height_m == b.camera_height_m
    assert not np.array_equal(a.image, c.image)
    assert a.extra["seed"] == 11 and a.extra["generator_version"] == GENERATOR_VERSION and a.name == "synth-11"


def test_image_shape_and_dtype_at_two_sizes() -> None:
    for height in (32, 96):
        sample = generate_sample(5, height, 2 * height)
        assert sample.image.shape == (height, 2 * height, 3) and sample.image.dtype == np.uint8
        assert sample.floor_polygon.dtype == np.float64 and sample.floor_polygon.shape[1] == 2
        assert sample.image.std() > 5  # a real picture, not a flat fill


@pytest.mark.parametrize("seed", range(8))
def test_rendered_surfaces_equal_the_layout_labels_of_the_stored_polygon(seed: int) -> None:
    sample = generate_sample(seed, H, W, PLAIN)
    expected = surface_labels(sample.floor_polygon, sample.layout_height, H, W)
    assert np.array_equal(sample.extra["surface_labels"], expected)


def test_floor_wall_label_change_is_an_image_edge() -> None:
    """The image itself follows the labels: per column, the floor–wall label change is an image edge."""
    sample = generate_sample(2, 128, 256, PLAIN)
    labels = sample.extra["surface_labels"]
    grey = cv2.cvtColor(sample.image, cv2.COLOR_RGB2GRAY).astype(np.float64)
    gradient = np.abs(np.diff(cv2.GaussianBlur(grey, (3, 3), 0), axis=0))
    boundary = (labels[:-1] == WALL) & (labels[1:] == FLOOR)
    rows_near = np.zeros_like(boundary)
    for shift in (-1, 0, 1):
        rows_near |= np.roll(boundary, shift, axis=0)
    assert gradient[rows_near].mean() > 2.0 * gradient[labels[:-1] == WALL].mean()


def test_camera_inside_polygon_which_is_simple_and_counterclockwise() -> None:
    config = SynthConfig()
    for seed in range(60):
        room = sample_room(np.random.default_rng(seed), config)
        polygon = room.polygon_m
        shape = Polygon(polygon)
        assert shape.is_valid and shape.exterior.is_simple
        assert signed_area(polygon) > 0
        assert points_in_polygon(np.zeros((1, 2)), polygon)[0]
        assert shape.exterior.distance(Point(0.0, 0.0)) >= config.camera_wall_margin_m - 1e-9


def test_polygon_and_height_are_canonical_camera_height_units() -> None:
    config = SynthConfig()
    for seed in range(20):
        room = sample_room(np.random.default_rng(np.random.SeedSequence([seed, int(GENERATOR_VERSION)])), config)
        sample = generate_sample(seed, 16, 32, SynthConfig(furniture=False, camera_effects=False))
        scale = 1.6 / room.camera_height_m
        assert sample.camera_height_m == pytest.approx(room.camera_height_m)
        assert np.allclose(sample.floor_polygon, room.polygon_m * scale)
        assert sample.layout_height == pytest.approx(room.ceiling_height_m * scale)
        assert 1.0 <= sample.camera_height_m <= 1.8
        assert 2.2 <= sample.layout_height * sample.camera_height_m / 1.6 <= 3.6


def test_corner_counts_cover_4_to_20_and_all_shape_kinds_occur() -> None:
    counts, kinds, manhattan = Counter(), Counter(), 0
    for seed in range(400):
        room = sample_room(np.random.default_rng(seed), SynthConfig())
        counts[len(room.local_polygon_m)] += 1
        kinds[room.kind] += 1
        edges = np.roll(room.local_polygon_m, -1, axis=0) - room.local_polygon_m
        manhattan += bool(np.all(np.isclose(edges, 0, atol=1e-9).any(axis=1)))
    assert min(counts) == 4 and max(counts) == 20
    assert all(c in counts for c in (4, 6, 8, 10, 12, 14, 16, 18, 20))
    assert set(kinds) == {"cuboid", "ltu", "manhattan", "non_manhattan"}
    assert 0 < manhattan < 400  # both axis-aligned and angled rooms


def test_one_box_in_five_is_a_corridor_at_least_0_9_m_wide() -> None:
    sides = []
    for seed in range(400):
        room = sample_room(np.random.default_rng(seed), SynthConfig(shape_weights=(1, 0, 0, 0)))
        extent = room.local_polygon_m.max(axis=0) - room.local_polygon_m.min(axis=0)
        sides.append(sorted(extent))
    short, long = np.array(sides).T
    narrow = short / long < 0.4  # ordinary boxes keep aspect ≥ 0.45 (less ≤ 2.5 cm of grid snapping)
    # P(narrow branch) · P(aspect < 0.4 | narrow) ≈ 0.2 · 0.85 for the larger rooms, fewer among small ones.
    assert 0.08 < narrow.mean() < 0.25
    assert short[narrow].min() >= 0.9 - 1e-9


def test_pinched_rooms_are_drawn_again() -> None:
    # Seed 201174's first draw: two walls overlap along y = 0.65 (a vertex on another wall).
    pinched = np.array(
        [
            [1.9, 1.15],
            [1.2, 1.15],
            [1.2, 0.65],
            [0.5, 0.65],
            [0.5, 1.15],
            [0.0, 1.15],
            [0.0, 0.65],
            [0.6, 0.65],
            [0.6, 0.0],
            [1.9, 0.0],
        ]
    )
    assert _min_wall_gap(pinched[::-1]) == pytest.approx(0.0)
    assert _min_wall_gap(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)) == pytest.approx(1.0)
    for seed in (2454, 201174, 213025):
        sample = generate_sample(seed, 32, 64)
        assert _min_wall_gap(sample.floor_polygon) >= 0.01
        assert Polygon(sample.floor_polygon).is_valid and points_in_polygon(np.zeros(2), sample.floor_polygon)


@pytest.mark.parametrize("seed", [1922, 300872])
def test_rooms_too_small_to_chamfer_are_generated(seed: int) -> None:
    # These seeds draw a non-Manhattan room under 0.73 m² whose chamfer range (0.3 m to
    # 0.35·√area) is empty; generator 3 used to raise there, so training stopped on them.
    sample = generate_sample(seed, 32, 64)
    assert sample.extra["room_kind"] == "non_manhattan"
    assert points_in_polygon(np.zeros(2), sample.floor_polygon)


def test_write_load_round_trip_and_rerender(tmp_path) -> None:
    config = SynthConfig(furniture=False)
    samples = [generate_sample(s, H, W, config) for s in (3, 4)]
    for sample in samples:
        write_sample(sample, tmp_path, config, image_format="png")
    loaded = list(load_synthetic_dir(tmp_path))
    assert [s.name for s in loaded] == ["synth-3", "synth-4"]
    for original, back in zip(samples, loaded):
        assert np.array_equal(original.image, back.image)
        assert np.array_equal(original.floor_polygon, back.floor_polygon)
        assert back.layout_height == original.layout_height and back.camera_height_m == original.camera_height_m
        assert back.extra["seed"] == original.extra["seed"]
    again = rerender(tmp_path / "synth-4.json")
    assert np.array_equal(again.image, samples[1].image)
    label = json.loads((tmp_path / "synth-4.json").read_text())
    label["extra"]["generator_version"] = "0"
    (tmp_path / "old.json").write_text(json.dumps(label))
    with pytest.raises(InvalidParameterError, match="generator version '0'"):
        rerender(tmp_path / "old.json")


def test_malformed_label_names_the_file(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"format": "seg2reg-synth-label/1", "image": "x.png"}))
    with pytest.raises(DatasetError, match="bad.json"):
        list(load_synthetic_dir(tmp_path))


def test_bad_sizes_and_configs_raise_clear_errors() -> None:
    assert parse_size("256x512") == (256, 512)
    for text in ("512", "512x1000", "axb", "4x8"):
        with pytest.raises(InvalidParameterError):
            parse_size(text)
    with pytest.raises(InvalidParameterError):
        generate_sample(0, 64, 100)
    with pytest.raises(InvalidParameterError):
        SynthConfig(camera_height_m=(1.0, 2.5), ceiling_height_m=(2.2, 3.6))
    with pytest.raises(InvalidParameterError, match="doors_per_room"):
        SynthConfig(doors_per_room=(3, 1))
    with pytest.raises(InvalidParameterError, match="night_probability"):
        SynthConfig(night_probability=1.5)
    with pytest.raises(InvalidParameterError, match="unknown"):
        SynthConfig.from_dict({"nonsense": 1})
    config = SynthConfig(jpeg_quality=(70, 80))
    assert SynthConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_contact_sheet_grid_shape() -> None:
    samples = [generate_sample(s, 32, 64) for s in range(5)]
    sheet = contact_sheet(samples, columns=4, tile_height=16, draw_layout=True)
    assert sheet.shape == (2 * 16, 4 * 32, 3)


def test_cli_writes_samples_with_two_workers(tmp_path) -> None:
    from seg2reg.cli.main import app

    out, sheet = tmp_path / "out", tmp_path / "sheet.png"
    result = CliRunner().invoke(
        app,
        [
            "synth",
            "--out",
            str(out),
            "--n",
            "3",
            "--size",
            "32x64",
            "--workers",
            "2",
            "--seed",
            "7",
            "--contact-sheet",
            str(sheet),
        ],
    )
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.glob("*.json")) == ["synth-7.json", "synth-8.json", "synth-9.json"]
    assert cv2.imread(str(sheet)).shape == (256, 4 * 512, 3)
    loaded = list(load_synthetic_dir(out))
    assert np.array_equal(loaded[0].floor_polygon, generate_sample(7, 32, 64).floor_polygon)
    bad = CliRunner().invoke(app, ["synth", "--out", str(out), "--n", "1", "--size", "32x60"])
    assert bad.exit_code == 2 and "H×2H" in bad.output
    text_sheet = ["--contact-sheet", str(tmp_path / "sheet.txt")]
    bad = CliRunner().invoke(
        app, ["synth", "--out", str(tmp_path / "other"), "--n", "1", "--size", "32x64", *text_sheet]
    )
    assert bad.exit_code == 2 and "name it .png or .jpg" in bad.stderr
    assert not (tmp_path / "other").exists() and not (tmp_path / "sheet.txt").exists()  # refused before rendering


def test_cli_config_file_sets_generator_fields_and_bad_files_exit_2(tmp_path) -> None:
    from seg2reg.cli.main import app

    settings = tmp_path / "rooms.yaml"
    settings.write_text("adjacent_room_probability: 1.0\nfurniture: false\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app,
        [
            "synth",
            "--out",
            str(out),
            "--n",
            "1",
            "--seed",
            "5000030",
            "--size",
            "32x64",
            "--format",
            "png",
            "--config",
            str(settings),
        ],
    )
    assert result.exit_code == 0, result.output
    stored = load_sample(out / "synth-5000030.json")
    expected = generate_sample(5000030, 32, 64, SynthConfig(adjacent_room_probability=1.0, furniture=False))
    np.testing.assert_array_equal(stored.image, expected.image)
    assert stored.extra["adjacent_rooms"] == expected.extra["adjacent_rooms"] >= 1
    for text, message in (
        ("adjacent_rooms: 1\n", "unknown keys ['adjacent_rooms']"),
        ("- 1\n", "must map"),
        ("adjacent_room_probability: 2\n", "adjacent_room_probability"),
    ):
        settings.write_text(text)
        bad = CliRunner().invoke(app, ["synth", "--out", str(tmp_path / "bad"), "--n", "1", "--config", str(settings)])
        assert bad.exit_code == 2 and "rooms.yaml" in bad.output and message in bad.output, bad.output
        assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())


def test_the_committed_generator_settings_load() -> None:
    config = load_synth_config(Path(__file__).resolve().parents[2] / "configs" / "synth-adjacent-rooms.yaml")
    assert config == SynthConfig(adjacent_room_probability=1.0)


@pytest.mark.torch
def test_torch_dataset_serves_generated_samples() -> None:
    pytest.importorskip("torch")
    from torch.utils.data import DataLoader

    from seg2reg.data.synth.dataset import SyntheticRoomDataset

    dataset = SyntheticRoomDataset(4, 32, 64, seed_offset=100)
    generate_sample(0, 32, 64)  # OpenCV's thread pool is live in the parent before the workers fork
    loader = DataLoader(dataset, batch_size=2, num_workers=2, collate_fn=list, timeout=60)
    assert [s.name for batch in loader for s in batch] == ["synth-100", "synth-101", "synth-102", "synth-103"]
    assert len(dataset) == 4
    assert np.array_equal(dataset[2].image, generate_sample(102, 32, 64).image)
    with pytest.raises(IndexError):
        dataset[4]
