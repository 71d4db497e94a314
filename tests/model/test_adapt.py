"""``seg2reg finetune`` end to end on painted rooms: restore, train, export with provenance, score held-out rooms."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from seg2reg.data.errors import DatasetError
from seg2reg.data.labelled import labels_digest, load_labelled_dir
from seg2reg.model.onnx_restore import read_metadata
from seg2reg.model.training.adapt import CHECKPOINT_STEPS, AdaptRecipe, adapt, checkpoint_interval, file_sha256
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH, LayoutPredictor
from tests.labelled_folder import write_labelled_folder


@pytest.mark.slow
def test_finetune_exports_a_seg2reg_model_naming_its_parent_and_labels(tmp_path: Path) -> None:
    labels = write_labelled_folder(tmp_path / "labels")
    recipe = AdaptRecipe(steps=2, batch_size=2, image_height=64, holdout_fraction=0.25, workers=0, warmup_steps=1)
    result = adapt(labels, tmp_path / "run", recipe, show_progress=False)
    assert result.n_train == 3 and result.train.step == 2
    metadata = read_metadata(result.model_path)
    assert (metadata.input_height, metadata.backbone) == (64, "efficientnet_lite2")
    provenance = metadata.training["train_config"]["provenance"]
    assert str(tmp_path) not in json.dumps(metadata.training)  # no local folder travels with the model
    assert metadata.training["train_config"]["init_checkpoint"] == "parent.pt"
    assert provenance["parent_model"] == read_metadata(BUNDLED_MODEL_PATH).name
    assert provenance["parent_sha256"] == file_sha256(BUNDLED_MODEL_PATH)
    # The labelled set is the whole folder, the held-out room included: one identity whatever the split.
    assert provenance["labels_sha256"] == labels_digest(load_labelled_dir(labels)) == result.labels_sha256
    assert (provenance["n_labelled"], provenance["n_trained"]) == (4, 3)
    assert result.holdout["parent"]["n"] == result.holdout["finetuned"]["n"] == 1
    assert 0.0 <= result.holdout["finetuned"]["iou_2d"] <= 1.0
    for role in ("parent", "finetuned"):  # the reports `seg2reg compare` pairs
        report = json.loads((tmp_path / "run" / f"holdout-{role}.json").read_text())
        assert report["n"] == 1 and report["iou_2d"] == pytest.approx(result.holdout[role]["iou_2d"])
        held_out = load_labelled_dir(labels, split="holdout", holdout_fraction=0.25)
        assert [sample["name"] for sample in report["samples"]] == [sample.name for sample in held_out]
    assert LayoutPredictor(result.model_path).metadata.name.endswith("-finetuned")


def test_a_bad_label_stops_before_anything_is_written(tmp_path: Path) -> None:
    labels = write_labelled_folder(tmp_path / "labels", n=2)
    label = labels / "room1" / "pano.json"
    document = json.loads(label.read_text())
    document["floor_polygon"] = document["floor_polygon"][::-1]
    label.write_text(json.dumps(document))
    with pytest.raises(DatasetError, match="clockwise"):
        adapt(labels, tmp_path / "run", AdaptRecipe(steps=1), show_progress=False)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_failed_export_names_the_kept_weights(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from seg2reg.model.onnx_file import ExportError
    from seg2reg.model.training import adapt as adapt_module

    def failing_export(*args: object, **kwargs: object) -> None:
        raise ExportError("parity check failed, nothing written")

    monkeypatch.setattr(adapt_module, "export_onnx", failing_export)
    labels = write_labelled_folder(tmp_path / "labels", n=2)
    recipe = AdaptRecipe(steps=1, batch_size=2, image_height=64, workers=0, warmup_steps=1)
    with pytest.raises(ExportError, match="parity check failed") as raised:
        adapt(labels, tmp_path / "run", recipe, show_progress=False)
    last = tmp_path / "run" / "last.pt"
    assert f"kept in {last}" in raised.value.message and last.is_file()
    assert not (tmp_path / "run" / "model.onnx").exists()


@pytest.mark.parametrize(
    ("steps", "interval", "trained"), [(1, 1, 1), (25, 25, 25), (30, 15, 30), (37, 19, 38), (300, 25, 300)]
)
def test_the_budget_is_cut_into_equal_checkpoints_of_at_most_25_steps(steps: int, interval: int, trained: int) -> None:
    assert checkpoint_interval(steps) == interval
    assert AdaptRecipe(steps=steps).training_steps == trained
    assert trained - steps < math.ceil(steps / CHECKPOINT_STEPS)  # at most one step more per checkpoint


def test_the_schedule_scales_with_the_learning_rate_and_the_budget() -> None:
    assert AdaptRecipe().end_lr == pytest.approx(1e-5) and AdaptRecipe().warmup == 20  # the measured recipe
    assert AdaptRecipe(lr=1e-6).end_lr == pytest.approx(5e-8)
    assert AdaptRecipe(steps=10).warmup == 1 and AdaptRecipe(steps=150).warmup == 15
    for bad in ({"lr": 0.0}, {"lr": float("nan")}, {"lr": 1e-4, "min_lr": 2e-4}):
        with pytest.raises(InvalidParameterError, match="lr"):
            AdaptRecipe(**bad)
    with pytest.raises(InvalidParameterError, match="seed must be ≥ 0"):  # it was a traceback in the loader
        AdaptRecipe(seed=-1)


def test_a_damaged_run_file_or_parent_checkpoint_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    """``--resume`` read run.json with a bare json.loads and parent.pt with a raw torch.load: a damaged
    file was a JSONDecodeError or a PytorchStreamReader traceback."""
    from seg2reg.model.checkpoint import InvalidCheckpointError
    from seg2reg.model.training.adapt import PARENT_CHECKPOINT, RUN_FILE, SavedRun, _start

    (tmp_path / RUN_FILE).write_text('{"labels": "x", "par')
    with pytest.raises(InvalidParameterError, match="not the run file finetune wrote"):
        SavedRun.read(tmp_path)
    (tmp_path / RUN_FILE).write_text('{"labels": "x"}')
    with pytest.raises(InvalidParameterError, match="not the run file finetune wrote"):
        SavedRun.read(tmp_path)
    (tmp_path / PARENT_CHECKPOINT).write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InvalidCheckpointError):
        _start(tmp_path, BUNDLED_MODEL_PATH, resume=True)
