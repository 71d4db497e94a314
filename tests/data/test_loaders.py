"""Round trips and malformed-label errors of the dataset loaders, on fixtures made in tmp_path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.data.errors import DatasetError
from seg2reg.data.horizonnet_folders import (
    CornerLabel,
    corners_to_layout,
    layout_to_corners,
    load_horizonnet_dir,
    read_label_cor,
    write_label_cor,
)
from seg2reg.data.images import image_size, read_rgb
from seg2reg.data.panoannotator import load_panoannotator_dir, read_panoannotator_json, write_panoannotator_json
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.geometry.layout_maps import surface_labels
from seg2reg.service.core.geometry.polygon import orient_counterclockwise, signed_area

H, W = 64, 128
L_ROOM = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 1.0], [0.5, 1.0], [0.5, 2.5], [-2.0, 2.5]])
# Seen from the origin, the reflex corner (1, 1) hides the corner (3, 1): columns go back and forth.
OCCLUDED_ROOM = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]])
SURFACE_COLOURS = np.array([[230, 230, 230], [150, 110, 70], [40, 40, 40]], dtype=np.uint8)


def label_image(polygon: np.ndarray, layout_height: float, height: int = H) -> np.ndarray:
    """(H, 2H, 3) uint8 panorama painted by surface: light ceiling, brown walls, dark floor."""
    return SURFACE_COLOURS[surface_labels(polygon, layout_height, height, 2 * height)]


def make_sample(polygon: np.ndarray, layout_height: float, camera_height_m: float | None = None) -> LayoutSample:
    return LayoutSample(
        image=label_image(polygon, layout_height),
        floor_polygon=polygon,
        layout_height=layout_height,
        camera_height_m=camera_height_m,
        name="room",
    )


def assert_same_polygon(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    """Same vertices in the same cyclic order (any starting vertex)."""
    assert actual.shape == expected.shape
    start = int(np.argmin(np.linalg.norm(actual - expected[0], axis=1)))
    np.testing.assert_allclose(np.roll(actual, -start, axis=0), expected, atol=atol)


# --- HorizonNet label_cor -------------------------------------------------------------------


def write_horizonnet_dir(root: Path, samples: dict[str, LayoutSample]) -> None:
    (root / "img").mkdir(parents=True)
    (root / "label_cor").mkdir()
    for stem, sample in samples.items():
        cv2.imwrite(str(root / "img" / f"{stem}.png"), sample.image[..., ::-1])
        write_label_cor(sample, root / "label_cor" / f"{stem}.txt", W, H)


@pytest.mark.parametrize("polygon", [L_ROOM, OCCLUDED_ROOM], ids=["L", "occluded"])
def test_horizonnet_round_trip(tmp_path: Path, polygon: np.ndarray) -> None:
    original = make_sample(polygon, 2.8)
    write_horizonnet_dir(tmp_path, {"b_room": original, "a_room": make_sample(L_ROOM * 0.5, 2.4)})
    samples = load_horizonnet_dir(tmp_path)
    assert samples.names == ["a_room", "b_room"]
    loaded = samples[1]
    assert signed_area(loaded.floor_polygon) > 0
    assert_same_polygon(loaded.floor_polygon, orient_counterclockwise(polygon), atol=2e-3)
    assert loaded.layout_height == pytest.approx(2.8, abs=2e-3)
    assert loaded.camera_height_m is None
    np.testing.assert_array_equal(loaded.image, original.image)
    assert load_horizonnet_dir(tmp_path, image_height=32)[0].image.shape == (32, 64, 3)


def test_label_cor_pixels_by_hand(tmp_path: Path) -> None:
    square = np.array([[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]])
    path = tmp_path / "square.txt"
    write_label_cor(make_sample(square, 2.6), path, 256, 128)
    lines = np.loadtxt(path)
    # Increasing columns from the smallest: corner (−2, −2) at u = −3π/4 comes first.
    np.testing.assert_allclose(lines[::2, 0], [(k / 8 + 0.5) * 256 - 0.5 for k in (-3, -1, 1, 3)], atol=1e-4)
    r = 2.0 * math.sqrt(2.0)
    floor_row = (math.atan2(1.6, r) / math.pi + 0.5) * 128 - 0.5
    ceiling_row = (math.atan2(-1.0, r) / math.pi + 0.5) * 128 - 0.5
    np.testing.assert_allclose(lines[1::2, 1], floor_row, atol=1e-4)
    np.testing.assert_allclose(lines[0::2, 1], ceiling_row, atol=1e-4)


def test_height_estimators_agree_on_exact_corners_and_differ_on_noisy_ones() -> None:
    corners = layout_to_corners(L_ROOM, 2.9, 1024, 512)
    for estimator in ("mean", "least_squares"):
        polygon, height = corners_to_layout(corners, 1024, 512, estimator)
        assert height == pytest.approx(2.9, abs=1e-9)
    assert_same_polygon(orient_counterclockwise(polygon), L_ROOM, atol=1e-9)
    raised_ceiling = corners.ceiling.copy()
    raised_ceiling[0, 1] -= 3.0  # one ceiling corner 3 px too high: the room looks taller
    noisy = CornerLabel(ceiling=raised_ceiling, floor=corners.floor)
    mean_h = corners_to_layout(noisy, 1024, 512, "mean")[1]
    lsq_h = corners_to_layout(noisy, 1024, 512, "least_squares")[1]
    assert mean_h > 2.9 and lsq_h > 2.9 and mean_h != pytest.approx(lsq_h, abs=1e-6)


GOOD_LINES = "10 20\n10 44\n50 20\n50 44\n90 20\n90 44\n"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("10 20\n10 44\n50 20\n50 44\n90 20\n", "odd number of corner lines"),
        ("10 20\n10 44\n50 20\n50 44\n", "at least 3"),
        ("10 20\n10 nan\n50 20\n50 44\n90 20\n90 44\n", "NaN"),
        ("10 20\n10 44\n50 20\n50 44\n90 20\n90\n", "expected 'x y'"),
        ("10 20\n10 44\n50 20\n58 44\n90 20\n90 44\n", "corner pair 2"),
        ("10 40\n10 44\n50 20\n50 44\n90 20\n90 44\n", "horizon"),
        ("10 20\n10 44\n90 20\n90 44\n50 20\n50 44\n80 20\n80 44\n", "not simple"),
        ("10 20\n10 44\n20 20\n20 44\n30 20\n30 44\n", "outside the polygon"),
        ("10 20\n10 44\n50 20\n50 44\n190 20\n190 44\n", "corner outside the 128x64 image"),
    ],
    ids=[
        "odd",
        "two-pairs",
        "nan",
        "one-value",
        "pair-x",
        "ceiling-below-horizon",
        "self-intersection",
        "camera-outside",
        "off-image",
    ],
)
def test_malformed_label_cor_names_file_and_problem(tmp_path: Path, text: str, problem: str) -> None:
    write_horizonnet_dir(tmp_path, {"room": make_sample(L_ROOM, 2.8)})
    label = tmp_path / "label_cor" / "room.txt"
    label.write_text(text)
    with pytest.raises(DatasetError, match=problem) as caught:
        load_horizonnet_dir(tmp_path)
    assert caught.value.path == label and str(label) in str(caught.value)


def test_good_lines_fixture_is_accepted(tmp_path: Path) -> None:
    """The malformed cases above differ from this valid label in one respect each."""
    write_horizonnet_dir(tmp_path, {"room": make_sample(L_ROOM, 2.8)})
    (tmp_path / "label_cor" / "room.txt").write_text(GOOD_LINES)
    label = read_label_cor(tmp_path / "label_cor" / "room.txt", W, H)
    np.testing.assert_array_equal(label.floor, [[10, 44], [50, 44], [90, 44]])
    assert len(load_horizonnet_dir(tmp_path)) == 1


def test_horizonnet_missing_label_and_non_panorama_image(tmp_path: Path) -> None:
    write_horizonnet_dir(tmp_path, {"room": make_sample(L_ROOM, 2.8)})
    (tmp_path / "label_cor" / "room.txt").unlink()
    with pytest.raises(DatasetError, match="label for room.png not found"):
        load_horizonnet_dir(tmp_path)
    write_label_cor(make_sample(L_ROOM, 2.8), tmp_path / "label_cor" / "room.txt", W, H)
    cv2.imwrite(str(tmp_path / "img" / "room.png"), np.zeros((64, 100, 3), np.uint8))
    with pytest.raises(DatasetError, match="must be 2:1") as caught:
        load_horizonnet_dir(tmp_path)
    assert caught.value.path.name == "room.png"


# --- MatterportLayout / PanoAnnotator JSON ---------------------------------------------------


def write_panoannotator_dir(root: Path, sample: LayoutSample, stem: str = "room") -> Path:
    (root / "image").mkdir(parents=True, exist_ok=True)
    (root / "label").mkdir(exist_ok=True)
    cv2.imwrite(str(root / "image" / f"{stem}.png"), sample.image[..., ::-1])
    label = root / "label" / f"{stem}_label.json"
    write_panoannotator_json(sample, label)
    return label


@pytest.mark.parametrize("camera_height_m", [None, 1.45])
@pytest.mark.parametrize("polygon", [L_ROOM, OCCLUDED_ROOM], ids=["L", "occluded"])
def test_panoannotator_round_trip(tmp_path: Path, polygon: np.ndarray, camera_height_m: float | None) -> None:
    original = make_sample(polygon, 2.7, camera_height_m)
    write_panoannotator_dir(tmp_path, original)
    (loaded,) = load_panoannotator_dir(tmp_path)
    assert loaded.name == "room" and loaded.camera_height_m == camera_height_m
    assert signed_area(loaded.floor_polygon) > 0
    assert_same_polygon(loaded.floor_polygon, orient_counterclockwise(polygon), atol=1e-9)
    assert loaded.layout_height == pytest.approx(2.7, abs=1e-9)
    np.testing.assert_array_equal(loaded.image, original.image)


SQUARE_XZ = [(1.0, -3.0), (1.0, 1.0), (-2.0, 1.0), (-2.0, -3.0)]


def minimal_label(points_xz: list[tuple[float, float]], **heights: float) -> dict:
    return {
        **heights,
        "layoutPoints": {"points": [{"xyz": [x, 0.0, z]} for x, z in points_xz]},
        "layoutWalls": {"walls": [{"pointsIdx": [i, (i + 1) % len(points_xz)]} for i in range(len(points_xz))]},
    }


def test_panoannotator_frame_and_units_by_hand(tmp_path: Path) -> None:
    # xyz (x, 0, z) with y down is the paper point (x, −z); a 2 m camera scales by 1.6 / 2.
    path = tmp_path / "label.json"
    path.write_text(json.dumps(minimal_label(SQUARE_XZ, cameraHeight=2.0, cameraCeilingHeight=1.0)))
    polygon, layout_height, camera_height_m = read_panoannotator_json(path)
    expected = np.array([[1.0, 3.0], [-2.0, 3.0], [-2.0, -1.0], [1.0, -1.0]]) * 0.8  # CCW
    assert_same_polygon(polygon, expected, atol=1e-12)
    assert layout_height == pytest.approx(3.0 * 0.8) and camera_height_m == 2.0
    path.write_text(json.dumps(minimal_label(SQUARE_XZ, cameraHeight=1.6, layoutHeight=2.9)))
    assert read_panoannotator_json(path)[1:] == (pytest.approx(2.9), None)


@pytest.mark.parametrize(
    ("label", "problem"),
    [
        (minimal_label(SQUARE_XZ, layoutHeight=2.8), "missing key 'cameraHeight'"),
        (minimal_label(SQUARE_XZ, cameraHeight=1.6), "missing key 'layoutHeight'"),
        ({"cameraHeight": 1.6, "layoutHeight": 2.8, "layoutPoints": {"points": []}}, "missing key 'layoutWalls'"),
        (minimal_label(SQUARE_XZ, cameraHeight=1.6, layoutHeight=1.2), "not above cameraHeight"),
        (minimal_label(SQUARE_XZ, cameraHeight=float("nan"), layoutHeight=2.8), "finite number"),
        (minimal_label([(1.0, float("nan"))] + SQUARE_XZ[1:], cameraHeight=1.6, layoutHeight=2.8), "NaN"),
        (minimal_label(SQUARE_XZ[:2], cameraHeight=1.6, layoutHeight=2.8), "at least 3 walls"),
        (minimal_label([SQUARE_XZ[i] for i in (0, 2, 1, 3)], cameraHeight=1.6, layoutHeight=2.8), "not simple"),
        (minimal_label([(x + 5.0, z) for x, z in SQUARE_XZ], cameraHeight=1.6, layoutHeight=2.8), "outside"),
    ],
    ids=[
        "no-camera",
        "no-height",
        "no-walls",
        "low-ceiling",
        "nan-camera",
        "nan-xyz",
        "two-walls",
        "self-intersection",
        "camera-outside",
    ],
)
def test_malformed_panoannotator_names_file_and_problem(tmp_path: Path, label: dict, problem: str) -> None:
    path = tmp_path / "label.json"
    path.write_text(json.dumps(label))
    with pytest.raises(DatasetError, match=problem) as caught:
        read_panoannotator_json(path)
    assert caught.value.path == path and str(path) in str(caught.value)


def test_panoannotator_broken_wall_chain(tmp_path: Path) -> None:
    label = minimal_label(SQUARE_XZ, cameraHeight=1.6, layoutHeight=2.8)
    label["layoutWalls"]["walls"][2]["pointsIdx"] = [3, 0]
    path = tmp_path / "label.json"
    path.write_text(json.dumps(label))
    with pytest.raises(DatasetError, match=r"walls\[2\] starts at point 3"):
        read_panoannotator_json(path)


# --- image headers and decoding ------------------------------------------------------------


@pytest.mark.parametrize(
    ("suffix", "params"),
    [(".png", []), (".jpg", []), (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]), (".bmp", [])],
    ids=["png", "jpeg", "progressive-jpeg", "bmp-decoded"],
)
def test_image_size_from_header(tmp_path: Path, suffix: str, params: list) -> None:
    path = tmp_path / f"pano{suffix}"
    cv2.imwrite(str(path), np.zeros((48, 80, 3), np.uint8), params)
    assert image_size(path) == (48, 80)


def test_read_rgb_downscales_and_keeps_channel_order(tmp_path: Path) -> None:
    path = tmp_path / "pano.png"
    image = np.zeros((64, 128, 3), np.uint8)
    image[..., 0] = 200  # red in RGB
    cv2.imwrite(str(path), image[..., ::-1])
    np.testing.assert_array_equal(read_rgb(path), image)
    small = read_rgb(path, 16)
    assert small.shape == (16, 32, 3) and np.all(small[..., 0] == 200) and not small[..., 2].any()
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8 not really")
    with pytest.raises(DatasetError, match="not a readable image"):
        image_size(tmp_path / "broken.jpg")
