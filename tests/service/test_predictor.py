"""``LayoutPredictor`` against oracle ONNX models with known outputs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import shapely
from pydantic import ValidationError

from seg2reg.service.core.decoders.outputs import check_outputs
from seg2reg.service.core.decoders.seg2reg import DECODER as SEG2REG
from seg2reg.service.core.errors import (
    ImageTooLargeError,
    InvalidImageError,
    InvalidModelError,
    InvalidParameterError,
    NoValidLayoutError,
)
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.model_metadata import METADATA_KEY, ModelMetadata
from seg2reg.service.core.options import DEFAULT_SIMPLIFY_M, LayoutOptions
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.service.oracle_model import (
    INPUT_HEIGHT,
    INPUT_WIDTH,
    ORACLE_LAYOUT_HEIGHT,
    ORACLE_ROOM,
    echo_model,
    encode_image,
    oracle_logits,
    oracle_metadata,
    random_panorama,
    write_oracle_model,
)

ORACLE_STAGES = [
    "decode",
    "align",
    "preprocess",
    "network",
    "primary",
    "height",
    "secondary",
    "merge",
    "walls",
    "confidence",
    "total",
]


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    pa, pb = shapely.Polygon(a), shapely.Polygon(b)
    return pa.intersection(pb).area / pa.union(pb).area


@pytest.fixture(scope="module")
def predictor(oracle_model_path: Path) -> LayoutPredictor:
    return LayoutPredictor(oracle_model_path, intra_op_threads=1)


@pytest.mark.parametrize("secondary", [False, True])
def test_prediction_is_the_engine_on_the_oracle_map(
    predictor: LayoutPredictor, panorama_png: bytes, secondary: bool
) -> None:
    layout = predictor.predict(panorama_png, LayoutOptions(secondary=secondary, simplify_m=0.0))
    expected = density_to_layout(
        oracle_logits(), LayoutOptions(simplify_m=0.0, camera_height_m=1.6, secondary=secondary)
    )
    np.testing.assert_array_equal(layout.floor_polygon, expected.floor_polygon)
    assert layout.layout_height == expected.layout_height
    # and the room itself: camera 1.6 m high, so canonical units are metres. The binary oracle puts
    # each wall half a pixel too far; traced from the ceiling, 1.3 above the camera against the
    # floor's 1.6 below, that half pixel is a longer distance.
    # The secondary cameras are a seeded random draw, whose IoU moves by ±0.015 from seed to seed:
    # the room is judged by the median over four draws.
    assert layout.plan_source == "ceiling"
    draws = [LayoutOptions(simplify_m=0.0, camera_height_m=1.6, secondary=secondary, seed=seed) for seed in range(4)]
    ious = [_iou(density_to_layout(oracle_logits(), options).floor_polygon, ORACLE_ROOM) for options in draws]
    assert np.median(ious) > (0.95 if secondary else 0.925)
    assert layout.layout_height == pytest.approx(ORACLE_LAYOUT_HEIGHT, rel=0.01)
    from_floor = predictor.predict(
        panorama_png, LayoutOptions(secondary=secondary, simplify_m=0.0, plan_source="floor")
    )
    assert _iou(from_floor.floor_polygon, ORACLE_ROOM) > (0.96 if secondary else 0.94)


@pytest.mark.parametrize("camera_height", [1.6, 0.8])
def test_default_polygons_are_simplified_within_the_tolerance(
    predictor: LayoutPredictor, panorama_png: bytes, camera_height: float
) -> None:
    raw = predictor.predict(panorama_png, LayoutOptions(camera_height_m=camera_height, simplify_m=0.0, polygon="raw"))
    simple = predictor.predict(panorama_png, LayoutOptions(camera_height_m=camera_height, polygon="raw"))
    # The merge hands on up to MAX_MERGE_VERTICES; at 5 cm the oracle room keeps 9–13× fewer
    # (camera seeds 0–3), a count that moves with the seeded camera draw.
    assert 5 * simple.n_vertices < raw.n_vertices
    # Douglas–Peucker keeps every removed vertex within the tolerance (metres) of the result.
    distance = shapely.Polygon(raw.floor_polygon).hausdorff_distance(shapely.Polygon(simple.floor_polygon))
    assert distance <= DEFAULT_SIMPLIFY_M + 1e-9
    # Moving the boundary by ≤ 5 cm may change up to perimeter × 5 cm = 7 % (camera 1.6 m, 12.4 m²)
    # or 14 % (camera 0.8 m, 3.1 m²) of the area; straightening the jagged rendered walls costs < 4 %.
    assert _iou(simple.floor_polygon, raw.floor_polygon) > 0.96


def test_camera_height_sets_the_scale(predictor: LayoutPredictor, panorama_png: bytes) -> None:
    scale = 2.0 / 1.6
    layout = predictor.predict(panorama_png, LayoutOptions(camera_height_m=2.0, secondary=False))
    assert layout.camera_height == 2.0
    assert _iou(layout.floor_polygon / scale, ORACLE_ROOM) > 0.925  # ceiling plan of the oracle, as above
    assert layout.layout_height == pytest.approx(ORACLE_LAYOUT_HEIGHT * scale, rel=0.01)


def test_all_input_kinds_give_the_same_layout(predictor: LayoutPredictor, panorama_png: bytes, tmp_path: Path) -> None:
    path = tmp_path / "pano.png"
    path.write_bytes(panorama_png)
    layouts = [
        predictor.predict(source, LayoutOptions(secondary=False))
        for source in (panorama_png, path, str(path), random_panorama(64), random_panorama(80))
    ]
    for layout in layouts[1:]:
        np.testing.assert_array_equal(layout.floor_polygon, layouts[0].floor_polygon)


def test_timings_cover_every_stage(predictor: LayoutPredictor, panorama_png: bytes) -> None:
    timings = predictor.predict(panorama_png).timings_ms
    assert list(timings) == ORACLE_STAGES
    assert all(ms >= 0 for ms in timings.values())
    assert sum(ms for stage, ms in timings.items() if stage != "total") <= timings["total"]
    unaligned = predictor.predict(panorama_png, LayoutOptions(align="off")).timings_ms
    assert list(unaligned) == [stage for stage in ORACLE_STAGES if stage != "align"]


def test_predict_logits_returns_the_oracle_map(predictor: LayoutPredictor, panorama_png: bytes) -> None:
    density = predictor.predict_logits(panorama_png)
    np.testing.assert_array_equal(density.logits, oracle_logits())
    assert list(density.timings_ms) == ["decode", "align", "preprocess", "network"]
    # Noise has no vertical lines: estimated, untrusted, not applied.
    assert density.alignment is not None and density.alignment.confidence < 0.3 and not density.alignment_applied
    off = predictor.predict_logits(panorama_png, LayoutOptions(align="off"))
    assert list(off.timings_ms) == ["decode", "preprocess", "network"] and off.alignment is None


def test_the_layout_carries_the_alignment(predictor: LayoutPredictor, panorama_png: bytes) -> None:
    layout = predictor.predict(panorama_png, LayoutOptions(secondary=False))
    assert layout.alignment is not None and not layout.alignment_applied
    unaligned = predictor.predict(panorama_png, LayoutOptions(secondary=False, align="off"))
    assert unaligned.alignment is None and not unaligned.alignment_applied
    np.testing.assert_array_equal(layout.floor_polygon, unaligned.floor_polygon)


def test_a_panorama_not_exactly_two_to_one_is_aligned_at_the_network_size(predictor: LayoutPredictor) -> None:
    rgb = random_panorama(64)[:, :-1]  # 64 × 127: within the aspect tolerance
    assert predictor.predict_logits(rgb).alignment is not None


def test_float_input_models_work_too(tmp_path: Path, panorama_png: bytes) -> None:
    path = write_oracle_model(tmp_path / "float.onnx", input_format="float32_rgb_nchw")
    predictor = LayoutPredictor(path)
    assert predictor.metadata.input_format == "float32_rgb_nchw"
    np.testing.assert_array_equal(predictor.predict_logits(panorama_png).logits, oracle_logits())


def _echo_predictor(tmp_path: Path, input_format: str) -> LayoutPredictor:
    import onnx

    path = tmp_path / f"echo-{input_format}.onnx"
    onnx.save(echo_model(oracle_metadata(input_format)), str(path))
    return LayoutPredictor(path)


def test_network_input_is_resized_rgb(tmp_path: Path) -> None:
    rgb = random_panorama(INPUT_HEIGHT // 2)
    echo = _echo_predictor(tmp_path, "uint8_rgb_nhwc")
    # every source pixel becomes a 2×2 block: INTER_AREA upscaling by 2 replicates exactly.
    doubled = np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)
    np.testing.assert_array_equal(echo.predict_logits(doubled).logits, doubled[..., 0])
    # 2×2 blocks averaged: INTER_AREA downscaling by 2 of the doubled image gives rgb back.
    quadrupled = np.repeat(np.repeat(doubled, 2, axis=0), 2, axis=1)
    np.testing.assert_array_equal(echo.predict_logits(quadrupled).logits, doubled[..., 0])


@pytest.mark.parametrize("views", [2, 4])
def test_views_are_mapped_back_before_the_mean(tmp_path: Path, views: int) -> None:
    # The echo model is pixel-wise, so every view mapped back to its own columns is the
    # original red channel again; a view left unmapped would blur it.
    rgb = random_panorama(INPUT_HEIGHT)
    echo = _echo_predictor(tmp_path, "uint8_rgb_nhwc")
    logits = echo.predict_logits(rgb, LayoutOptions(test_time_views=views)).logits
    np.testing.assert_array_equal(logits, rgb[..., 0].astype(np.float32))


def test_views_average_the_oracle_map_over_its_mirror_and_half_turn(
    oracle_model_path: Path, panorama_png: bytes
) -> None:
    # The oracle map ignores its input, so the mean is over the map's own mirror and half turn.
    logits = oracle_logits()
    mirrored, half = np.flip(logits, axis=1), logits.shape[1] // 2
    expected = {
        2: (logits + mirrored) / 2,
        4: (logits + mirrored + np.roll(logits, half, axis=1) + np.roll(mirrored, half, axis=1)) / 4,
    }
    predictor = LayoutPredictor(oracle_model_path)
    for views, mean in expected.items():
        got = predictor.predict_logits(panorama_png, LayoutOptions(test_time_views=views)).logits
        np.testing.assert_allclose(got, mean, atol=1e-5)


def test_float_input_is_normalised_with_the_recorded_mean_and_std(tmp_path: Path) -> None:
    rgb = random_panorama(INPUT_HEIGHT)
    echo = _echo_predictor(tmp_path, "float32_rgb_nchw")
    expected = (rgb[..., 0] / 255.0 - 0.485) / 0.229
    np.testing.assert_allclose(echo.predict_logits(rgb).logits, expected, atol=1e-5)


def test_models_without_metadata_are_refused(tmp_path: Path) -> None:
    path = write_oracle_model(tmp_path / "plain.onnx", with_metadata=False)
    with pytest.raises(InvalidModelError, match="not a seg2reg model"):
        LayoutPredictor(path)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"input_name": "pixels"}, "single input 'image'"),
        ({"input_shape": (1, 128, 256, 3)}, "metadata declares"),
        ({"metadata": oracle_metadata("float32_rgb_nchw")}, "metadata declares"),
        ({"logits": np.zeros((128, 128), np.float32)}, "must be float32 \\(1, 1, h, 2h\\)"),
        ({"logits": np.zeros((512, 1024), np.float32)}, "with h ≤ 256"),
        ({"metadata": oracle_metadata(convention_version="0")}, "coordinate convention"),
    ],
)
def test_graphs_contradicting_their_metadata_are_refused(tmp_path: Path, options: dict, message: str) -> None:
    path = write_oracle_model(tmp_path / "bad.onnx", **options)
    with pytest.raises(InvalidModelError, match=message):
        LayoutPredictor(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"input_height": "256"}, "a field of the wrong type"),
        ({"mean": None}, "no 'mean'"),
        ({"std": 3}, "not iterable"),
    ],
)
def test_metadata_of_the_wrong_shape_is_an_invalid_model(change: dict, message: str) -> None:
    fields = json.loads(ModelMetadata(name="m", input_height=16, input_width=32).to_metadata_props()[METADATA_KEY])
    fields.update(change)
    fields = {key: value for key, value in fields.items() if value is not None}
    with pytest.raises(InvalidModelError, match=f"m.onnx: malformed seg2reg metadata: .*{message}"):
        ModelMetadata.from_metadata_props({METADATA_KEY: json.dumps(fields)}, "m.onnx")


def test_a_wrong_runtime_output_is_an_invalid_model() -> None:
    # A graph with symbolic output dims passes the load-time check; its actual output is checked.
    good = np.zeros((1, 1, 16, 32), np.float32)
    meta = ModelMetadata(name="m", input_height=16, input_width=32)
    np.testing.assert_array_equal(check_outputs([good], SEG2REG.outputs, meta, "m.onnx")["logits"], good[0, 0])
    for bad in (np.zeros((1, 1, 16, 16), np.float32), np.zeros((1, 1, 16, 32)), np.zeros((1, 16, 32), np.float32)):
        with pytest.raises(InvalidModelError, match="m.onnx: output 'logits' is"):
            check_outputs([bad], SEG2REG.outputs, meta, "m.onnx")
    with pytest.raises(InvalidModelError, match="NaN or infinite"):
        check_outputs([np.full((1, 1, 16, 32), np.nan, np.float32)], SEG2REG.outputs, meta, "m.onnx")


def test_missing_and_unreadable_files_are_invalid_models(tmp_path: Path) -> None:
    with pytest.raises(InvalidModelError, match="model file not found"):
        LayoutPredictor(tmp_path / "absent.onnx")
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"this is not a protobuf")
    with pytest.raises(InvalidModelError, match="not a loadable ONNX model"):
        LayoutPredictor(garbage)


def test_a_map_without_a_room_is_no_valid_layout(tmp_path: Path, panorama_png: bytes) -> None:
    path = write_oracle_model(tmp_path / "outside.onnx", np.full((128, 256), 12.0, np.float32))
    with pytest.raises(NoValidLayoutError):
        LayoutPredictor(path).predict(panorama_png)


def test_bad_images_are_refused(oracle_model_path: Path) -> None:
    predictor = LayoutPredictor(oracle_model_path, max_pixels=64 * 128, aspect_tolerance=0.0)
    with pytest.raises(InvalidImageError, match="not a 2:1"):
        predictor.predict(encode_image(np.zeros((64, 127, 3), np.uint8)))
    with pytest.raises(ImageTooLargeError):
        predictor.predict(encode_image(random_panorama(65)))
    with pytest.raises(InvalidImageError, match="uint8 RGB"):
        predictor.predict(np.zeros((64, 128), np.uint8))
    with pytest.raises(InvalidImageError, match="uint8 RGB"):
        predictor.predict(np.zeros((64, 128, 3), np.float32))
    with pytest.raises(InvalidImageError, match="not a 2:1"):
        predictor.predict(np.zeros((64, 100, 3), np.uint8))


def test_the_wrong_kind_of_argument_is_a_seg2reg_error_saying_what_was_expected(
    predictor: LayoutPredictor, panorama_png: bytes, tmp_path: Path
) -> None:
    with pytest.raises(InvalidImageError, match="must be a file path, the encoded bytes .* got builtins.NoneType"):
        predictor.predict(None)  # type: ignore[arg-type]
    with pytest.raises(InvalidImageError, match="got builtins.list"):
        predictor.predict([[0, 0, 0]])  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="options must be a LayoutOptions .* got dict"):
        predictor.predict(panorama_png, {"camera_height_m": 1.5})  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="model_path must be a path, got int"):
        LayoutPredictor(123)  # type: ignore[arg-type]
    with pytest.raises(InvalidModelError, match="a folder, not an ONNX model file"):
        LayoutPredictor(tmp_path)
    for limits in ({"max_pixels": "x"}, {"max_bytes": None}, {"aspect_tolerance": "0.1"}, {"image_formats": None}):
        with pytest.raises(InvalidParameterError, match="image"):
            LayoutPredictor(**limits)  # type: ignore[arg-type]


def test_two_layouts_compare_by_identity_not_by_their_arrays(predictor: LayoutPredictor, panorama_png: bytes) -> None:
    first, second = predictor.predict(panorama_png), predictor.predict(panorama_png)
    assert first == first and first != second and len({first, second}) == 2
    np.testing.assert_array_equal(first.floor_polygon, second.floor_polygon)


def test_thread_count_must_be_positive_and_at_most_the_machine_s_cpus(oracle_model_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match="intra_op_threads"):
        LayoutPredictor(oracle_model_path, intra_op_threads=0)
    cpus = os.cpu_count() or 1
    assert LayoutPredictor(oracle_model_path, intra_op_threads=cpus).predict(encode_image(random_panorama(64)))
    with pytest.raises(InvalidParameterError, match=f"must be a whole number 1–{cpus} .*got {cpus + 1}"):
        LayoutPredictor(oracle_model_path, intra_op_threads=cpus + 1)
    for wrong in ("2", 1.5, True):
        with pytest.raises(InvalidParameterError, match=f"got {wrong!r}"):
            LayoutPredictor(oracle_model_path, intra_op_threads=wrong)  # type: ignore[arg-type]


def test_the_service_settings_refuse_more_threads_or_workers_than_the_machine_has() -> None:
    cpus = os.cpu_count() or 1
    assert ServiceSettings(intra_op_threads=cpus).threads_per_inference == cpus
    with pytest.raises(ValidationError, match=f"at most {cpus}"):
        ServiceSettings(intra_op_threads=cpus + 1)
    assert ServiceSettings(max_concurrent=cpus).concurrency == cpus
    with pytest.raises(ValidationError, match=f"max_concurrent\n.*at most {cpus}"):
        ServiceSettings(max_concurrent=cpus + 1)


def test_input_size_comes_from_the_metadata(predictor: LayoutPredictor) -> None:
    assert predictor.input_size == (INPUT_HEIGHT, INPUT_WIDTH)
    assert predictor.metadata.name == "oracle-uint8_rgb_nhwc"
