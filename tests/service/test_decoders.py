"""The baseline decoders' runtime, torch-free: per-column boundary geometry, HorizonNet's corner
target, both post-processings on exact targets of known rooms, and the predictor, the REST service
and the quality checks on constant (oracle) baseline models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from seg2reg.service.core.decoders import decode_layout
from seg2reg.service.core.decoders.horizonnet import corner_peaks
from seg2reg.service.core.decoders.outputs import mean_outputs, view_outputs
from seg2reg.service.core.errors import InvalidDensityError, InvalidModelError, NoValidLayoutError
from seg2reg.service.core.geometry import boundary, equirect, layout_maps
from seg2reg.service.core.geometry.polygon import visibility_polygon
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.core.model_metadata import ModelMetadata
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.core.quality import layout_warnings
from seg2reg.service.outputs.document import LayoutResponse
from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.service.oracle_model import encode_image, random_panorama, write_constant_model

BOX = np.array([[-2.0, -1.5], [2.5, -1.5], [2.5, 3.0], [-2.0, 3.0]])
"""A 4.5 × 4.5 box around the camera, canonical units: walls x = −2, x = 2.5, y = −1.5, y = 3."""
BOX_HEIGHT = 2.7
L_ROOM = np.array([[-1, -1], [3, -1], [3, 1], [1, 1], [1, 3], [-1, 3]], dtype=np.float64)
"""An L-shaped room whose every wall the camera at the origin sees (it stands in the L's kernel)."""
L_HEIGHT = 2.6
HIDDEN = L_ROOM - [2.0, 0.3]
"""The L seen from its foot: the corners (−1, 2.7) and (−3, 2.7) hide behind the wall y = 0.7."""
WIDTH = 128
SCORING = LayoutOptions(simplify_m=0.0, polygon="raw", align="off")


def _box_depth(u: np.ndarray) -> np.ndarray:
    """Horizontal distance to the first wall of ``BOX`` along azimuth u, by hand: the nearest of the
    four walls the direction (sin u, cos u) heads towards."""
    s, c = np.sin(u), np.cos(u)
    with np.errstate(divide="ignore"):
        candidates = [np.where(s > 0, 2.5 / s, np.inf), np.where(s < 0, 2.0 / -s, np.inf)]
        candidates += [np.where(c > 0, 3.0 / c, np.inf), np.where(c < 0, 1.5 / -c, np.inf)]
    return np.minimum.reduce(candidates)


def _exact_outputs(polygon: np.ndarray, height: float, width: int = WIDTH) -> dict[str, dict[str, np.ndarray]]:
    depth = layout_maps.column_wall_distances(polygon, width)
    ceiling_v, floor_v = boundary.boundary_latitudes(depth, height)
    corners = boundary.corner_probability_map(polygon, width)
    return {
        "horizonnet": {"boundaries": np.stack([ceiling_v, floor_v]).astype(np.float32), "corners": corners[None]},
        "led2": {"horizon_depth": depth[None].astype(np.float32), "layout_height": np.array([height], np.float32)},
    }


def test_boundary_latitudes_of_a_box_room_are_the_hand_computed_angles() -> None:
    u = equirect.col_to_u(np.arange(WIDTH), WIDTH)
    r = _box_depth(u)
    np.testing.assert_allclose(layout_maps.column_wall_distances(BOX, WIDTH), r, rtol=1e-12)
    ceiling_v, floor_v = boundary.boundary_latitudes(r, BOX_HEIGHT)
    np.testing.assert_allclose(floor_v, np.arctan(1.6 / r), rtol=1e-12)
    np.testing.assert_allclose(ceiling_v, -np.arctan((BOX_HEIGHT - 1.6) / r), rtol=1e-12)
    # Column 96 (u = 0.508 π, toward +x): the wall x = 2.5 at r = 2.5 / sin u.
    j = 96
    assert r[j] == pytest.approx(2.5 / math.sin(((j + 0.5) / WIDTH - 0.5) * 2 * math.pi), rel=1e-12)
    assert floor_v[j] == pytest.approx(math.atan2(1.6, r[j]), rel=1e-12)
    # The same boundaries as the exact rows of the labels' maps.
    rows = layout_maps.boundary_rows(BOX, BOX_HEIGHT, 64, WIDTH)
    np.testing.assert_allclose(equirect.v_to_row(ceiling_v, 64), rows[0], atol=1e-9)
    np.testing.assert_allclose(equirect.v_to_row(floor_v, 64), rows[1], atol=1e-9)


def test_layout_depth_ends_each_ray_on_the_first_surface_of_the_room() -> None:
    u = equirect.col_to_u(np.arange(WIDTH), WIDTH)
    v = equirect.row_to_v(np.arange(64), 64)
    depth = boundary.column_layout_depth(_box_depth(u), BOX_HEIGHT, v)
    assert depth.shape == (64, WIDTH)
    points = equirect.uv_to_xyz(u[None, :], v[:, None], depth)  # (64, W, 3)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    # Every end point is inside the closed box, and on one of its six faces.
    tol = 1e-9
    assert np.all((x >= -2 - tol) & (x <= 2.5 + tol) & (y >= -1.5 - tol) & (y <= 3 + tol))
    assert np.all((z <= 1.6 + tol) & (z >= 1.6 - BOX_HEIGHT - tol))
    faces = np.stack([x + 2, 2.5 - x, y + 1.5, 3 - y, 1.6 - z, z - (1.6 - BOX_HEIGHT)])
    assert np.all(np.abs(faces).min(axis=0) < 1e-9)
    # By hand, in one column: the bottom row on the floor, the top row on the ceiling.
    assert depth[-1, 0] == pytest.approx(1.6 / math.sin(v[-1]), rel=1e-12)
    assert depth[0, 0] == pytest.approx((BOX_HEIGHT - 1.6) / -math.sin(v[0]), rel=1e-12)


def test_the_corner_target_marks_the_seen_corners_only() -> None:
    azimuths = boundary.visible_corner_azimuths(BOX)
    np.testing.assert_allclose(np.sort(azimuths), np.sort(np.arctan2(BOX[:, 0], BOX[:, 1])), rtol=1e-12)
    target = boundary.corner_probability_map(BOX, WIDTH)
    corner_col = equirect.u_to_col(math.atan2(2.5, 3.0), WIDTH)
    nearest = int(round(corner_col))
    assert target[nearest] == pytest.approx(0.96 ** (abs(nearest - corner_col) * 1024 / WIDTH), rel=1e-12)
    assert target[nearest + 3] == pytest.approx(0.96 ** ((nearest + 3 - corner_col) * 1024 / WIDTH), rel=1e-12)
    # A vertex on a straight wall is no corner; one hidden behind a wall is not seen.
    straight = np.array([[-2.0, -1.5], [0.0, -1.5], [2.5, -1.5], [2.5, 3.0], [-2.0, 3.0]])
    assert len(boundary.visible_corner_azimuths(straight)) == 4
    seen = boundary.visible_corner_azimuths(HIDDEN)  # (−1, 2.7) and (−3, 2.7) hide behind the wall y = 0.7
    np.testing.assert_allclose(np.sort(seen), np.sort(np.arctan2(HIDDEN[:4, 0], HIDDEN[:4, 1])), rtol=1e-12)


def test_corner_peaks_wrap_around_and_fall_back_to_a_cuboid() -> None:
    probability = np.full(WIDTH, 0.01)
    for column, value in ((0, 0.9), (WIDTH - 1, 0.8), (30, 0.7), (31, 0.7), (64, 0.6), (97, 0.5)):
        probability[column] = value
    # 127 loses to its neighbour 0 across the seam; the flat top 30–31 gives one peak.
    np.testing.assert_array_equal(corner_peaks(probability), [0, 30, 64, 97])
    weak = np.full(WIDTH, 0.01)
    weak[[10, 40, 70, 100, 120]] = [0.04, 0.03, 0.02, 0.035, 0.06]
    np.testing.assert_array_equal(corner_peaks(weak), [10, 40, 100, 120])  # the four strongest


@pytest.mark.parametrize("decoder", ["horizonnet", "led2"])
@pytest.mark.parametrize("room", ["box", "l"])
@pytest.mark.parametrize("polygon", ["raw", "walls"])
def test_exact_targets_give_back_the_known_room(decoder: str, room: str, polygon: str) -> None:
    true_polygon, true_height = (BOX, BOX_HEIGHT) if room == "box" else (L_ROOM, L_HEIGHT)
    outputs = _exact_outputs(true_polygon, true_height)[decoder]
    layout = decode_layout(decoder, outputs, SCORING.replace(polygon=polygon))
    assert iou_2d(layout.floor_polygon, true_polygon) > 0.99
    assert layout.layout_height == pytest.approx(true_height, rel=0.01)
    assert layout.decoder == decoder and layout.plan_source == "floor"
    assert layout.secondary_cameras.shape == (0, 2) and layout.primary_polygon.shape == (WIDTH, 2)
    if decoder == "horizonnet":
        assert layout.n_vertices == len(true_polygon)  # one vertex per corner
        np.testing.assert_allclose(np.sort(layout.floor_polygon, axis=0), np.sort(true_polygon, axis=0), atol=1e-6)
        assert layout.plane_agreement == pytest.approx(1.0, abs=1e-6)
    else:
        assert layout.plane_agreement is None


def test_an_occluded_corner_becomes_a_step_along_the_sight_line() -> None:
    layout = decode_layout("horizonnet", _exact_outputs(HIDDEN, L_HEIGHT, 512)["horizonnet"], SCORING)
    # The camera sees part of the room: the layout is what it sees, cut along the sight line past
    # the corner (−1, 0.7), which meets the far wall x = −3 at y = −3 · 0.7 / −1 = 2.1.
    assert iou_2d(layout.floor_polygon, visibility_polygon(HIDDEN)) > 0.99
    assert layout.n_vertices == 5
    assert np.min(np.hypot(*(layout.floor_polygon - [-3.0, 2.1]).T)) < 0.02


def test_lengths_scale_with_the_camera_height() -> None:
    for decoder, outputs in _exact_outputs(BOX, BOX_HEIGHT).items():
        canonical = decode_layout(decoder, outputs, SCORING)
        tall = decode_layout(decoder, outputs, SCORING.replace(camera_height_m=2.0))
        np.testing.assert_allclose(tall.floor_polygon, canonical.floor_polygon * 1.25, rtol=1e-9)
        assert tall.layout_height == pytest.approx(canonical.layout_height * 1.25, rel=1e-9)


def test_outputs_without_a_room_are_rejected() -> None:
    exact = _exact_outputs(BOX, BOX_HEIGHT)
    above = {**exact["horizonnet"], "boundaries": -np.abs(exact["horizonnet"]["boundaries"])}
    with pytest.raises(NoValidLayoutError, match="does not enclose"):
        decode_layout("horizonnet", above, SCORING)
    low_ceiling = {**exact["led2"], "layout_height": np.array([1.5], np.float32)}
    with pytest.raises(NoValidLayoutError, match="above the ceiling"):
        decode_layout("led2", low_ceiling, SCORING)
    far = {**exact["led2"], "horizon_depth": np.full((1, WIDTH), 100.0, np.float32)}
    with pytest.raises(NoValidLayoutError, match="does not enclose"):
        decode_layout("led2", far, SCORING)


def test_malformed_outputs_are_refused() -> None:
    exact = _exact_outputs(BOX, BOX_HEIGHT)
    with pytest.raises(InvalidDensityError, match="boundaries must be"):
        decode_layout("horizonnet", {**exact["horizonnet"], "boundaries": np.zeros((3, WIDTH))}, SCORING)
    with pytest.raises(InvalidDensityError, match="NaN"):
        decode_layout("led2", {**exact["led2"], "horizon_depth": np.full((1, WIDTH), np.nan)}, SCORING)
    with pytest.raises(InvalidModelError, match="lack 'corners'"):
        decode_layout("horizonnet", {"boundaries": exact["horizonnet"]["boundaries"]}, SCORING)
    with pytest.raises(InvalidModelError, match="unknown decoder"):
        decode_layout("lstm", exact["led2"], SCORING)


def test_test_time_views_move_columns_and_keep_scalars() -> None:
    outputs = {"horizon_depth": np.arange(8, dtype=np.float32)[None], "layout_height": np.array([2.5], np.float32)}
    mirrored = view_outputs(outputs, equirect.mirror_columns)
    np.testing.assert_array_equal(mirrored["horizon_depth"][0], np.arange(8)[::-1])
    assert mirrored["layout_height"][0] == 2.5
    turned = view_outputs(outputs, equirect.rotate_half_turn)
    np.testing.assert_array_equal(turned["horizon_depth"][0], [4, 5, 6, 7, 0, 1, 2, 3])
    mean = mean_outputs([outputs, mirrored])
    np.testing.assert_allclose(mean["horizon_depth"][0], np.full(8, 3.5))


def _oracle(tmp_path: Path, decoder: str, polygon: np.ndarray, height: float) -> Path:
    metadata = ModelMetadata(name=f"oracle-{decoder}", input_height=64, input_width=WIDTH, decoder=decoder)
    outputs = {name: value[None] for name, value in _exact_outputs(polygon, height)[decoder].items()}
    return write_constant_model(tmp_path / f"{decoder}.onnx", outputs, metadata)


@pytest.mark.parametrize("decoder", ["horizonnet", "led2"])
def test_the_predictor_dispatches_on_the_model_decoder(tmp_path: Path, decoder: str) -> None:
    predictor = LayoutPredictor(_oracle(tmp_path, decoder, L_ROOM, L_HEIGHT), intra_op_threads=1)
    assert predictor.decoder == decoder
    image = random_panorama(64)
    layout = predictor.predict(image, LayoutOptions(align="off", polygon="raw", simplify_m=0.0))
    assert layout.decoder == decoder and iou_2d(layout.floor_polygon, L_ROOM) > 0.99
    assert {"decode", "preprocess", "network", "primary", "walls", "total"} <= set(layout.timings_ms)
    assert layout_warnings(layout) == ()
    # Mirror views of a constant model average the room with its mirror image (x → −x).
    views = predictor.predict_outputs(image, LayoutOptions(align="off", test_time_views=2)).outputs
    single = predictor.predict_outputs(image, LayoutOptions(align="off")).outputs
    for name, value in single.items():
        expected = (value + equirect.mirror_columns(value)) / 2 if value.ndim == 2 else value
        np.testing.assert_allclose(views[name], expected, atol=1e-6)
    with pytest.raises(InvalidModelError, match="no density logits"):
        predictor.predict_logits(image)


def test_the_metadata_names_a_baseline_decoder_and_leaves_seg2reg_as_it_was() -> None:
    for decoder in ("seg2reg", "horizonnet", "led2"):
        meta = ModelMetadata(name="m", input_height=64, input_width=WIDTH, decoder=decoder)
        props = meta.to_metadata_props()
        assert ('"decoder"' in props["seg2reg"]) == (decoder != "seg2reg")
        assert ModelMetadata.from_metadata_props(props, "m.onnx") == meta


def test_a_baseline_graph_lacking_its_outputs_is_refused(tmp_path: Path) -> None:
    metadata = ModelMetadata(name="m", input_height=64, input_width=WIDTH, decoder="led2")
    depth_only = {"horizon_depth": _exact_outputs(BOX, BOX_HEIGHT)["led2"]["horizon_depth"][None]}
    with pytest.raises(InvalidModelError, match="needs the output 'layout_height'"):
        LayoutPredictor(write_constant_model(tmp_path / "m.onnx", depth_only, metadata))
    with pytest.raises(InvalidModelError, match="unknown decoder 'lstm'"):
        ModelMetadata(name="m", input_height=64, input_width=WIDTH, decoder="lstm").validate("m.onnx")


def test_the_rest_service_answers_for_a_baseline_model(tmp_path: Path) -> None:
    path = _oracle(tmp_path, "led2", BOX, BOX_HEIGHT)
    with TestClient(create_app(ServiceSettings(model_path=path, intra_op_threads=1, inference="threads"))) as client:  # type: ignore[call-arg]
        image = ("pano.png", encode_image(random_panorama(64)), "image/png")
        response = client.post("/layout", files={"image": image}, data={"align": "off"})
    assert response.status_code == 200, response.text
    document = LayoutResponse.model_validate(response.json())
    assert document.plane_agreement is None and document.model.decoder == "led2"
    assert document.layout_height == pytest.approx(BOX_HEIGHT, rel=0.01)
    assert document.warnings == []
