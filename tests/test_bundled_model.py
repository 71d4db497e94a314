"""The default model shipped inside the package works offline on the shipped example."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.data.synth import load_sample
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH, LayoutPredictor
from tests.bundled import BUNDLED_MODEL_NAME, EXAMPLE_IMAGE, EXAMPLE_LABEL

MAX_MODEL_MB = 30
MIN_EXAMPLE_IOU = 0.82
"""Regression floor for the bundled model on the example room (measured: 0.889)."""


@pytest.fixture(scope="module")
def predictor() -> LayoutPredictor:
    return LayoutPredictor(intra_op_threads=2)


def test_the_bundled_model_is_inside_the_package_and_small() -> None:
    assert BUNDLED_MODEL_PATH.is_file()
    assert BUNDLED_MODEL_PATH.stat().st_size <= MAX_MODEL_MB * 1024 * 1024


def test_the_bundled_model_declares_itself(predictor: LayoutPredictor) -> None:
    assert predictor.model_path == BUNDLED_MODEL_PATH
    assert predictor.metadata.name == BUNDLED_MODEL_NAME
    assert predictor.metadata.input_width == 2 * predictor.metadata.input_height


def test_the_example_room_is_reconstructed(predictor: LayoutPredictor) -> None:
    truth = load_sample(EXAMPLE_LABEL)
    layout = predictor.predict(EXAMPLE_IMAGE)  # the default 1.6 m camera: canonical units are metres
    assert iou_2d(layout.floor_polygon, truth.floor_polygon) >= MIN_EXAMPLE_IOU
    assert layout.layout_height == pytest.approx(truth.layout_height, rel=0.1)


def test_the_quickstart_command_writes_the_layout(tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    result = CliRunner().invoke(app, ["predict", str(EXAMPLE_IMAGE), "--out", str(out)])
    assert result.exit_code == 0, result.output
    document = json.loads(out.read_text())
    assert document["model"]["name"] == BUNDLED_MODEL_NAME
    assert 4 <= document["num_corners"] <= 40 and document["layout_height"] > 1.6
