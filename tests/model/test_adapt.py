"""``seg2reg finetune`` end to end on painted rooms: restore, train, export with provenance, score held-out rooms."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

torch = pytest.importorskip("torch")

from seg2reg.data.errors import DatasetError
from seg2reg.data.labelled import labels_digest, load_labelled_dir
from seg2reg.data.painted import PaintedRooms
from seg2reg.model.onnx_restore import read_metadata
from seg2reg.model.training.adapt import AdaptRecipe, adapt, file_sha256
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH, LayoutPredictor


def _labelled_folder(root: Path, n: int = 4) -> Path:
    for index, sample in enumerate(PaintedRooms(n, seed=11, height=64)):
        room = root / f"room{index}"
        room.mkdir(parents=True)
        cv2.imwrite(str(room / "pano.png"), sample.image[..., ::-1])
        document = {
            "floor_polygon": sample.floor_polygon.tolist(),
            "layout_height": sample.layout_height,
            "camera_height": 1.6,
            "source": "edited",
        }
        (room / "pano.json").write_text(json.dumps(document))
    return root


@pytest.mark.slow
def test_finetune_exports_a_seg2reg_model_naming_its_parent_and_labels(tmp_path: Path) -> None:
    labels = _labelled_folder(tmp_path / "labels")
    recipe = AdaptRecipe(steps=2, batch_size=2, image_height=64, holdout_fraction=0.25, workers=0, warmup_steps=1)
    result = adapt(labels, tmp_path / "run", recipe, show_progress=False)
    assert result.n_train == 3 and result.train.step == 2
    metadata = read_metadata(result.model_path)
    assert (metadata.input_height, metadata.backbone) == (64, "efficientnet_lite2")
    provenance = metadata.training["train_config"]["provenance"]
    assert provenance["parent_model"] == read_metadata(BUNDLED_MODEL_PATH).name
    assert provenance["parent_sha256"] == file_sha256(BUNDLED_MODEL_PATH)
    training = load_labelled_dir(labels, split="train", holdout_fraction=0.25)
    assert provenance["labels_sha256"] == labels_digest(training) == result.labels_sha256
    assert result.holdout["parent"]["n"] == result.holdout["finetuned"]["n"] == 1
    assert 0.0 <= result.holdout["finetuned"]["iou_2d"] <= 1.0
    assert LayoutPredictor(result.model_path).metadata.name.endswith("-finetuned")


def test_a_bad_label_stops_before_anything_is_written(tmp_path: Path) -> None:
    labels = _labelled_folder(tmp_path / "labels", n=2)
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
    labels = _labelled_folder(tmp_path / "labels", n=2)
    recipe = AdaptRecipe(steps=1, batch_size=2, image_height=64, workers=0, warmup_steps=1)
    with pytest.raises(ExportError, match="parity check failed") as raised:
        adapt(labels, tmp_path / "run", recipe, show_progress=False)
    last = tmp_path / "run" / "last.pt"
    assert f"kept in {last}" in raised.value.message and last.is_file()
    assert not (tmp_path / "run" / "model.onnx").exists()
