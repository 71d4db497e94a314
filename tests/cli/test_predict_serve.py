"""``seg2reg predict``, ``seg2reg serve`` and ``seg2reg --version`` through typer's runner."""

from __future__ import annotations

import os
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.service.core import files
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import DEFAULT_MIN_PLANE_AGREEMENT, DEFAULT_SIMPLIFY_M, LayoutOptions
from seg2reg.service.outputs.document import LayoutResponse
from seg2reg.service.rest.connections import GuardedHttpTools
from tests.bundled import BUNDLED_MODEL_NAME
from tests.service.oracle_model import (
    LOGIT_HEIGHT,
    ORACLE_LAYOUT_HEIGHT,
    encode_image,
    oracle_logits,
    oracle_metadata,
    oracle_model,
)

runner = CliRunner()


@pytest.fixture()
def images(tmp_path: Path, panorama_png: bytes) -> dict[str, Path]:
    """A good panorama, a second one, a square (not 2:1) image and a non-image."""
    files = {
        "good": ("good.png", panorama_png),
        "other": ("other.png", panorama_png),
        "square": ("square.png", encode_image(np.zeros((32, 32, 3), np.uint8))),
        "text": ("notes.jpg", b"not a jpeg"),
    }
    paths = {}
    for key, (name, data) in files.items():
        paths[key] = tmp_path / "in" / name
        paths[key].parent.mkdir(exist_ok=True)
        paths[key].write_bytes(data)
    return paths


def _predict(*args: object):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["predict", *map(str, args)])


def _files(directory: Path) -> list[str]:
    return sorted(path.name for path in directory.iterdir())


def test_one_image_writes_the_json_file(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "results" / "layout.json"
    result = _predict(images["good"], "--out", out, "--model", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    document = LayoutResponse.model_validate_json(out.read_text())
    # Camera 1.6 m high: the default tolerance in metres is also the canonical one.
    expected = density_to_layout(
        oracle_logits(), LayoutOptions(camera_height_m=1.6, secondary=False, simplify_m=DEFAULT_SIMPLIFY_M)
    )
    np.testing.assert_allclose(document.floor_polygon, expected.floor_polygon, atol=5e-5)
    assert document.layout_height == pytest.approx(expected.layout_height, abs=1e-4)
    assert _files(out.parent) == ["layout.json"]
    assert f"-> {out}" in result.stdout


def test_the_polygon_option_gives_raw_or_wall_corners(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path
) -> None:
    documents = {}
    for polygon in ("raw", "walls"):
        out = tmp_path / f"{polygon}.json"
        result = _predict(images["good"], "--out", out, "--model", oracle_model_path, "--polygon", polygon)
        assert result.exit_code == 0, result.output
        documents[polygon] = LayoutResponse.model_validate_json(out.read_text())
    expected = density_to_layout(oracle_logits(), LayoutOptions(polygon="raw"))
    np.testing.assert_allclose(documents["raw"].floor_polygon, expected.floor_polygon, atol=5e-5)
    assert documents["walls"].num_corners < documents["raw"].num_corners
    for document in documents.values():
        polygon = np.array(document.floor_polygon)
        edges = np.linalg.norm(np.roll(polygon, -1, axis=0) - polygon, axis=1)
        np.testing.assert_allclose(document.wall_lengths_m, edges, atol=2e-4)


def test_predict_help_lists_the_choices() -> None:
    result = CliRunner().invoke(app, ["predict", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    for choices in ("<1|2|4>", "<ceiling|floor>", "<walls|raw>", "<auto|on|off>"):
        assert choices in result.output


def test_camera_height_and_primary_options(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    result = _predict(
        images["good"], "-o", out, "-m", oracle_model_path, "--camera-height", "2.4", "--include-primary",
        "--threads", "1", "--simplify", "0",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    document = LayoutResponse.model_validate_json(out.read_text())
    expected = density_to_layout(oracle_logits(), LayoutOptions(simplify_m=0.0, camera_height_m=2.4))
    assert document.camera_height == 2.4
    np.testing.assert_allclose(document.floor_polygon, expected.floor_polygon, atol=5e-5)
    assert document.primary_polygon is not None and len(document.primary_polygon) == 256


def test_the_plan_source_option(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    result = _predict(images["good"], "-o", out, "-m", oracle_model_path, "--plan-source", "floor", "--simplify", "0")
    assert result.exit_code == 0, result.output
    document = LayoutResponse.model_validate_json(out.read_text())
    expected = density_to_layout(
        oracle_logits(), LayoutOptions(simplify_m=0.0, camera_height_m=1.6, plan_source="floor")
    )
    assert document.plan_source == "floor"
    assert document.plane_agreement == pytest.approx(expected.plane_agreement, abs=1e-4)
    np.testing.assert_allclose(document.floor_polygon, expected.floor_polygon, atol=5e-5)


def test_a_layout_whose_floor_and_ceiling_disagree_comes_with_a_warning(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path
) -> None:
    # The ceiling half of the map describes a narrow room beside the camera, the floor half ORACLE_ROOM.
    beside = np.array([[-0.6, -0.4], [0.4, -0.4], [0.4, 2.4], [-0.6, 2.4]])
    ceiling = density_logits_from_layout(beside, ORACLE_LAYOUT_HEIGHT, LOGIT_HEIGHT, 2 * LOGIT_HEIGHT)
    logits = np.concatenate([ceiling[: LOGIT_HEIGHT // 2], oracle_logits()[LOGIT_HEIGHT // 2 :]])
    expected = density_to_layout(logits, LayoutOptions(simplify_m=0.0, camera_height_m=1.6))
    assert expected.plane_agreement < DEFAULT_MIN_PLANE_AGREEMENT
    model = tmp_path / "disagreeing.onnx"
    model.write_bytes(oracle_model(logits, oracle_metadata()).SerializeToString())
    out = tmp_path / "layout.json"
    result = _predict(images["good"], "-o", out, "-m", model)
    assert result.exit_code == 0, result.output
    document = LayoutResponse.model_validate_json(out.read_text())
    assert document.plan_source == "floor"
    assert (
        f"warning: {images['good']}: the floor and ceiling lines disagree (plane agreement "
        f"{expected.plane_agreement:.2f} < {DEFAULT_MIN_PLANE_AGREEMENT})" in result.stderr
    )
    consistent = _predict(images["good"], "-o", out, "-m", oracle_model_path, "--align", "off")
    assert consistent.exit_code == 0 and "warning" not in consistent.stderr
    assert LayoutResponse.model_validate_json(out.read_text()).plane_agreement > 0.9


def test_the_align_option(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    from seg2reg.data.synth import generate_sample
    from seg2reg.service.core.geometry.rectify import gravity_to_rotation, rectify_panorama

    up = np.radians(10.0)
    levelling = gravity_to_rotation([0.0, -np.sin(up), np.cos(up)])
    tilted = tmp_path / "in" / "tilted.png"
    tilted.write_bytes(encode_image(rectify_panorama(generate_sample(3, 256, 512).image, levelling.T)))
    out = tmp_path / "layout.json"
    documents = {}
    for align in ("auto", "off"):
        result = _predict(tilted, "-o", out, "-m", oracle_model_path, "--align", align, "--no-secondary")
        assert result.exit_code == 0, result.output
        documents[align] = LayoutResponse.model_validate_json(out.read_text())
    assert documents["off"].alignment is None
    alignment = documents["auto"].alignment
    assert alignment is not None and alignment.applied and alignment.pitch_deg == pytest.approx(10.0, abs=1.5)
    # The noise panorama has no vertical lines: the default (auto) says it could not level it.
    result = _predict(images["good"], "-o", out, "-m", oracle_model_path)
    assert result.exit_code == 0, result.output
    assert f"warning: {images['good']}: no reliable vertical lines" in result.stderr
    document = LayoutResponse.model_validate_json(out.read_text())
    assert document.alignment is not None and not document.alignment.applied
    assert [w.code for w in document.warnings] == ["alignment_uncertain"]
    refused = _predict(images["good"], "-o", out, "-m", oracle_model_path, "--align", "sometimes")
    assert refused.exit_code == 2 and "'--align'" in refused.stderr


def test_one_image_into_an_existing_directory(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    result = _predict(images["good"], "--out", tmp_path, "--model", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "good.json").is_file()


def test_several_images_write_one_file_each(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "layouts"
    out.mkdir()
    result = _predict(images["good"], images["other"], "--out", out, "--model", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    assert _files(out) == ["good.json", "other.json"]
    assert (out / "good.json").read_text() != ""


def test_bad_images_fail_alone_and_leave_no_file(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "layouts"
    out.mkdir()
    missing = tmp_path / "in" / "missing.png"
    result = _predict(
        images["square"], images["good"], images["text"], missing, "--out", out, "--model", oracle_model_path,
        "--no-secondary",
    )  # fmt: skip
    assert result.exit_code == 2
    assert _files(out) == ["good.json"]  # no partial or temporary files either
    assert f"error: {images['square']}: " in result.stderr and "not a 2:1" in result.stderr
    assert f"error: {images['text']}: unsupported image format" in result.stderr
    assert f"error: {missing}: no such file" in result.stderr


def test_a_failed_prediction_keeps_the_previous_file(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "layout.json"
    out.write_text("previous")
    result = _predict(images["square"], "--out", out, "--model", oracle_model_path)
    assert result.exit_code == 2 and out.read_text() == "previous"
    assert _files(tmp_path) == ["in", "layout.json"]


def test_a_failed_write_leaves_nothing_behind(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(source: str, target: str) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(files.os, "replace", refuse)
    out = tmp_path / "results" / "layout.json"
    result = _predict(images["good"], "--out", out, "--model", oracle_model_path, "--no-secondary")
    assert result.exit_code == 2
    assert f"cannot write {out}: Permission denied" in result.stderr
    assert _files(out.parent) == []


def test_without_a_model_the_bundled_one_predicts(images: dict[str, Path], tmp_path: Path) -> None:
    result = _predict(images["good"], "--out", tmp_path / "x.json")
    assert result.exit_code == 0, result.output
    assert LayoutResponse.model_validate_json((tmp_path / "x.json").read_text()).model.name == BUNDLED_MODEL_NAME


@pytest.mark.parametrize("model", ["absent.onnx", "garbage.onnx"])
def test_a_bad_model_fails_before_any_output(images: dict[str, Path], tmp_path: Path, model: str) -> None:
    (tmp_path / "garbage.onnx").write_bytes(b"garbage")
    out = tmp_path / "out"
    result = _predict(images["good"], images["other"], "--out-dir", out, "--model", tmp_path / model)
    assert result.exit_code == 2
    assert result.stderr.startswith(f"error: {tmp_path / model}: ")
    assert not out.exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--camera-height", "0"], "camera_height must be 0.2–10.0 metres, got 0.0"),
        (["--camera-height", "nan"], "camera_height must be 0.2–10.0 metres, got nan"),
        (["--camera-height", "1e9"], "camera_height must be 0.2–10.0 metres"),
        (["--simplify", "1e9"], "simplify must be 0–1.0 metres"),
        (["--views", "3"], "Invalid value for '--views': Value error, '3' is not one of '1', '2', '4'"),
        (["--plan-source", "wall"], "Invalid value for '--plan-source': Value error, 'wall' is not one of"),
    ],
)
def test_bad_options_are_refused(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path, arguments: list[str], message: str
) -> None:
    result = _predict(images["good"], "--out", tmp_path / "x.json", "--model", oracle_model_path, *arguments)
    assert result.exit_code == 2 and message in result.stderr
    assert not (tmp_path / "x.json").exists()


def test_several_images_need_a_directory(oracle_model_path: Path, images: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "file.json"
    out.write_text("keep")
    result = _predict(images["good"], images["other"], "--out", out, "--model", oracle_model_path)
    assert result.exit_code == 2 and "must be a directory" in result.stderr
    assert out.read_text() == "keep"


def test_images_with_the_same_stem_are_refused(
    oracle_model_path: Path, images: dict[str, Path], tmp_path: Path, panorama_png: bytes
) -> None:
    twin = tmp_path / "elsewhere" / "good.jpg"
    twin.parent.mkdir()
    twin.write_bytes(panorama_png)
    (tmp_path / "out").mkdir()
    result = _predict(images["good"], twin, "--out", tmp_path / "out", "--model", oracle_model_path)
    assert result.exit_code == 2 and "same file" in result.stderr and "good" in result.stderr
    assert _files(tmp_path / "out") == []


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"seg2reg {version('seg2reg')}"


def test_serve_help_lists_its_options() -> None:
    result = runner.invoke(app, ["serve", "--help"])
    assert result.exit_code == 0
    for option in ("--host", "--port", "--model", "--workers", "--threads", "--views", "--plan-source", "--align"):
        assert option in result.stdout


@pytest.fixture()
def service_environment(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """No ``SEG2REG_*`` variables, and whatever ``serve`` sets is undone afterwards."""
    for name in [name for name in os.environ if name.startswith("SEG2REG_")] + [
        "SEG2REG_MODEL_PATH",
        "SEG2REG_INTRA_OP_THREADS",
        "SEG2REG_TEST_TIME_VIEWS",
        "SEG2REG_PLAN_SOURCE",
        "SEG2REG_ALIGN",
    ]:
        monkeypatch.setenv(name, "")
        monkeypatch.delenv(name)
    return monkeypatch


def _serve(monkeypatch: pytest.MonkeyPatch, model: Path, *extra: str) -> list[tuple[tuple, dict]]:
    """Run ``seg2reg serve`` with uvicorn.run replaced; returns the calls it received."""
    import uvicorn

    calls: list[tuple[tuple, dict]] = []
    monkeypatch.setattr(uvicorn, "run", lambda *args, **kwargs: calls.append((args, kwargs)))
    options = ["--model", str(model), "--port", "8123", "--threads", "1", "--views", "2", "--plan-source", "floor"]
    options += ["--align", "off"]
    result = runner.invoke(app, ["serve", *options, *extra])
    assert result.exit_code == 0, result.output
    return calls


def test_serve_hands_its_settings_to_the_app_it_runs(
    oracle_model_path: Path, service_environment: pytest.MonkeyPatch
) -> None:
    ((args, kwargs),) = _serve(service_environment, oracle_model_path)
    # the header-read timeout and connection cap (service.connections), a class made for the settings
    assert kwargs.pop("http").__name__ == GuardedHttpTools.__name__
    assert kwargs == {
        "host": "127.0.0.1",
        "port": 8123,
        "log_level": "info",
        "timeout_keep_alive": 5,
        "timeout_graceful_shutdown": 20.0,
    }
    settings = args[0].state.settings
    assert (settings.model_path, settings.intra_op_threads) == (oracle_model_path.resolve(), 1)
    assert (settings.test_time_views, settings.plan_source, settings.align) == (2, "floor", "off")
    assert not [name for name in os.environ if name.startswith("SEG2REG_")]


def test_serve_with_several_workers_passes_its_options_through_the_environment(
    oracle_model_path: Path, service_environment: pytest.MonkeyPatch
) -> None:
    calls = _serve(service_environment, oracle_model_path, "--workers", "2")
    assert calls == [
        (
            ("seg2reg.service.rest.app:app_from_environment",),
            {
                "factory": True,
                "host": "127.0.0.1",
                "port": 8123,
                "workers": 2,
                "log_level": "info",
                "http": "seg2reg.service.rest.connections:GuardedHttpTools",
                "timeout_keep_alive": 5,
                "timeout_graceful_shutdown": 20.0,
            },
        )
    ]
    assert os.environ["SEG2REG_MODEL_PATH"] == str(oracle_model_path.resolve())
    assert os.environ["SEG2REG_INTRA_OP_THREADS"] == "1"
    assert os.environ["SEG2REG_TEST_TIME_VIEWS"] == "2"
    assert os.environ["SEG2REG_PLAN_SOURCE"] == "floor"
    assert os.environ["SEG2REG_ALIGN"] == "off"


def test_serve_refuses_a_missing_model(tmp_path: Path, service_environment: pytest.MonkeyPatch) -> None:
    result = runner.invoke(app, ["serve", "--model", str(tmp_path / "absent.onnx")])
    assert result.exit_code == 2 and "model file not found" in result.stderr


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        (
            "SEG2REG_CORS_ORIGINS",
            "https://a.example",
            "a list is JSON: SEG2REG_CORS_ORIGINS='[\"https://example.com\"]'",
        ),
        ("SEG2REG_MAX_UPLOAD_BYTES", "-5", "max_upload_bytes"),
    ],
)
def test_serve_refuses_an_environment_it_cannot_read(
    service_environment: pytest.MonkeyPatch, name: str, value: str, message: str
) -> None:
    service_environment.setenv(name, value)
    result = runner.invoke(app, ["serve"])
    assert result.exit_code == 2 and "error: invalid SEG2REG_* environment" in result.stderr
    assert message in result.stderr and "Traceback" not in result.output


def test_serve_refuses_an_unknown_view_count(service_environment: pytest.MonkeyPatch) -> None:
    result = runner.invoke(app, ["serve", "--views", "0"])
    assert result.exit_code == 2 and "'0' is not one of '1', '2', '4'" in result.stderr
    assert "SEG2REG_TEST_TIME_VIEWS" not in os.environ


def test_serve_refuses_an_unknown_plan_source(service_environment: pytest.MonkeyPatch) -> None:
    result = runner.invoke(app, ["serve", "--plan-source", "walls"])
    assert result.exit_code == 2 and "'--plan-source'" in result.stderr and "'walls'" in result.stderr
    assert "SEG2REG_PLAN_SOURCE" not in os.environ


def test_serve_refuses_an_unknown_align_mode(service_environment: pytest.MonkeyPatch) -> None:
    result = runner.invoke(app, ["serve", "--align", "sometimes"])
    assert result.exit_code == 2 and "'--align'" in result.stderr and "'sometimes'" in result.stderr
    assert "SEG2REG_ALIGN" not in os.environ


def test_serve_without_a_model_leaves_the_bundled_default(service_environment: pytest.MonkeyPatch) -> None:
    import uvicorn

    calls: list[tuple[tuple, dict]] = []
    service_environment.setattr(uvicorn, "run", lambda *args, **kwargs: calls.append((args, kwargs)))
    result = runner.invoke(app, ["serve"])
    assert result.exit_code == 0, result.output
    assert calls[0][0][0].state.settings.model_path is None
    assert "SEG2REG_MODEL_PATH" not in os.environ


@pytest.mark.parametrize(("name", "value"), [("SEG2REG_MAX_PIXELS", "lots"), ("SEG2REG_TEST_TIME_VIEWS", "3")])
def test_serve_reports_a_bad_environment(service_environment: pytest.MonkeyPatch, name: str, value: str) -> None:
    service_environment.setenv(name, value)
    result = runner.invoke(app, ["serve"])
    assert result.exit_code == 2 and "invalid SEG2REG_* environment" in result.stderr
