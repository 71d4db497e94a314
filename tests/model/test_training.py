"""Training: config files, data targets, overfitting two rooms, resume, DDP (gloo, world size 1), CLI."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.data import registry
from seg2reg.data.painted import PaintedRooms
from seg2reg.model import decoders, losses
from seg2reg.model.checkpoint import load_checkpoint
from seg2reg.model.network import build_network
from seg2reg.model.training import state, trainer
from seg2reg.model.training.config import TrainConfig, load_config, save_config
from seg2reg.model.training.data import LayoutTrainingSet, build_augmentation, collate, prepare_targets
from seg2reg.model.training.validation import layout_scores
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.polygon import points_in_polygon

pytestmark = [pytest.mark.torch, pytest.mark.usefixtures("one_torch_thread")]


REPO = Path(__file__).resolve().parents[2]


def _config(**overrides: Any) -> TrainConfig:
    data: dict[str, Any] = {
        "model": {"backbone": "resnet18", "head_dim": 16, "input_height": 64, "input_width": 128},
        "data": {"train": {"kind": "painted", "options": {"n": 4, "seed": 0}}},
        "optim": {"lr": 1e-3},
        "schedule": {"epochs": 2, "iterations_per_epoch": 2, "batch_size": 2, "swa_fraction": 0.5, "log_every": 1},
        "rendering": {"n_secondary": 4, "secondary_rays": 32, "n_samples": 128},
        "device": "cpu",
    }
    data.update(overrides)
    return TrainConfig.from_dict(data)


def test_tiny_config_round_trips_through_yaml(tmp_path: Path) -> None:
    config = load_config(REPO / "configs" / "tiny.yaml")
    assert config.model.backbone == "resnet18" and config.rendering.secondary_rays == 64
    assert config.loss == losses.LossWeights(1.0, 0.1, 1.0) and config.optim.lr == 1e-3
    assert load_config(save_config(config, tmp_path / "again.yaml")) == config
    assert TrainConfig.from_dict({}) == TrainConfig()


@pytest.mark.parametrize(
    "text, message",
    [
        ("schedule: {epoch: 3}", "unknown keys epoch"),
        ("optim: {lr: fast}", "optim.lr must be float"),
        ("schedule: {swa_fraction: 1.5}", "swa_fraction"),
        ("model: {backbone: vgg}", "unknown backbone"),
        ("- a list", "must be a mapping"),
        ("optim: {lr_schedule: step}", "constant or cosine"),
        ("optim: {lr: 0.001, min_lr: 0.01}", "min_lr"),
        ("{backbone_weights: a.pth, init_checkpoint: b.pt}", "exclude each other"),
        ("precision: fp16", "fp32 or bf16"),
        ("seed: -1", "seed must be ≥ 0"),
        ("optim: {betas: [2.0, -1]}", "betas must be two numbers"),
        ("optim: {betas: [0.9]}", "betas must be two numbers"),
        ("optim: {weight_decay: -1.0}", "weight_decay must be ≥ 0"),
        ("optim: {lr: .inf}", "optim.lr must be finite"),
        ("rendering: {far: .inf}", "rendering.far must be finite"),
        ("loss: {primary: .inf}", "loss.primary must be finite"),
        ("model: {std: [.nan, .nan, .nan]}", "model.std must be finite"),
        ("schedule: {iterations_per_epoch: 0}", "iterations_per_epoch must be ≥ 1"),
        ("rendering: {secondary_rays: 0}", "secondary_rays must be ≥ 1"),
        ("seed: 1\nseed: 2", "key seed given twice"),
    ],
)
def test_bad_configs_raise_invalid_parameter(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidParameterError, match=message):
        load_config(path)


def test_a_config_that_is_not_utf8_text_says_so(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x80")
    with pytest.raises(InvalidParameterError, match="not UTF-8 text"):
        load_config(path)


def test_unknown_dataset_kind_lists_the_valid_ones() -> None:
    with pytest.raises(
        InvalidParameterError, match="generator, horizonnet, labelled, mixture, mp3d-json, painted, synthetic, zind"
    ):
        registry.build_dataset("nope", {}, 64)
    with pytest.raises(InvalidParameterError, match="unknown options"):
        registry.build_dataset("painted", {"m": 1}, 64)


def test_augmentation_chain_is_deterministic_per_item() -> None:
    config = _config(
        augment={
            "layout_warp": {"stretch_probability": 1.0},
            "luminance_jitter": {},
            "randaugment": {"n_ops": 2, "magnitude": 5},
        }
    )
    chain = build_augmentation(config.augment)
    assert chain is not None and len(chain.steps) == 3
    dataset = LayoutTrainingSet(PaintedRooms(2, seed=0, height=32), 32, 2, 8, seed=0, augment=chain)
    first, again = dataset[1], dataset[1]
    np.testing.assert_array_equal(first.sample.image, again.sample.image)
    assert not np.array_equal(first.sample.image, PaintedRooms(2, seed=0, height=32)[1].image)
    dataset.set_epoch(1)
    assert not np.array_equal(dataset[1].sample.floor_polygon, first.sample.floor_polygon)
    assert build_augmentation(_config().augment) is None
    with pytest.raises(InvalidParameterError, match="augment.randaugment"):
        build_augmentation(_config(augment={"randaugment": {"strength": 3}}).augment)


def test_epochs_of_a_virtual_length_walk_through_the_source() -> None:
    source = PaintedRooms(10, seed=0, height=32)
    dataset = LayoutTrainingSet(source, 32, 2, 8, seed=0, length=4)
    names = {sample.name: k for k, sample in enumerate(source)}
    read = []
    for epoch in range(3):
        dataset.set_epoch(epoch)
        read.append([names[dataset[i].sample.name] for i in range(len(dataset))])
    assert read == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 0, 1]]


def test_targets_of_a_sample() -> None:
    sample = PaintedRooms(1, seed=5, height=32)[0]
    targets = prepare_targets(sample, 16, 8, np.random.default_rng(1))
    assert points_in_polygon(targets.camera_origins, sample.floor_polygon).all()
    assert targets.exterior_mask.shape == (32, 64) and targets.secondary_depth.shape == (16, 8)
    # Every secondary ray ends on the polygon boundary: the point just before is inside, just after outside.
    directions = np.stack(
        [np.sin((np.arange(8) + 0.5) / 8 * 2 * np.pi - np.pi), np.cos((np.arange(8) + 0.5) / 8 * 2 * np.pi - np.pi)],
        axis=-1,
    )
    for scale, inside in ((0.999, True), (1.001, False)):
        ends = targets.camera_origins[:, None] + directions[None] * (targets.secondary_depth[..., None] * scale)
        assert (points_in_polygon(ends, sample.floor_polygon) == inside).mean() > 0.97
    again = prepare_targets(sample, 16, 8, np.random.default_rng(1))
    np.testing.assert_array_equal(again.camera_origins, targets.camera_origins)


def test_overfitting_two_rooms_halves_the_loss_and_raises_the_iou() -> None:
    """16 Adam steps on two painted rooms (64×128, ResNet-18)."""
    torch.manual_seed(0)
    config = _config()
    network = build_network(config.model)
    optimizer = torch.optim.Adam(network.parameters(), lr=2e-3)
    dataset = LayoutTrainingSet(PaintedRooms(2, seed=11, height=64), 64, 4, 64, seed=0)
    batch = collate([dataset[0], dataset[1]])
    settings = losses.RenderingSettings(n_samples=256)
    images = network.normalize(batch.images)

    def mean_iou() -> float:
        # Batch-statistics BatchNorm: the function the loss optimised (16 steps leave running stats unsettled).
        with torch.no_grad():
            logits = network(images)[:, 0].double().numpy()
        return float(np.mean([layout_scores(lg, s)[0] for lg, s in zip(logits, batch.samples)]))

    iou_before = mean_iou()
    history = []
    for _ in range(16):
        result = losses.seg2reg_losses(network(images), batch.targets, settings=settings)
        optimizer.zero_grad()
        result.total.backward()
        optimizer.step()
        history.append(float(result.total.detach()))
    assert history[-1] <= 0.5 * history[0]
    assert mean_iou() > iou_before + 0.3


def _interrupt_at_step(monkeypatch: pytest.MonkeyPatch, at_step: int) -> None:
    """Make the trainer receive SIGTERM during step ``at_step`` (1-based)."""
    original, calls = trainer._Trainer._step, []

    def step(self: Any, batch: Any, index: int) -> dict[str, float]:
        calls.append(1)
        if len(calls) == at_step:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, batch, index)

    monkeypatch.setattr(trainer._Trainer, "_step", step)


def test_interrupted_and_resumed_training_equals_an_uninterrupted_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = _config(optim={"lr": 1e-3, "lr_schedule": "cosine", "min_lr": 1e-4})
    straight = trainer.train(config, tmp_path / "straight", show_progress=False)
    assert straight.epochs == 2 and straight.step == 4

    with monkeypatch.context() as patch:
        _interrupt_at_step(patch, 3)
        with pytest.raises(trainer.TrainingInterrupted, match="--resume"):
            trainer.train(config, tmp_path / "resumed", show_progress=False)
    interrupted = load_checkpoint(tmp_path / "resumed" / state.LAST_CHECKPOINT)
    assert (interrupted.step, interrupted.extra["next_epoch"], interrupted.extra["next_batch"]) == (3, 1, 1)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

    with pytest.raises(InvalidParameterError, match="already holds a run"):
        trainer.train(config, tmp_path / "resumed", show_progress=False)
    with pytest.raises(InvalidParameterError, match="optim"):
        trainer.train(_config(optim={"lr": 5e-4}), tmp_path / "resumed", resume=True, show_progress=False)
    resumed = trainer.train(config, tmp_path / "resumed", resume=True, show_progress=False)
    assert resumed.step == 4

    a, b = load_checkpoint(straight.checkpoint), load_checkpoint(resumed.checkpoint)
    assert a.swa_state_dict is not None and b.swa_state_dict is not None
    for name, tensor in a.state_dict.items():
        torch.testing.assert_close(b.state_dict[name], tensor, rtol=0, atol=1e-6, msg=name)
    for name, tensor in a.swa_state_dict.items():
        torch.testing.assert_close(b.swa_state_dict[name], tensor, rtol=0, atol=1e-6, msg=name)
    events = [json.loads(line)["event"] for line in (tmp_path / "resumed" / state.LOG_FILE).read_text().splitlines()]
    assert events.count("interrupted") == 1 and events.count("resume") == 1 and events.count("swa_batchnorm") == 1
    assert sorted(p.name for p in (tmp_path / "straight").glob("epoch-*.pt")) == ["epoch-0001.pt", "epoch-0002.pt"]
    assert load_config(tmp_path / "straight" / state.CONFIG_FILE) == config


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_world_size_one_on_gloo(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for key, value in {
        "RANK": "0",
        "WORLD_SIZE": "1",
        "LOCAL_RANK": "0",
        "MASTER_ADDR": "127.0.0.1",
        "MASTER_PORT": str(_free_port()),
    }.items():
        monkeypatch.setenv(key, value)
    config = _config(
        schedule={"epochs": 1, "iterations_per_epoch": 1, "batch_size": 2, "swa_fraction": 0.0},
        data={
            "train": {"kind": "painted", "options": {"n": 2}},
            "val": {"kind": "painted", "options": {"n": 1, "seed": 9}},
        },
    )
    result = trainer.train(config, tmp_path / "ddp", show_progress=False)
    assert not torch.distributed.is_initialized()
    checkpoint = load_checkpoint(result.checkpoint)
    assert not any(k.startswith("module.") for k in checkpoint.state_dict)
    checkpoint.build_model()
    assert checkpoint.swa_state_dict is None and 0.0 <= result.metrics["val_iou_2d"] <= 1.0
    start = json.loads((tmp_path / "ddp" / state.LOG_FILE).read_text().splitlines()[0])
    assert start["event"] == "start" and start["world_size"] == 1


def test_cli_trains_and_refuses_to_overwrite(tmp_path: Path) -> None:
    config_path = save_config(
        _config(schedule={"epochs": 1, "iterations_per_epoch": 1, "batch_size": 1}), tmp_path / "c.yaml"
    )
    runner = CliRunner()
    arguments = ["train", "--config", str(config_path), "--out", str(tmp_path / "run"), "--no-progress"]
    first = runner.invoke(app, arguments)
    assert first.exit_code == 0, first.output
    assert "trained 1 epochs (1 steps)" in first.output
    second = runner.invoke(app, arguments)
    assert second.exit_code == 2 and "already holds a run" in second.output


def test_a_diverging_run_stops_at_its_first_non_finite_loss_and_a_rerun_starts_a_fresh_log(tmp_path: Path) -> None:
    """lr 1e30 logged NaN losses and died at validation on "density logits contain NaN"; a rerun
    into the same folder appended to the failed run's log."""
    config = _config(optim={"lr": 1e30}, schedule={"epochs": 1, "iterations_per_epoch": 3, "batch_size": 1})
    with pytest.raises(InvalidParameterError, match=r"training diverged at step \d: the loss is nan"):
        trainer.train(config, tmp_path / "run", show_progress=False)
    assert not (tmp_path / "run" / state.LAST_CHECKPOINT).exists()
    with pytest.raises(InvalidParameterError, match="training diverged"):
        trainer.train(config, tmp_path / "run", show_progress=False)
    events = [json.loads(line)["event"] for line in (tmp_path / "run" / state.LOG_FILE).read_text().splitlines()]
    assert events.count("start") == 1


def test_cosine_schedule_by_hand_and_in_the_log(tmp_path: Path) -> None:
    optim = TrainConfig.from_dict({"optim": {"lr": 1e-3, "lr_schedule": "cosine", "min_lr": 1e-4}}).optim
    assert optim.learning_rate(0, 4) == pytest.approx(1e-3)
    assert optim.learning_rate(2, 4) == pytest.approx(5.5e-4)
    assert optim.learning_rate(4, 4) == pytest.approx(1e-4)
    assert TrainConfig().optim.learning_rate(3, 4) == 1e-4

    config = _config(optim={"lr": 1e-3, "lr_schedule": "cosine", "min_lr": 1e-4})
    trainer.train(config, tmp_path / "cosine", show_progress=False)
    lines = [json.loads(line) for line in (tmp_path / "cosine" / state.LOG_FILE).read_text().splitlines()]
    logged = [line["lr"] for line in lines if line["event"] == "train"]
    by_hand = [1e-4 + 9e-4 * (1 + np.cos(np.pi * s / 4)) / 2 for s in range(4)]
    np.testing.assert_allclose(logged, by_hand, rtol=1e-12)


def test_warm_start_begins_from_the_checkpoints_swa_weights(tmp_path: Path) -> None:
    first = trainer.train(_config(), tmp_path / "first", show_progress=False)
    source = load_checkpoint(first.checkpoint)
    assert source.swa_state_dict is not None
    expected = source.model_state_dict(prefer_swa=True)

    warm = _config(init_checkpoint=str(first.checkpoint))
    network = build_network(warm.model)
    trainer._load_initial_weights(network, warm)
    for name, tensor in network.state_dict().items():
        torch.testing.assert_close(tensor, expected[name], rtol=0, atol=0, msg=name)
    assert any(not torch.equal(expected[n], source.state_dict[n]) for n in expected)

    result = trainer.train(warm, tmp_path / "warm", show_progress=False)
    assert result.step == 4
    other = _config(
        init_checkpoint=str(first.checkpoint),
        model={"backbone": "resnet18", "head_dim": 8, "input_height": 64, "input_width": 128},
    )
    with pytest.raises(InvalidParameterError, match="same network"):
        trainer.train(other, tmp_path / "other", show_progress=False)


def test_warm_start_accepts_another_input_size_with_the_same_weights(tmp_path: Path) -> None:
    first = trainer.train(_config(), tmp_path / "first", show_progress=False)
    expected = load_checkpoint(first.checkpoint).model_state_dict(prefer_swa=True)
    larger = _config(
        init_checkpoint=str(first.checkpoint),
        model={"backbone": "resnet18", "head_dim": 16, "input_height": 96, "input_width": 192},
    )
    network = build_network(larger.model)
    trainer._load_initial_weights(network, larger)
    for name, tensor in network.state_dict().items():
        torch.testing.assert_close(tensor, expected[name], rtol=0, atol=0, msg=name)
    logits = network(torch.zeros(1, 3, 96, 192))
    assert tuple(logits.shape[-2:]) == (96, 192)


def test_bf16_precision_changes_the_forward_only_and_keeps_float32_losses(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    dtypes: list[torch.dtype] = []
    original = losses.seg2reg_losses

    def recording(logits: torch.Tensor, *args: Any, **kwargs: Any) -> losses.Seg2RegLosses:
        dtypes.append(logits.dtype)
        return original(logits, *args, **kwargs)

    seg2reg_record = decoders.DECODERS["seg2reg"]
    monkeypatch.setitem(decoders.DECODERS._records, "seg2reg", dataclasses.replace(seg2reg_record, losses=recording))
    first_losses = {}
    for precision in ("fp32", "bf16"):
        trainer.train(_config(precision=precision), tmp_path / precision, show_progress=False)
        lines = [json.loads(line) for line in (tmp_path / precision / state.LOG_FILE).read_text().splitlines()]
        first_losses[precision] = next(line["loss"] for line in lines if line["event"] == "train")
    assert set(dtypes) == {torch.float32}
    # Same seed, batch and weights at step 1: bfloat16 (8-bit mantissa) moves the loss a little, not a lot.
    assert first_losses["bf16"] != first_losses["fp32"]
    assert first_losses["bf16"] == pytest.approx(first_losses["fp32"], rel=0.03)


def test_channels_last_layout_gives_the_contiguous_logits_and_gradients() -> None:
    """NHWC is a memory order only. In float64 the logits and every gradient agree to rounding (in
    float32 the BatchNorm backward at batch 2 amplifies rounding to ~0.4 % in the first layers)."""
    config = _config()
    generator = torch.Generator().manual_seed(5)
    images = torch.randn(2, 3, 64, 128, generator=generator, dtype=torch.float64)
    weights = torch.randn(2, 1, 64, 128, generator=generator, dtype=torch.float64)
    results = []
    for layout in (torch.channels_last, torch.contiguous_format):
        torch.manual_seed(0)
        network = trainer.to_training_layout(build_network(config.model).double(), torch.device("cpu"), layout)
        assert network.backbone.conv1.weight.is_contiguous(memory_format=layout)
        logits = network(images.contiguous(memory_format=layout))
        (logits * weights).sum().backward()
        results.append((logits.detach().contiguous(), {n: p.grad.contiguous() for n, p in network.named_parameters()}))
    (logits_nhwc, grads_nhwc), (logits_nchw, grads_nchw) = results
    torch.testing.assert_close(logits_nhwc, logits_nchw, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(grads_nhwc, grads_nchw, rtol=1e-9, atol=1e-10)


def test_the_trainer_runs_the_network_in_channels_last(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    weights_nhwc: list[bool] = []
    original = trainer.forward_logits

    def recording(network: torch.nn.Module, images: torch.Tensor, *args: Any) -> torch.Tensor:
        convs = [p for p in network.parameters() if p.ndim == 4]
        weights_nhwc.append(all(p.is_contiguous(memory_format=torch.channels_last) for p in convs))
        return original(network, images, *args)

    monkeypatch.setattr(trainer, "forward_logits", recording)
    trainer.train(_config(), tmp_path / "run", show_progress=False)
    assert weights_nhwc and all(weights_nhwc)


REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize(
    "path",
    sorted(p for p in REPO_CONFIGS.rglob("*.yaml") if not p.name.startswith("synth-")),
    ids=lambda p: str(p.relative_to(REPO_CONFIGS)),
)
def test_every_committed_training_config_loads_and_builds_its_sources(path: Path) -> None:
    config = load_config(path)
    for source in (config.data.train, config.data.val):
        assert len(registry.build_dataset(source.kind, source.options, config.model.input_height)) > 0
