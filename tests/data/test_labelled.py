"""The labelled-folder loader: seg2reg layout JSON, edited JSON and label_cor; validation; grouped splits."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from seg2reg.data.errors import DatasetError
from seg2reg.data.horizonnet_folders import write_label_cor
from seg2reg.data.labelled import holdout_groups, load_labelled_dir, room_group
from seg2reg.data.painted import PaintedRooms
from seg2reg.data.registry import build_dataset
from seg2reg.service.core.geometry.rectify import gravity_to_rotation, tilt_to_rotation

CAMERA_M = 1.2


def _layout_json(polygon_canonical: np.ndarray, height_canonical: float, **extra) -> dict:
    scale = CAMERA_M / 1.6
    return {
        "schema_version": "1",
        "units": "m",
        "floor_polygon": (polygon_canonical * scale).tolist(),
        "layout_height": height_canonical * scale,
        "camera_height": CAMERA_M,
        **extra,
    }


@pytest.fixture()
def painted(tmp_path: Path) -> tuple[Path, PaintedRooms]:
    """Four painted rooms as a labelled folder: two in subfolder ``home_a``, two at the top."""
    rooms = PaintedRooms(4, seed=3, height=64)
    for index, sample in enumerate(rooms):
        folder = tmp_path / ("home_a" if index < 2 else "")
        folder.mkdir(exist_ok=True)
        cv2.imwrite(str(folder / f"room{index}.png"), sample.image[..., ::-1])
        document = _layout_json(sample.floor_polygon, sample.layout_height, source="predicted")
        (folder / f"room{index}.json").write_text(json.dumps(document))
    return tmp_path, rooms


def test_layout_json_becomes_canonical_units(painted) -> None:
    root, rooms = painted
    samples = load_labelled_dir(root)
    assert sorted(s.name for s in samples) == [f"room{i}" for i in range(4)]
    by_name = {s.name: s for s in samples}
    for index, room in enumerate(rooms):
        loaded = by_name[f"room{index}"]
        np.testing.assert_allclose(loaded.floor_polygon, room.floor_polygon, atol=1e-12)
        assert loaded.layout_height == pytest.approx(room.layout_height)
        assert loaded.camera_height_m == CAMERA_M
        assert loaded.image.shape == (64, 128, 3)


def test_an_overlay_drawn_beside_a_panorama_is_not_a_panorama(painted) -> None:
    root, rooms = painted
    shutil.copy(root / "room2.png", root / "room2.overlay.png")  # `seg2reg predict --overlay` into the folder
    assert sorted(sample.name for sample in load_labelled_dir(root)) == [f"room{index}" for index in range(len(rooms))]


def test_edited_label_wins_over_prediction(painted) -> None:
    root, rooms = painted
    moved = rooms[2].floor_polygon * 0.5
    document = _layout_json(moved, rooms[2].layout_height, source="edited")
    (root / "room2.edited.json").write_text(json.dumps(document))
    sample = {s.name: s for s in load_labelled_dir(root)}["room2"]
    np.testing.assert_allclose(sample.floor_polygon, moved, atol=1e-12)
    assert sample.extra["source"] == "edited"


def test_label_cor_beside_the_image(tmp_path: Path) -> None:
    room = PaintedRooms(1, seed=5, height=64)[0]
    cv2.imwrite(str(tmp_path / "pano.png"), room.image[..., ::-1])
    write_label_cor(room, tmp_path / "pano.txt", 128, 64)
    sample = load_labelled_dir(tmp_path)[0]
    # label_cor stores pixels, and starts at another corner: the same room to within a pixel's footprint.
    loaded, true = shapely.Polygon(sample.floor_polygon), shapely.Polygon(room.floor_polygon)
    assert loaded.intersection(true).area / loaded.union(true).area > 0.99
    assert sample.extra["source"] == "horizonnet"


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda d: d.update(floor_polygon=[[-1, -1], [1, 1], [1, -1], [-1, 1]]), "not simple"),
        (lambda d: d.update(floor_polygon=d["floor_polygon"][::-1]), "clockwise"),
        (lambda d: d.update(layout_height=0.5), "below the camera"),
        (lambda d: d.pop("camera_height"), "camera_height"),
        (lambda d: d.update(layout_height=1e300), "is over 50 m"),
        (lambda d: d.update(camera_height=0.05, layout_height=3.0), "outside 0.2–10.0 m"),
    ],
)
def test_bad_label_names_the_file_and_reason(painted, damage, reason) -> None:
    root, _ = painted
    path = root / "room3.json"
    document = json.loads(path.read_text())
    damage(document)
    path.write_text(json.dumps(document))
    with pytest.raises(DatasetError, match=reason) as raised:
        load_labelled_dir(root)
    assert raised.value.path == path


def test_a_label_nested_too_deeply_names_the_file(painted) -> None:
    root, _ = painted
    path = root / "room3.json"
    path.write_text("[" * 50_000 + "]" * 50_000)
    with pytest.raises(DatasetError, match="nested too deeply") as raised:
        load_labelled_dir(root)
    assert raised.value.path == path


def test_missing_image_and_wrong_aspect(painted) -> None:
    root, _ = painted
    (root / "room3.png").unlink()
    with pytest.raises(DatasetError, match="without its panorama") as raised:
        load_labelled_dir(root)
    assert raised.value.path == root / "room3.json"
    (root / "room3.json").unlink()
    cv2.imwrite(str(root / "room2.png"), np.zeros((64, 100, 3), np.uint8))
    with pytest.raises(DatasetError, match="2:1"):
        load_labelled_dir(root)


def test_grouped_split_keeps_a_subfolder_together(painted) -> None:
    root, _ = painted
    groups = {p.stem: room_group(p, root) for p in root.rglob("*.png")}
    assert groups == {"room0": "home_a", "room1": "home_a", "room2": "room2", "room3": "room3"}
    for seed in range(6):
        options = {"root": str(root), "holdout_fraction": 0.34, "split_seed": seed}
        train = {s.name for s in build_dataset("labelled", {**options, "split": "train"})}
        held = {s.name for s in build_dataset("labelled", {**options, "split": "holdout"})}
        assert train | held == {f"room{i}" for i in range(4)} and not train & held
        assert len({groups[name] for name in held}) == 2  # ⌈0.34 · 3⌉ groups
        assert {"room0", "room1"} <= train or {"room0", "room1"} <= held


def test_alignment_rotation_rebuilds_the_levelling_rotation() -> None:
    gravity = np.array([0.08, -0.15, 0.0])
    gravity[2] = np.sqrt(1 - gravity[0] ** 2 - gravity[1] ** 2)
    pitch, roll = np.degrees(np.arcsin(-gravity[1])), np.degrees(np.arcsin(-gravity[0]))
    np.testing.assert_allclose(tilt_to_rotation(pitch, roll), gravity_to_rotation(gravity), atol=1e-12)


def test_the_held_out_share_is_the_exact_ceiling_of_its_fraction() -> None:
    """⌈0.28 · 25⌉ = 7 and ⌈0.14 · 50⌉ = 7 (both products are 7.000000000000001 in floating point,
    which held out 8); ⌈0.3 · 25⌉ = 8; at least one group."""
    for fraction, count, expected in ((0.28, 25, 7), (0.14, 50, 7), (0.3, 25, 8), (0.01, 10, 1), (0.0, 10, 0)):
        groups = [f"room{i:02d}" for i in range(count)]
        assert len(holdout_groups(groups, fraction, seed=3)) == expected
