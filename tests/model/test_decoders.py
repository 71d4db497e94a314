"""The baseline decoders in torch: geometry twins against NumPy, targets of a known room, heads,
losses at and away from the truth, a few training steps, the trainer and the config."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth import generate_sample
from seg2reg.model import decoders, render
from seg2reg.model.checkpoint import load_checkpoint
from seg2reg.model.decoders.horizonnet import horizonnet_losses, target_latitudes
from seg2reg.model.decoders.led2 import led2_losses
from seg2reg.model.network import DensityNetConfig, build_network
from seg2reg.model.training import state, trainer
from seg2reg.model.training.config import TrainConfig, load_config, save_config
from seg2reg.model.training.data import TrainingItem, collate, prepare_targets
from seg2reg.service.core import decoders as runtime
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import boundary, equirect, layout_maps

pytestmark = [pytest.mark.torch, pytest.mark.usefixtures("one_torch_thread")]

REPO = Path(__file__).resolve().parents[2]
BOX = np.array([[-2.0, -1.5], [2.5, -1.5], [2.5, 3.0], [-2.0, 3.0]])
BOX_HEIGHT = 2.7
BASELINES = ("horizonnet", "led2")


def _box_batch(width: int = 128) -> Any:
    image = np.zeros((width // 2, width, 3), dtype=np.uint8)
    sample = LayoutSample(image=image, floor_polygon=BOX, layout_height=BOX_HEIGHT, name="box")
    targets = prepare_targets(sample, 0, width, np.random.default_rng(0), corner_map=True)
    return collate([TrainingItem(sample, targets)])


def test_torch_geometry_twins_match_numpy_in_float64() -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 9.0, size=(3, 64))
    height = rng.uniform(1.8, 4.0, size=3)
    v = equirect.row_to_v(np.arange(32), 32)
    for numpy_v, torch_v in zip(
        boundary.boundary_latitudes(depth, height),
        render.boundary_latitudes(torch.from_numpy(depth), torch.from_numpy(height)),
    ):
        np.testing.assert_allclose(torch_v.numpy(), numpy_v, rtol=1e-13, atol=1e-15)
    r, h = torch.from_numpy(depth).requires_grad_(), torch.from_numpy(height).requires_grad_()
    rendered = render.column_layout_depth(r, h, torch.from_numpy(v))
    np.testing.assert_allclose(rendered.detach().numpy(), boundary.column_layout_depth(depth, height, v), rtol=1e-13)
    rendered.sum().backward()
    assert torch.isfinite(r.grad).all() and (r.grad > 0).any() and (h.grad > 0).all()


def test_targets_of_a_box_room_are_its_hand_computed_boundaries_and_corners() -> None:
    batch = _box_batch()
    targets = batch.targets
    assert targets.layout_height.tolist() == [pytest.approx(BOX_HEIGHT)]
    u = equirect.col_to_u(np.arange(128), 128)
    # Column 96 looks at the wall x = 2.5: r = 2.5 / sin u, v_f = atan(1.6 / r), v_c = −atan(1.1 / r).
    r = 2.5 / math.sin(u[96])
    latitudes = target_latitudes(targets)[0]
    assert latitudes[1, 96].item() == pytest.approx(math.atan(1.6 / r), rel=1e-6)
    assert latitudes[0, 96].item() == pytest.approx(-math.atan((BOX_HEIGHT - 1.6) / r), rel=1e-6)
    corners = targets.corner_map[0].numpy()
    corner_cols = equirect.u_to_col(np.arctan2(BOX[:, 0], BOX[:, 1]), 128)
    for column in corner_cols:
        nearest = int(round(column)) % 128
        assert corners[nearest] == pytest.approx(0.96 ** (abs(nearest - column) * 8), rel=1e-5)
    assert corners.min() < 0.01  # far from every corner
    # Without the corner map (Seg2Reg's pipeline) nothing else changes.
    plain = prepare_targets(batch.samples[0], 0, 128, np.random.default_rng(0))
    assert plain.corner_map is None and plain.layout_height == pytest.approx(BOX_HEIGHT)


def test_losses_vanish_at_the_truth_and_grow_away_from_it() -> None:
    targets = _box_batch().targets
    truth_latitudes = target_latitudes(targets)
    logit = torch.logit(targets.corner_map.clamp(1e-6, 1 - 1e-6))[:, None]
    exact = horizonnet_losses((truth_latitudes, logit), targets)
    assert exact.boundary.item() == pytest.approx(0.0, abs=1e-7)
    worse = horizonnet_losses((truth_latitudes + 0.05, logit), targets)
    assert worse.boundary.item() == pytest.approx(0.05, rel=1e-5) and worse.corner.item() == exact.corner.item()
    depth = targets.floor_depth[:, None].clone()
    height = targets.layout_height[:, None].clone()
    assert led2_losses((depth, height), targets).layout_depth.item() == pytest.approx(0.0, abs=1e-6)
    far, tall = (depth * 1.1).requires_grad_(), (height + 0.2).requires_grad_()
    moved = led2_losses((far, tall), targets)
    assert moved.layout_depth.item() > 0.05 and moved.boundary.item() > 0
    moved.total.backward()
    assert far.grad.abs().sum() > 0 and tall.grad.abs().sum() > 0


@pytest.mark.parametrize("decoder", BASELINES)
def test_a_baseline_head_learns_one_room_in_a_few_steps(decoder: str) -> None:
    torch.manual_seed(0)
    config = DensityNetConfig(backbone="resnet18", input_height=64, input_width=128, decoder=decoder, column_dim=32)
    network = build_network(config).train()
    sample = generate_sample(3, 64, 128)
    batch = collate([TrainingItem(sample, prepare_targets(sample, 0, 128, np.random.default_rng(0), True))])
    images = network.normalize(batch.images)
    outputs = network(images)
    if decoder == "horizonnet":
        assert [tuple(o.shape) for o in outputs] == [(1, 2, 128), (1, 1, 128)]
    else:
        assert [tuple(o.shape) for o in outputs] == [(1, 1, 128), (1, 1)]
        assert (outputs[0] > 0).all() and (outputs[1] > 1.6).all()
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    history = []
    for _ in range(6):
        result = decoders.decoder_losses(decoder, network(images), batch.targets)
        optimizer.zero_grad()
        result.total.backward()
        optimizer.step()
        history.append(result.total.item())
    assert history[-1] < 0.7 * history[0], history
    with pytest.raises(ValueError, match="64-row inputs only"):
        network(torch.zeros(1, 3, 96, 192))


@pytest.mark.parametrize("decoder", list(decoders.DECODERS))
def test_every_training_decoder_returns_its_runtime_twins_outputs(decoder: str) -> None:
    assert list(decoders.DECODERS) == list(runtime.DECODERS)
    config = DensityNetConfig(backbone="resnet18", input_height=64, input_width=128, decoder=decoder, column_dim=32)
    with torch.no_grad():
        outputs = build_network(config).eval()(torch.zeros(2, 3, 64, 128))
    found = decoders.numpy_outputs(decoder, outputs, 1)
    expected = {"map": (64, 128), "columns": (None, 128), "scalar": (None,)}
    for spec in runtime.DECODERS[decoder].outputs:
        shape = tuple(spec.channels if size is None else size for size in expected[spec.kind])
        assert found[spec.name].shape == shape and found[spec.name].dtype == np.float64
    assert list(found) == list(runtime.DECODERS[decoder].output_names)
    with pytest.raises(InvalidParameterError, match="unknown decoder 'lstm'"):
        decoders.DECODERS.lookup("lstm")


def _config(decoder: str, **overrides: Any) -> TrainConfig:
    data: dict[str, Any] = {
        "model": {"backbone": "resnet18", "input_height": 64, "input_width": 128, "decoder": decoder, "column_dim": 32},
        "data": {"train": {"kind": "painted", "options": {"n": 4, "seed": 0}}, "val": {"kind": "painted"}},
        "optim": {"lr": 1e-3},
        "schedule": {"epochs": 1, "iterations_per_epoch": 2, "batch_size": 2, "swa_fraction": 0.0, "log_every": 1},
        "rendering": {"n_secondary": 4, "secondary_rays": 32, "n_samples": 128},
        "device": "cpu",
    }
    data["data"]["val"]["options"] = {"n": 2, "seed": 7}
    data.update(overrides)
    return TrainConfig.from_dict(data)


@pytest.mark.parametrize("decoder", BASELINES)
def test_the_trainer_trains_and_validates_a_baseline(tmp_path: Path, decoder: str) -> None:
    result = trainer.train(_config(decoder), tmp_path / "run", show_progress=False)
    lines = [json.loads(line) for line in (tmp_path / "run" / state.LOG_FILE).read_text().splitlines()]
    train_lines = [line for line in lines if line["event"] == "train"]
    term = "loss_corner" if decoder == "horizonnet" else "loss_layout_depth"
    assert len(train_lines) == 2 and all(term in line for line in train_lines)
    assert {"val_iou_2d", "val_iou_3d", "val_invalid", f"val_{term}"} <= set(result.metrics)
    assert result.metrics["val_images"] == 2.0 and 0.0 <= result.metrics["val_iou_2d"] <= 1.0
    checkpoint = load_checkpoint(result.checkpoint)
    assert checkpoint.model_config.decoder == decoder
    assert type(checkpoint.build_model().head).__name__ == type(build_network(checkpoint.model_config).head).__name__


def test_the_decoder_key_round_trips_and_defaults_to_seg2reg(tmp_path: Path) -> None:
    config = _config("horizonnet", loss={"boundary": 2.0, "corner": 0.5})
    assert load_config(save_config(config, tmp_path / "c.yaml")) == config
    assert TrainConfig.from_dict(config.to_dict()).model.decoder == "horizonnet"
    assert config.loss.boundary == 2.0 and config.loss.primary == 1.0
    assert TrainConfig.from_dict({}).model.decoder == "seg2reg"
    legacy = {key: value for key, value in DensityNetConfig().to_dict().items() if key not in ("decoder", "column_dim")}
    assert DensityNetConfig.from_dict(legacy) == DensityNetConfig()
    for model, message in (({"decoder": "lstm"}, "unknown decoder"), ({"column_dim": 12}, "multiple of 8")):
        with pytest.raises(InvalidParameterError, match=message):
            TrainConfig.from_dict({"model": model})


def test_the_committed_baseline_configs_differ_from_the_reference_in_the_decoder_only() -> None:
    reference = load_config(REPO / "configs" / "candidates" / "pretrained" / "lite2-128.yaml").to_dict()
    for decoder in BASELINES:
        config = load_config(REPO / "configs" / "candidates" / "decoders" / f"{decoder}-lite2-128.yaml").to_dict()
        assert config["model"].pop("decoder") == decoder
        reference_model = dict(reference["model"])
        reference_model.pop("decoder")
        assert config == {**reference, "model": reference_model}


def test_layout_maps_and_targets_share_one_floor_depth() -> None:
    targets = _box_batch().targets
    np.testing.assert_allclose(
        targets.floor_depth[0].numpy(), layout_maps.column_wall_distances(BOX, 128).astype(np.float32), rtol=1e-6
    )
