"""ZInD loader on a synthetic tour written in tmp_path in ZInD's own conventions."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.data.errors import DatasetError
from seg2reg.data.zind import load_zind, zind_filter_counts
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import orient_counterclockwise, signed_area

L_ROOM = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 1.0], [0.5, 1.0], [0.5, 2.5], [-2.0, 2.5]])  # paper, CCW
VISIBLE = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 1.0], [-2.0, 1.0]])
OUTSIDE = L_ROOM + [10.0, 0.0]


def to_zind(paper_ccw: np.ndarray, camera_height: float, increasing_columns: bool) -> list:
    """Paper polygon (canonical) → ZInD vertices: x mirrored, camera-height units, ZInD vertex order."""
    zind = paper_ccw * [-1.0, 1.0] * (camera_height / 1.6)
    # Paper CCW is decreasing column; mirroring flips the handedness but not the column order.
    return (zind[::-1] if increasing_columns else zind).tolist()


def pano(
    polygon: np.ndarray,
    *,
    primary: bool,
    inside: bool,
    image: str,
    visible: np.ndarray | None = None,
    camera_height: float = 1.0,
    flat: bool = True,
) -> dict:
    annotation = {
        "is_primary": primary,
        "is_inside": inside,
        "is_ceiling_flat": flat,
        "camera_height": camera_height,
        "ceiling_height": 1.75 * camera_height,
        "image_path": image,
        "floor_plan_transformation": {"translation": [0.0, 0.0], "rotation": 0.0, "scale": 0.5},
        "layout_raw": {"vertices": to_zind(polygon, camera_height, True)},
        "layout_complete": {"vertices": to_zind(polygon, camera_height, False), "internal": []},
    }
    if visible is not None:
        annotation["layout_visible"] = {"vertices": to_zind(visible, camera_height, False)}
    return annotation


def tour_annotation() -> dict:
    return {
        "scale_meters_per_coordinate": {"floor_01": 3.0},
        "merger": {
            "floor_01": {
                "complete_room_01": {
                    "partial_room_01": {
                        "pano_1": pano(L_ROOM, primary=True, inside=True, image="panos/p1.jpg", visible=VISIBLE),
                        "pano_2": pano(L_ROOM, primary=False, inside=True, image="panos/p2.jpg", camera_height=1.25),
                    }
                },
                "complete_room_02": {
                    "partial_room_02": {
                        "pano_3": pano(OUTSIDE, primary=True, inside=False, image="panos/p3.jpg", flat=False),
                    }
                },
            }
        },
    }


def write_tour(folder: Path, annotation: dict, image_shape: tuple[int, int] = (32, 64)) -> Path:
    (folder / "panos").mkdir(parents=True, exist_ok=True)
    for name in ("p1", "p2", "p3"):
        cv2.imwrite(str(folder / "panos" / f"{name}.jpg"), np.full((*image_shape, 3), 128, np.uint8))
    (folder / "zind_data.json").write_text(json.dumps(annotation))
    return folder


@pytest.fixture()
def dataset(tmp_path: Path) -> Path:
    write_tour(tmp_path / "0007", tour_annotation())
    write_tour(tmp_path / "0012", tour_annotation())
    (tmp_path / "zind_partition.json").write_text(json.dumps({"train": ["0007"], "val": ["0012"], "test": []}))
    return tmp_path


def assert_same_polygon(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    assert actual.shape == expected.shape
    start = int(np.argmin(np.linalg.norm(actual - expected[0], axis=1)))
    np.testing.assert_allclose(np.roll(actual, -start, axis=0), expected, atol=atol)


def test_zind_column_angle_is_the_paper_azimuth_of_the_mirrored_point() -> None:
    """The README's pixel mapping θ = atan2(−x, y), col = (θ+π)/2π·W, against the paper's."""
    zind_xy = np.array([0.7, -1.9])
    theta = math.atan2(-zind_xy[0], zind_xy[1])
    paper_col = equirect.u_to_col(equirect.xy_to_u(zind_xy * [-1.0, 1.0]), 1024)
    assert (theta + math.pi) / (2 * math.pi) * 1024 == pytest.approx(paper_col + 0.5)


@pytest.mark.parametrize("layout", ["raw", "complete"])
def test_polygons_units_and_metres(dataset: Path, layout: str) -> None:
    samples = load_zind(dataset / "0007", layout=layout, primary_only=False)
    assert samples.names == ["floor_01/partial_room_01/pano_1", "floor_01/partial_room_01/pano_2"]
    first, second = samples
    for sample in (first, second):
        assert signed_area(sample.floor_polygon) > 0
        assert_same_polygon(sample.floor_polygon, L_ROOM, atol=1e-12)
        assert sample.layout_height == pytest.approx(1.75 * 1.6)
    assert_same_polygon(first.visible_polygon, orient_counterclockwise(VISIBLE), atol=1e-12)
    assert second.visible_polygon is None
    assert first.camera_height_m == pytest.approx(0.5 * 3.0)
    assert second.camera_height_m == pytest.approx(1.25 * 0.5 * 3.0)
    assert first.extra["is_primary"] and not second.extra["is_primary"] and first.extra["layout"] == layout
    assert first.image.shape == (32, 64, 3)


def test_visible_layout_and_filters(dataset: Path) -> None:
    (visible,) = load_zind(dataset / "0007", layout="visible")
    assert_same_polygon(visible.floor_polygon, VISIBLE, atol=1e-12)
    counts = zind_filter_counts(dataset / "0007")
    assert counts[("raw", True, True)] == 1
    assert counts[("raw", False, True)] == 2
    assert counts[("raw", True, False)] == 2
    assert counts[("raw", False, False)] == 3
    assert counts[("visible", False, False)] == 1
    assert len(load_zind(dataset / "0007", primary_only=False, inside_only=False, flat_ceiling_only=True)) == 2


def test_dataset_folder_partition_and_names(dataset: Path) -> None:
    everything = load_zind(dataset, primary_only=False)
    assert everything.names[0] == "0007/floor_01/partial_room_01/pano_1" and len(everything) == 4
    train = load_zind(dataset, partition="train", image_height=16)
    assert train.names == ["0007/floor_01/partial_room_01/pano_1"]
    assert train[0].image.shape == (16, 32, 3) and train[0].extra["home_id"] == "0007"
    assert load_zind(dataset, partition="val").names == ["0012/floor_01/partial_room_01/pano_1"]
    assert len(load_zind(dataset, partition="test")) == 0
    assert len(load_zind(dataset / "0007", partition="train")) == 1  # split file found one folder up
    with pytest.raises(DatasetError, match="home 'nine' .* is in none of"):
        load_zind(dataset / "0007", partition="train", home_id="nine")


def malformed(annotation: dict, case: str) -> dict:
    broken = copy.deepcopy(annotation)
    first = broken["merger"]["floor_01"]["complete_room_01"]["partial_room_01"]["pano_1"]
    if case == "missing-key":
        del first["ceiling_height"]
    elif case == "nan":
        first["layout_raw"]["vertices"][2][0] = float("nan")
    elif case == "two-vertices":
        first["layout_raw"]["vertices"] = first["layout_raw"]["vertices"][:2]
    elif case == "self-intersection":
        v = first["layout_raw"]["vertices"]
        v[0], v[1] = v[1], v[0]
    elif case == "camera-outside":
        first["layout_raw"]["vertices"] = to_zind(OUTSIDE, 1.0, True)
    return broken


@pytest.mark.parametrize(
    ("case", "problem"),
    [
        ("missing-key", "pano_1: missing key 'ceiling_height'"),
        ("nan", "layout_raw: vertices contain NaN"),
        ("two-vertices", "has 2 vertices, needs at least 3"),
        ("self-intersection", "not simple"),
        ("camera-outside", "camera .* outside the polygon"),
    ],
)
def test_malformed_annotation_names_file_and_problem(tmp_path: Path, case: str, problem: str) -> None:
    tour = write_tour(tmp_path, malformed(tour_annotation(), case))
    with pytest.raises(DatasetError, match=problem) as caught:
        load_zind(tour)
    assert caught.value.path == tour / "zind_data.json"


def test_camera_outside_is_allowed_when_inside_is_not_required(tmp_path: Path) -> None:
    tour = write_tour(tmp_path, malformed(tour_annotation(), "camera-outside"))
    assert len(load_zind(tour, inside_only=False)) == 2


def test_bad_images_and_json(tmp_path: Path) -> None:
    tour = write_tour(tmp_path, tour_annotation(), image_shape=(32, 48))
    with pytest.raises(DatasetError, match="48x32, an equirectangular panorama must be 2:1"):
        load_zind(tour)
    (tour / "panos" / "p1.jpg").unlink()
    with pytest.raises(DatasetError, match="image file not found") as caught:
        load_zind(tour)
    assert caught.value.path == tour / "panos" / "p1.jpg"
    (tour / "zind_data.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not readable JSON"):
        load_zind(tour)
    with pytest.raises(DatasetError, match="no zind_data.json"):
        load_zind(tmp_path / "panos")
