"""Upright alignment inside the predictor and its outputs (``LayoutOptions.align``).

Rooms are rendered upright by ``seg2reg.data.synth`` and tilted by known rotations with
``rectify_panorama`` (as in ``test_upright.py``). The bundled model reads them; the echo model
(its logits are the input's red channel) shows exactly which image the network saw.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from seg2reg.data.synth import generate_sample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.rectify import (
    aligned_to_input_pixels,
    gravity_to_rotation,
    input_to_aligned_pixels,
    rectify_panorama,
    yaw_rotation,
)
from seg2reg.service.core.geometry.upright import MIN_CONFIDENCE, Alignment
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import ALIGN_MODES, LayoutOptions
from seg2reg.service.core.quality import layout_warnings
from seg2reg.service.outputs import horizonnet_json, mesh
from seg2reg.service.outputs.document import LayoutResponse, ModelInfo
from seg2reg.service.outputs.overlay import draw_layout, overlay_png, render_overlay
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.service.oracle_model import INPUT_HEIGHT, echo_model, oracle_metadata, random_panorama

H, W = 256, 512
PITCH_DEG, ROLL_DEG = 8.0, -5.0
ROOM = np.array([[-2.0, -1.0], [2.5, -1.5], [3.0, 2.0], [-1.5, 2.5]])
"""A room in metres (camera 1.6 m high: canonical units)."""


def _tilt(pitch_deg: float = PITCH_DEG, roll_deg: float = ROLL_DEG) -> np.ndarray:
    """The levelling rotation (input → aligned) of a camera with this pitch and roll."""
    gy, gx = -np.sin(np.radians(pitch_deg)), -np.sin(np.radians(roll_deg))
    return gravity_to_rotation([gx, gy, np.sqrt(1.0 - gx**2 - gy**2)])


def _tilted(image: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The panorama a camera tilted by ``rotation`` (input → aligned) would have taken."""
    return rectify_panorama(image, rotation.T)


def _alignment(rotation: np.ndarray, confidence: float = 1.0) -> Alignment:
    g = rotation[2]
    return Alignment(
        rotation=rotation,
        pitch_deg=float(np.degrees(np.arcsin(-g[1]))),
        roll_deg=float(np.degrees(np.arcsin(-g[0]))),
        yaw_deg=3.0,
        confidence=confidence,
        n_segments=100,
    )


def _layout(alignment: Alignment | None = None, applied: bool = False) -> Layout:
    return Layout(ROOM, 2.8, 1.6, ROOM, ROOM, np.zeros((0, 2)), "ceiling", 0.9, {}, alignment, applied)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    pa, pb = shapely.Polygon(a), shapely.Polygon(b)
    return pa.intersection(pb).area / pa.union(pb).area


@pytest.fixture(scope="module")
def bundled() -> LayoutPredictor:
    return LayoutPredictor(intra_op_threads=1)


@pytest.fixture(scope="module")
def room() -> np.ndarray:
    return generate_sample(3, H, W).image


# --- the predictor ------------------------------------------------------------------------------


def test_options_validate_the_mode() -> None:
    assert ALIGN_MODES == ("auto", "on", "off") and LayoutOptions().align == "auto"
    with pytest.raises(InvalidParameterError, match="align must be one of"):
        LayoutOptions(align="yes")  # type: ignore[arg-type]


def test_a_tilted_room_is_levelled_and_reads_as_the_upright_one(bundled: LayoutPredictor, room: np.ndarray) -> None:
    upright = bundled.predict(room, LayoutOptions(secondary=False))
    assert upright.alignment is not None and not upright.alignment_applied
    assert upright.alignment.tilt_deg < 1.0
    tilted = _tilted(room, _tilt())
    levelled = bundled.predict(tilted, LayoutOptions(secondary=False))
    found = levelled.alignment
    assert levelled.alignment_applied and found is not None and found.confidence >= MIN_CONFIDENCE
    assert found.pitch_deg == pytest.approx(PITCH_DEG, abs=1.5) and found.roll_deg == pytest.approx(ROLL_DEG, abs=1.5)
    # A level floor plan with the input's azimuth origin: the upright room's.
    assert _iou(levelled.floor_polygon, upright.floor_polygon) > 0.9
    assert levelled.plane_agreement > 0.9
    unlevelled = bundled.predict(tilted, LayoutOptions(secondary=False, align="off"))
    assert levelled.plane_agreement > unlevelled.plane_agreement


def test_off_estimates_nothing_and_on_levels_small_tilts(bundled: LayoutPredictor, room: np.ndarray) -> None:
    off = bundled.predict(room, LayoutOptions(secondary=False, align="off"))
    assert off.alignment is None and not off.alignment_applied and "align" not in off.timings_ms
    assert list(off.timings_ms)[:3] == ["decode", "preprocess", "network"]
    auto = bundled.predict(room, LayoutOptions(secondary=False))
    assert list(auto.timings_ms)[:4] == ["decode", "align", "preprocess", "network"]
    assert auto.timings_ms["align"] > 0
    on = bundled.predict(room, LayoutOptions(secondary=False, align="on"))
    assert on.alignment is not None and on.alignment.tilt_deg < 1.0 and on.alignment_applied
    assert not auto.alignment_applied
    # Levelling a 0.05° tilt resamples the image, which moves this network's plan by a few
    # points of IoU (0.95–0.99 on generator seeds 3–6); against the truth it costs at most that.
    truth = generate_sample(3, H, W).floor_polygon
    assert _iou(on.floor_polygon, truth) >= _iou(off.floor_polygon, truth) - 0.02


def _echo(tmp_path: Path) -> LayoutPredictor:
    import onnx

    path = tmp_path / "echo.onnx"
    onnx.save(echo_model(oracle_metadata("uint8_rgb_nhwc")), str(path))
    return LayoutPredictor(path)


@pytest.mark.parametrize("views", [1, 2, 4])
def test_the_network_and_its_views_see_the_levelled_image(tmp_path: Path, room: np.ndarray, views: int) -> None:
    # The echo model's logits are its input's red channel, each view mapped back: so every view
    # must have been made from the levelled image for the mean to be that image again.
    assert room.shape[0] == INPUT_HEIGHT
    rotation = _tilt()
    tilted = _tilted(room, rotation)
    density = _echo(tmp_path).predict_logits(tilted, LayoutOptions(test_time_views=views))
    assert density.alignment_applied and density.alignment is not None
    expected = rectify_panorama(tilted, density.alignment.rotation)[..., 0].astype(np.float32)
    np.testing.assert_array_equal(density.logits, expected)
    unchanged = _echo(tmp_path).predict_logits(tilted, LayoutOptions(test_time_views=views, align="off"))
    np.testing.assert_array_equal(unchanged.logits, tilted[..., 0].astype(np.float32))


def test_a_panorama_without_lines_warns_that_it_could_not_be_levelled(tmp_path: Path) -> None:
    noise = random_panorama(INPUT_HEIGHT)
    layout_options = LayoutOptions(secondary=False)
    density = _echo(tmp_path).predict_logits(noise, layout_options)
    assert density.alignment is not None and density.alignment.confidence < MIN_CONFIDENCE
    assert not density.alignment_applied
    layout = _layout(density.alignment)
    codes = [warning.code for warning in layout_warnings(layout)]
    assert codes == ["alignment_uncertain"]
    assert "could not be checked for tilt" in layout_warnings(layout)[0].message
    assert layout_warnings(_layout()) == ()  # off: nothing was asked, nothing to warn about
    assert layout_warnings(_layout(_alignment(np.eye(3)))) == ()


def test_layouts_stay_immutable() -> None:
    layout = _layout(_alignment(_tilt()), True)
    with pytest.raises(AttributeError):
        layout.alignment_applied = False  # type: ignore[misc]
    with pytest.raises(ValueError, match="alignment_applied"):
        _layout(None, True)


# --- the JSON -----------------------------------------------------------------------------------


def test_the_json_carries_the_alignment() -> None:
    model = ModelInfo(name="m", input_height=H, input_width=W)
    alignment = _alignment(_tilt())
    document = LayoutResponse.from_layout(_layout(alignment, True), model).model_dump(mode="json")
    assert document["alignment"] == {
        "pitch_deg": round(PITCH_DEG, 2),
        "roll_deg": round(ROLL_DEG, 2),
        "yaw_deg": 3.0,
        "confidence": 1.0,
        "applied": True,
    }
    assert LayoutResponse.from_layout(_layout(alignment), model).alignment.applied is False  # type: ignore[union-attr]
    assert LayoutResponse.from_layout(_layout(), model).model_dump()["alignment"] is None
    round_trip = LayoutResponse.model_validate_json(
        LayoutResponse.from_layout(_layout(alignment, True), model).model_dump_json()
    )
    assert round_trip.alignment is not None and round_trip.alignment.applied
    with pytest.raises(ValueError):
        LayoutResponse.model_validate({**document, "alignment": {**document["alignment"], "extra": 1}})
    with pytest.raises(ValueError):
        LayoutResponse.model_validate({**document, "alignment": {**document["alignment"], "pitch_deg": float("nan")}})


# --- outputs on the input image -----------------------------------------------------------------


def _drawn(image: np.ndarray) -> np.ndarray:
    """(N, 2) (row, column) of the pixels where a line was drawn (strongly) on a black image."""
    return np.argwhere(image[..., 1] > 128).astype(np.float64)


def _distance_to(mask_points: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance (px) from each of ``points`` (row, column) to the nearest pixel of ``mask_points``,
    columns wrapping around."""
    mask = np.full((H, 3 * W), 255, np.uint8)
    for shift in (0, W, 2 * W):
        mask[mask_points[:, 0].astype(int), mask_points[:, 1].astype(int) + shift] = 0
    distance = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    rows = np.clip(np.round(points[:, 0]).astype(int), 0, H - 1)
    cols = np.round(points[:, 1]).astype(int) % W + W
    return distance[rows, cols]


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_the_overlay_of_a_levelled_layout_is_drawn_on_the_tilted_panorama(yaw: float) -> None:
    rotation = yaw_rotation(yaw) @ _tilt(14.0, -9.0)  # any rotation: a yaw too moves the seam
    black = np.zeros((H, W, 3), np.uint8)
    upright = draw_layout(black, ROOM, 2.8, (0, 255, 0), thickness=1)
    on_input = render_overlay(_layout(_alignment(rotation), True), black, thickness=1)
    reference, drawn = _drawn(upright), _drawn(on_input)
    # Every line pixel drawn on the input, taken to the aligned frame, is on the upright overlay's lines
    # (no stray line across the seam), and every upright line pixel has its input counterpart drawn.
    there = _distance_to(reference, input_to_aligned_pixels(drawn, rotation, H, W))
    back = _distance_to(drawn, aligned_to_input_pixels(reference, rotation, H, W))
    assert np.percentile(there, 99) <= 1.5 and there.max() <= 2.5, there.max()
    assert np.percentile(back, 99) <= 1.5 and back.max() <= 2.5, back.max()
    assert not np.array_equal(on_input, render_overlay(_layout(), black, thickness=1))


def test_unaligned_overlays_are_unchanged_byte_for_byte() -> None:
    image = np.random.default_rng(4).integers(0, 200, (H, W, 3), dtype=np.uint8)
    plain = overlay_png(_layout(), image)
    assert overlay_png(_layout(_alignment(_tilt())), image) == plain  # estimated, not applied
    assert overlay_png(_layout(_alignment(np.eye(3), 0.0)), image) == plain
    np.testing.assert_array_equal(render_overlay(_layout(), image), draw_layout(image, ROOM, 2.8))


def test_horizonnet_corners_of_a_levelled_layout_are_input_pixels() -> None:
    rotation = _tilt(12.0, 6.0)
    levelled = _layout(_alignment(rotation), True)
    aligned = horizonnet_json.layout_corners(_layout(), 1024, 512)
    mapped = horizonnet_json.layout_corners(levelled, 1024, 512)
    for ours, theirs in ((mapped.ceiling, aligned.ceiling), (mapped.floor, aligned.floor)):
        back = input_to_aligned_pixels(ours[:, ::-1], rotation, 512, 1024)[:, ::-1]
        np.testing.assert_allclose(back, theirs, atol=1e-6)
        assert np.abs(ours - theirs).max() > 10  # really moved
    document = horizonnet_json.inference_document(levelled, 1024, 512)
    uv = np.stack([mapped.ceiling, mapped.floor], axis=1).reshape(-1, 2) / [1024, 512]
    np.testing.assert_allclose(document["uv"], uv)
    assert horizonnet_json.label_cor_text(_layout(_alignment(rotation)), 1024, 512) == horizonnet_json.label_cor_text(
        _layout(), 1024, 512
    )


def test_the_mesh_of_a_levelled_layout_is_textured_with_the_levelled_panorama(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("trimesh")
    seen: list[np.ndarray] = []
    original = mesh._texture_image
    monkeypatch.setattr(mesh, "_texture_image", lambda image, *rest: seen.append(image) or original(image, *rest))
    image = generate_sample(5, 64, 128).image
    rotation = _tilt()
    mesh.layout_mesh_glb(_layout(_alignment(rotation), True), image)
    mesh.layout_mesh_glb(_layout(_alignment(rotation)), image)
    np.testing.assert_array_equal(seen[0], rectify_panorama(image, rotation))
    np.testing.assert_array_equal(seen[1], image)
