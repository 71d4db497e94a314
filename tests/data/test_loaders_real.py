"""Loaders on the real ground truth in ../shared/data (skipped when absent; never copied here).

* ZInD sample tour: counts per filter (documented in its README), polygons against the
  independent conversion ``derived/gt_layouts.json`` and the HorizonNet ``label_cor``
  files derived from it, and drawn floor boundaries lying on image edges.
* MatterportLayout demo example: its JSON corners' own ``coords`` and the image edges.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.data.horizonnet_folders import corners_to_layout, read_label_cor
from seg2reg.data.panoannotator import load_panoannotator_file
from seg2reg.data.sample import LayoutSample
from seg2reg.data.zind import load_zind, zind_filter_counts
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import boundary_rows
from seg2reg.service.core.geometry.polygon import orient_counterclockwise, signed_area

MP3D_STEM = "mp3d_1LXtFkjw3qL_4b77e304d83943999198c3cd4457512c"
PRIMARY_INSIDE = [
    "pano_15",
    "pano_29",
    "pano_26",
    "pano_12",
    "pano_8",
    "pano_17",
    "pano_5",
    "pano_18",
    "pano_31",
    "pano_25",
    "pano_21",
    "pano_34",
    "pano_28",
]
EDGE_SHIFT_ROWS = 8


@pytest.fixture(scope="module")
def zind_dir(shared_data_dir: Path) -> Path:
    return shared_data_dir / "zind_sample"


@pytest.fixture(scope="module")
def gt_layouts(zind_dir: Path) -> dict:
    return json.loads((zind_dir / "derived" / "gt_layouts.json").read_text())["panos"]


def assert_same_polygon(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    assert actual.shape == expected.shape
    start = int(np.argmin(np.linalg.norm(actual - expected[0], axis=1)))
    np.testing.assert_allclose(np.roll(actual, -start, axis=0), expected, atol=atol)


def test_zind_counts_per_filter(zind_dir: Path) -> None:
    # README: 19 primary, 26 inside, 13 primary and inside; layout_visible is missing for 5
    # of the 6 outside panos (all primary).
    assert zind_filter_counts(zind_dir) == {
        ("raw", True, True): 13,
        ("raw", True, False): 19,
        ("raw", False, True): 26,
        ("raw", False, False): 32,
        ("complete", True, True): 13,
        ("complete", True, False): 19,
        ("complete", False, True): 26,
        ("complete", False, False): 32,
        ("visible", True, True): 13,
        ("visible", True, False): 14,
        ("visible", False, True): 26,
        ("visible", False, False): 27,
    }
    # README: HorizonNet's default ZInD filter (visible, primary, inside, flat ceiling) keeps 12.
    assert len(load_zind(zind_dir, layout="visible", flat_ceiling_only=True)) == 12
    assert [name.split("/")[-1] for name in load_zind(zind_dir).names] == PRIMARY_INSIDE
    assert len(load_zind(zind_dir, partition="train", home_id="0000")) == 13
    assert len(load_zind(zind_dir, partition="test", home_id="0000")) == 0


@pytest.mark.parametrize("layout", ["raw", "complete", "visible"])
def test_zind_polygons_match_independent_conversion(zind_dir: Path, gt_layouts: dict, layout: str) -> None:
    samples = load_zind(zind_dir, layout=layout, primary_only=False, inside_only=False)
    for record in samples.records:
        gt = gt_layouts[record.name.replace("/", "_")]
        entry = gt["layouts"][f"layout_{layout}"]
        assert signed_area(record.floor_polygon) > 0
        # gt_layouts keeps ZInD's mirrored frame: x flips, camera heights become 1.6.
        expected = orient_counterclockwise(np.array(entry["vertices_units"]) * [-1.0, 1.0] * 1.6)
        assert_same_polygon(record.floor_polygon, expected, atol=1e-5)
        metres = orient_counterclockwise(np.array(entry["vertices_m"]) * [-1.0, 1.0])
        assert_same_polygon(
            equirect.canonical_to_metres(record.floor_polygon, record.camera_height_m), metres, atol=1e-4
        )
        assert record.camera_height_m == pytest.approx(gt["camera_height_m"], rel=1e-9)
        ceiling_m = equirect.canonical_to_metres(record.layout_height, record.camera_height_m)
        assert ceiling_m == pytest.approx(gt["ceiling_height_m"], rel=1e-9)


def test_zind_raw_polygons_match_derived_label_cor(zind_dir: Path) -> None:
    """label_cor files were written from θ = atan2(−x, y); the paper-frame reader must agree."""
    for record in load_zind(zind_dir, primary_only=False).records:
        path = zind_dir / "derived" / "label_cor_1024_raw" / f"{record.name.replace('/', '_')}.txt"
        polygon, layout_height = corners_to_layout(read_label_cor(path, 1024, 512), 1024, 512)
        assert_same_polygon(orient_counterclockwise(polygon), record.floor_polygon, atol=2e-3)
        assert layout_height == pytest.approx(record.layout_height, abs=2e-3)


def floor_and_ceiling_edge_ratios(sample: LayoutSample, polygon: np.ndarray) -> tuple[float, float]:
    """Mean gradient along each drawn boundary ÷ the larger mean along it shifted ±8 rows."""
    gray = cv2.GaussianBlur(cv2.cvtColor(sample.image, cv2.COLOR_RGB2GRAY).astype(np.float32), (3, 3), 0)
    gradient = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    height, width = gradient.shape
    ratios = []
    for rows in boundary_rows(polygon, sample.layout_height, height, width)[::-1]:
        # Columns whose shifted rows stay in the image and above the tripod mask (bottom 8 %).
        usable = np.isfinite(rows) & (rows >= EDGE_SHIFT_ROWS) & (rows < 0.92 * height - EDGE_SHIFT_ROWS)
        cols = np.flatnonzero(usable)
        means = [
            gradient[np.round(rows[cols] + s).astype(int), cols].mean() for s in (0, -EDGE_SHIFT_ROWS, EDGE_SHIFT_ROWS)
        ]
        ratios.append(means[0] / max(means[1:]))
    return ratios[0], ratios[1]


def test_zind_floor_boundaries_lie_on_image_edges(zind_dir: Path) -> None:
    samples = list(load_zind(zind_dir, image_height=256))
    correct = np.array([floor_and_ceiling_edge_ratios(s, s.floor_polygon)[0] for s in samples])
    mirrored = np.array([floor_and_ceiling_edge_ratios(s, s.floor_polygon * [-1.0, 1.0])[0] for s in samples])
    # ZInD ceilings are white on white, so only the floor boundary is a reliable edge.
    assert np.sum(correct > 1.0) >= 12 and np.median(correct) > 2.0
    assert np.sum(mirrored > 1.0) <= 8 and np.median(mirrored) < 1.5


def test_mp3d_example(shared_data_dir: Path) -> None:
    label = shared_data_dir / "demo_panos" / "with_gt" / f"{MP3D_STEM}.json"
    sample = load_panoannotator_file(label, image_height=256)
    assert sample.name == MP3D_STEM and sample.camera_height_m is None and len(sample.floor_polygon) == 6
    assert sample.layout_height == pytest.approx(json.loads(label.read_text())["layoutHeight"])
    # The file's own normalised columns, coords[0] = u / 2π + 0.5, are the polygon's azimuths.
    coords = sorted(p["coords"][0] for p in json.loads(label.read_text())["layoutPoints"]["points"])
    u = np.sort(equirect.xy_to_u(sample.floor_polygon) / (2 * np.pi) + 0.5)
    np.testing.assert_allclose(u, coords, atol=1e-6)
    floor_ratio, ceiling_ratio = floor_and_ceiling_edge_ratios(sample, sample.floor_polygon)
    assert floor_ratio > 1.3 and ceiling_ratio > 2.0
    # Mirrored, the floor line still crosses the bathtub's and basin's edges; the ceiling line does not.
    _, mirrored_ceiling_ratio = floor_and_ceiling_edge_ratios(sample, sample.floor_polygon * [-1.0, 1.0])
    assert mirrored_ceiling_ratio < 1.5
