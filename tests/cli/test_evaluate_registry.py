"""A dataset kind registered with ``register_dataset`` reaches ``seg2reg evaluate`` and training configs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.data import registry
from seg2reg.data.registry import DatasetKind, build_dataset, directory_factory, register_dataset
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidParameterError
from tests.service.oracle_model import ORACLE_LAYOUT_HEIGHT, ORACLE_ROOM

SQUARE = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])


def _rooms(root: Path, *, image_height=None, shape: str = "oracle") -> list[LayoutSample]:
    polygon = ORACLE_ROOM if shape == "oracle" else SQUARE
    image = np.random.default_rng(0).integers(0, 256, (64, 128, 3), dtype=np.uint8)
    return [LayoutSample(image, polygon.astype(float), ORACLE_LAYOUT_HEIGHT, name=f"{root.name}-{shape}")]


@pytest.fixture()
def registered(monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setitem(registry._DATASETS, "test-rooms", registry._DATASETS["zind"])  # restored after the test
    register_dataset(DatasetKind("test-rooms", directory_factory("test-rooms", _rooms), True, "rooms of a test"))
    return "test-rooms"


@pytest.mark.parametrize("shape", ["oracle", "square"])
def test_evaluate_scores_a_registered_kind(
    registered: str, oracle_model_path: Path, tmp_path: Path, shape: str
) -> None:
    """The oracle model always predicts ORACLE_ROOM: its score is the IoU of that room with the truth."""
    report_path = tmp_path / "report.json"

    def loader(root: Path, *, image_height=None) -> list[LayoutSample]:
        return _rooms(root, shape=shape)

    register_dataset(DatasetKind(registered, directory_factory(registered, loader), True, "rooms of a test"))
    arguments = ["evaluate", "--dataset", registered, "--root", str(tmp_path), "--model", str(oracle_model_path)]
    result = CliRunner().invoke(app, [*arguments, "--json", str(report_path)])
    assert result.exit_code == 0, result.output
    report = json.loads(report_path.read_text())
    assert report["dataset"] == registered and report["n"] == 1
    truth = shapely.Polygon(ORACLE_ROOM if shape == "oracle" else SQUARE)
    expected = truth.intersection(shapely.Polygon(ORACLE_ROOM)).area / truth.union(shapely.Polygon(ORACLE_ROOM)).area
    assert report["iou_2d"] == pytest.approx(expected, abs=0.06)  # the oracle scores 0.95 on its own room


def test_a_training_config_builds_a_registered_kind(registered: str, tmp_path: Path) -> None:
    pytest.importorskip("torch", reason="training configs need the train extra")
    from seg2reg.model.training.config import TrainConfig

    config = TrainConfig.from_dict({"data": {"train": {"kind": registered, "options": {"root": str(tmp_path)}}}})
    samples = build_dataset(config.data.train.kind, config.data.train.options, 64)
    assert [s.name for s in samples] == [f"{tmp_path.name}-oracle"]


def test_only_a_bad_option_is_reported_as_one(registered: str, tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match="unexpected keyword argument 'colour'.*valid options: root, shape"):
        build_dataset(registered, {"root": str(tmp_path), "colour": 1})
    with pytest.raises(InvalidParameterError, match="needs the option 'root'"):
        build_dataset(registered, {})

    def buggy(root: Path, *, image_height=None) -> list:
        return len(None)  # a loader's own bug: TypeError from inside

    registry._DATASETS[registered] = DatasetKind(registered, directory_factory(registered, buggy), True, "buggy")
    with pytest.raises(TypeError, match="NoneType"):
        build_dataset(registered, {"root": str(tmp_path)})
