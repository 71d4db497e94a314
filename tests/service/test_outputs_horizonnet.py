"""HorizonNet interchange: ``label_cor`` and inference JSON written from a ``Layout`` read back exactly."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.data.horizonnet_folders import corners_to_layout, load_horizonnet_dir, read_label_cor
from seg2reg.data.registry import build_dataset
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.horizonnet_json import (
    HORIZONNET_CEILING_Z,
    inference_document,
    inference_json,
    label_cor_text,
    layout_corners,
)

# A non-convex room in metres whose corner (1.5, 1.0) hides the one at (3.0, 2.5) from the camera.
HIDDEN_CORNER_ROOM = np.array([[-1.5, -1.2], [1.5, -1.2], [1.5, 1.0], [3.0, 2.5], [-1.5, 2.5]])
PENTAGON = np.array([[-1.4, -1.1], [2.6, -1.1], [2.9, 1.0], [0.4, 2.3], [-1.4, 1.6]])


def make_layout(polygon: np.ndarray, layout_height: float = 2.7, camera_height: float = 1.5) -> Layout:
    polygon = orient_counterclockwise(np.asarray(polygon, dtype=np.float64))
    return Layout(polygon, layout_height, camera_height, polygon, polygon, np.zeros((0, 2)), "ceiling", 1.0)


def same_cycle(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    """``actual`` equals ``expected`` (both counter-clockwise) up to the starting vertex."""
    start = int(np.argmin(np.hypot(*(expected - actual[0]).T)))
    np.testing.assert_allclose(np.roll(expected, -start, axis=0), actual, atol=atol)


@pytest.mark.parametrize("polygon", [PENTAGON, HIDDEN_CORNER_ROOM], ids=["pentagon", "hidden-corner"])
@pytest.mark.parametrize("estimator", ["mean", "least_squares"])
def test_label_cor_round_trips_through_the_reader(tmp_path: Path, polygon: np.ndarray, estimator: str) -> None:
    layout = make_layout(polygon)
    path = tmp_path / "room.txt"
    path.write_text(label_cor_text(layout, 1024, 512))
    label = read_label_cor(path, 1024, 512)
    canonical, height = corners_to_layout(label, 1024, 512, estimator)
    scale = layout.camera_height / 1.6
    same_cycle(orient_counterclockwise(canonical * scale), layout.floor_polygon, atol=2e-3)
    assert height * scale == pytest.approx(layout.layout_height, abs=2e-3)
    # HorizonNet order: clockwise seen from above, i.e. the polygon order, first the smallest column.
    assert label.floor[0, 0] == label.floor[:, 0].min()
    assert len(path.read_text().splitlines()) == 2 * len(polygon)


def test_inference_json_is_horizonnets_document() -> None:
    layout = make_layout(PENTAGON, layout_height=2.9, camera_height=1.6)
    document = json.loads(inference_json(layout, 1024, 512))
    assert document == inference_document(layout, 1024, 512)
    assert set(document) == {"z0", "z1", "uv"}
    assert document["z0"] == HORIZONNET_CEILING_Z == 50.0
    assert document["z1"] == pytest.approx(-50.0 * 1.6 / (2.9 - 1.6))
    uv = np.array(document["uv"])
    assert uv.shape == (10, 2) and np.all((uv >= 0) & (uv <= 1))
    ceiling, floor = uv[0::2], uv[1::2]
    np.testing.assert_array_equal(ceiling[:, 0], floor[:, 0])
    assert np.all(ceiling[:, 1] < 0.5) and np.all(floor[:, 1] > 0.5)
    assert np.all(np.diff(ceiling[:, 0]) > 0)  # every corner visible: ascending column

    # HorizonNet's own reading (post_proc.np_refine_by_fix_z): latitude up, ceiling on z0, floor on z1.
    def latitude(v: np.ndarray) -> np.ndarray:
        return -((v * 512 + 0.5) / 512 - 0.5) * np.pi

    distance = document["z0"] / np.tan(latitude(ceiling[:, 1]))
    np.testing.assert_allclose(distance * np.tan(latitude(floor[:, 1])), document["z1"], rtol=1e-9)
    # Metres from the camera height: the corners' horizontal distances are distance · 1.6 / |z1|.
    in_column_order = PENTAGON[np.argsort(np.arctan2(PENTAGON[:, 0], PENTAGON[:, 1]))]
    np.testing.assert_allclose(distance * 1.6 / abs(document["z1"]), np.hypot(*in_column_order.T), rtol=1e-9)
    corners = layout_corners(layout, 1024, 512)
    np.testing.assert_allclose(ceiling * [1024, 512], corners.ceiling)


def test_a_ceiling_below_the_camera_has_no_horizonnet_json() -> None:
    with pytest.raises(InvalidParameterError, match="above the camera"):
        inference_document(make_layout(PENTAGON, layout_height=1.5, camera_height=1.5), 1024, 512)


def test_inference_json_uv_read_as_pixels_gives_the_layout() -> None:
    layout = make_layout(HIDDEN_CORNER_ROOM)
    uv = np.array(inference_document(layout, 2048, 1024)["uv"]) * [2048, 1024]
    label = type(layout_corners(layout, 2048, 1024))(ceiling=uv[0::2], floor=uv[1::2])
    canonical, height = corners_to_layout(label, 2048, 1024)
    same_cycle(orient_counterclockwise(canonical) * 1.5 / 1.6, layout.floor_polygon, atol=1e-9)
    assert height * 1.5 / 1.6 == pytest.approx(2.7)


def test_a_folder_of_written_files_is_a_horizonnet_dataset(tmp_path: Path) -> None:
    layouts = {"hall": make_layout(HIDDEN_CORNER_ROOM), "study": make_layout(PENTAGON, 2.9, 1.6)}
    for stem, layout in layouts.items():
        (tmp_path / "img").mkdir(exist_ok=True)
        (tmp_path / "label_cor").mkdir(exist_ok=True)
        cv2.imwrite(str(tmp_path / "img" / f"{stem}.png"), np.full((64, 128, 3), 90, np.uint8))
        (tmp_path / "label_cor" / f"{stem}.txt").write_text(label_cor_text(layout, 128, 64))
    for samples in (load_horizonnet_dir(tmp_path), build_dataset("horizonnet", {"root": str(tmp_path)})):
        assert [sample.name for sample in samples] == ["hall", "study"]
        for sample, layout in zip(samples, layouts.values()):
            scale = layout.camera_height / 1.6
            same_cycle(sample.floor_polygon * scale, layout.floor_polygon, atol=0.02)
            assert sample.layout_height * scale == pytest.approx(layout.layout_height, abs=0.02)
