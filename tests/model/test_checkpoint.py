"""Checkpoint round trip, SWA preference, and refusal of non-weights-only or foreign files."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from seg2reg.model.checkpoint import (  # noqa: E402
    CHECKPOINT_FORMAT,
    InvalidCheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from seg2reg.model.network import DensityNet, DensityNetConfig  # noqa: E402

pytestmark = pytest.mark.torch

CONFIG = DensityNetConfig(backbone="resnet18", head_dim=8, head_stride=4, input_height=64, input_width=128)


class _Pickled:
    """An arbitrary class: weights_only loading must refuse to unpickle it."""


def _save(path: Path, model: DensityNet, **overrides) -> Path:
    arguments = dict(
        model_config=CONFIG,
        state_dict=model.state_dict(),
        train_config={"lr": 1e-4, "epochs": 3, "data": {"root": "x"}},
        epoch=2,
        step=40,
        metrics={"val_iou_2d": 0.5},
    )
    arguments.update(overrides)
    return save_checkpoint(path, **arguments)


def test_round_trip_restores_config_fields_and_identical_outputs(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = DensityNet(CONFIG).eval()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    path = _save(tmp_path / "run" / "last.pt", model, optimizer_state=optimizer.state_dict(), extra={"seed": 7})
    checkpoint = load_checkpoint(path)
    assert checkpoint.model_config == CONFIG
    assert (checkpoint.epoch, checkpoint.step) == (2, 40)
    assert checkpoint.metrics == {"val_iou_2d": 0.5}
    assert checkpoint.train_config["data"] == {"root": "x"}
    assert checkpoint.extra == {"seed": 7}
    assert checkpoint.optimizer_state["param_groups"][0]["lr"] == 1e-4
    x = torch.randn(1, 3, 64, 128)
    rebuilt = checkpoint.build_model()
    assert not rebuilt.training
    torch.testing.assert_close(rebuilt(x), model(x), rtol=0, atol=0)
    assert list(tmp_path.joinpath("run").iterdir()) == [path]  # no temporary file left behind


def test_build_model_prefers_swa_weights_and_accepts_averaged_model_keys(tmp_path: Path) -> None:
    model = DensityNet(CONFIG).eval()
    averaged = torch.optim.swa_utils.AveragedModel(model)
    with torch.no_grad():
        for parameter in averaged.module.parameters():
            parameter.add_(1.0)
    path = _save(tmp_path / "swa.pt", model, swa_state_dict=averaged.state_dict())
    checkpoint = load_checkpoint(path)
    swa_model = checkpoint.build_model(prefer_swa=True)
    plain_model = checkpoint.build_model(prefer_swa=False)
    weight = "head.classifier.bias"
    assert swa_model.state_dict()[weight].item() == pytest.approx(model.state_dict()[weight].item() + 1.0)
    assert plain_model.state_dict()[weight].item() == pytest.approx(model.state_dict()[weight].item())


def test_pickled_object_is_refused_by_weights_only_loading(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "payload": _Pickled()}, path)
    with pytest.raises(InvalidCheckpointError, match="weights-only"):
        load_checkpoint(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ({"format": "other-1"}, "unsupported checkpoint format"),
        ({"format": CHECKPOINT_FORMAT, "state_dict": {}}, "lacks keys: model_config"),
        ([1, 2, 3], "top level is list"),
    ],
)
def test_foreign_files_are_refused_with_a_reason(tmp_path: Path, content, message: str) -> None:
    path = tmp_path / "foreign.pt"
    torch.save(content, path)
    with pytest.raises(InvalidCheckpointError, match=message):
        load_checkpoint(path)


def test_a_damaged_archive_is_refused_in_one_line(tmp_path: Path) -> None:
    path = _save(tmp_path / "ok.pt", DensityNet(CONFIG))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] + bytes(len(data) - len(data) // 2))
    with pytest.raises(InvalidCheckpointError) as raised:
        load_checkpoint(path)
    assert "\n" not in raised.value.message and str(path) in raised.value.message


def test_missing_file_and_bad_model_config_are_typed_errors(tmp_path: Path) -> None:
    with pytest.raises(InvalidCheckpointError, match="not found"):
        load_checkpoint(tmp_path / "absent.pt")
    model = DensityNet(CONFIG)
    path = _save(tmp_path / "ok.pt", model)
    payload = torch.load(path, weights_only=True)
    payload["model_config"]["backbone"] = "vgg16"
    torch.save(payload, path)
    with pytest.raises(InvalidCheckpointError, match="unknown backbone 'vgg16'"):
        load_checkpoint(path)


@pytest.mark.parametrize(
    ("field", "value"),
    [("epoch", "x"), ("step", True), ("state_dict", None), ("state_dict", {"w": 1.0}), ("metrics", [1])],
)
def test_a_hand_edited_field_of_the_wrong_kind_is_refused_by_name(tmp_path: Path, field: str, value: object) -> None:
    """``epoch: 'x'`` was a ValueError from int(), ``state_dict: None`` a TypeError in the model build."""
    path = _save(tmp_path / "ok.pt", DensityNet(CONFIG))
    payload = torch.load(path, weights_only=True)
    payload[field] = value
    torch.save(payload, path)
    with pytest.raises(InvalidCheckpointError, match=f"fields of the wrong kind: {field}$"):
        load_checkpoint(path)


def test_weights_not_matching_the_config_are_reported(tmp_path: Path) -> None:
    model = DensityNet(CONFIG)
    state = model.state_dict()
    state.pop("head.classifier.bias")
    checkpoint = load_checkpoint(_save(tmp_path / "bad.pt", model, state_dict=state))
    with pytest.raises(InvalidCheckpointError, match="head.classifier.bias"):
        checkpoint.build_model()


def test_config_validation_rejects_bad_sizes_and_round_trips_through_a_dict() -> None:
    with pytest.raises(ValueError, match="multiple of 32"):
        DensityNetConfig(input_height=100, input_width=200)
    with pytest.raises(ValueError, match="H×2H"):
        DensityNetConfig(input_height=64, input_width=64)
    with pytest.raises(ValueError, match="head_stride"):
        DensityNetConfig(head_stride=3)
    with pytest.raises(ValueError, match="unknown DensityNetConfig keys: colour"):
        DensityNetConfig.from_dict({"colour": 1})
    assert DensityNetConfig.from_dict(CONFIG.to_dict()) == CONFIG
