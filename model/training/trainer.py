"""The Seg2Reg training loop (paper §4.2): Adam, SWA over the last epochs, per-epoch validation.

``train(config, run_dir)`` runs on CPU or CUDA, as one process or under ``torchrun``
(``seg2reg.model.training.distributed``). Rank 0 writes ``config.yaml``, checkpoints and the
JSONL log (``seg2reg.model.training.state``); every epoch ends with a checkpoint and, when a
validation source is configured, the 2D/3D IoU of the NumPy layout engine. SIGINT/SIGTERM
stop training after the current step with a checkpoint; ``resume=True`` continues from
``last.pt`` exactly where it stopped (weights, optimizer, SWA average, step, RNG states, and
the position in the epoch's deterministic batch order).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from torch.nn.parallel import DistributedDataParallel
from torch.optim.swa_utils import AveragedModel
from torch.utils.data import BatchSampler, DataLoader, DistributedSampler, Sampler

from seg2reg.data.registry import build_dataset
from seg2reg.model import decoders
from seg2reg.model.checkpoint import load_checkpoint
from seg2reg.model.network import build_network
from seg2reg.model.training import distributed, finetune, state
from seg2reg.model.training.config import TrainConfig, save_config
from seg2reg.model.training.data import Batch, LayoutTrainingSet, build_augmentation, collate
from seg2reg.model.training.validation import validate
from seg2reg.service.core.errors import InvalidParameterError, Seg2RegError


class TrainingInterrupted(Seg2RegError, code="training_interrupted"):
    """Training stopped on SIGINT/SIGTERM after writing a resumable checkpoint."""


@dataclass(frozen=True)
class TrainResult:
    """The outcome of ``train``.

    Attributes:
        run_dir: the run folder.
        epochs: epochs completed.
        step: optimizer steps taken in total.
        metrics: the last validation metrics (``swa_``-prefixed for the SWA average).
        checkpoint: ``last.pt`` (None on non-zero ranks).
    """

    run_dir: Path
    epochs: int
    step: int
    metrics: Mapping[str, float]
    checkpoint: Optional[Path]


class _SkipFirst(Sampler[int]):
    """The indices of ``sampler`` after the first ``count`` (resuming mid-epoch)."""

    def __init__(self, sampler: Sampler[int], count: int) -> None:
        self.sampler, self.count = sampler, count

    def __iter__(self) -> Iterator[int]:
        return islice(iter(self.sampler), self.count, None)

    def __len__(self) -> int:
        return max(0, len(self.sampler) - self.count)  # type: ignore[arg-type]


def train(config: TrainConfig, run_dir: str | Path, *, resume: bool = False, show_progress: bool = True) -> TrainResult:
    """Train a ``DensityNet`` as ``config`` says, writing into ``run_dir``.

    Raises:
        InvalidParameterError: bad config or data, an existing run without ``resume``, or a
            resume that does not match the run.
        TrainingInterrupted: SIGINT/SIGTERM (a checkpoint was written first).
    """
    context = distributed.setup(config.device)
    try:
        return _Trainer(config, Path(run_dir), context, show_progress).fit(resume)
    finally:
        context.close()


def _load_initial_weights(model: torch.nn.Module, config: TrainConfig) -> None:
    """Warm start of a new run (a resume restores its own weights instead): copy
    ``config.init_checkpoint``'s network weights, the SWA average preferred.

    The input size may differ: the network is fully convolutional (no weight depends on H × W),
    so a run at 256×512 can start from one trained at 128×256 (progressive resizing)."""
    checkpoint = load_checkpoint(config.init_checkpoint)
    source = dataclasses.replace(
        checkpoint.model_config, input_height=config.model.input_height, input_width=config.model.input_width
    )
    if source != config.model:
        raise InvalidParameterError(
            f"{config.init_checkpoint}: its model config {checkpoint.model_config.to_dict()} differs from "
            f"this run's {config.model.to_dict()}; a warm start needs the same network"
        )
    model.load_state_dict(checkpoint.model_state_dict(prefer_swa=True))


MEMORY_FORMAT = torch.channels_last
"""Memory layout of the network's weights and input images during training: channels last (NHWC)
runs oneDNN's convolutions without layout reorders: for ResNet-18 at 256×512 on the 2-core CPU a
full bf16 step (8 cameras, batch 4) runs at 7.49 vs 7.05 images/s, float32 4.71 vs 4.08
(``bench/bench_train.py --memory-formats channels_last contiguous``), 1.1× inside the trainer.
The math is the same, so checkpoints and ONNX exports do not depend on it."""


def to_training_layout(
    network: torch.nn.Module, device: torch.device, memory_format: torch.memory_format = MEMORY_FORMAT
) -> torch.nn.Module:
    """``network`` moved to ``device`` with its 4-D weights in ``memory_format`` (in place; returned)."""
    return network.to(device, memory_format=memory_format)


def forward_logits(
    network: torch.nn.Module, images: torch.Tensor, precision: str, memory_format: torch.memory_format = MEMORY_FORMAT
) -> decoders.Outputs:
    """Density logits (B, 1, H, W) float32 of normalised (B, 3, H, W) ``images`` (a baseline
    decoder: its tuple of float32 outputs), fed in ``memory_format`` (that of the network's
    weights); the forward under bfloat16 autocast when ``precision`` is ``bf16`` (the
    volume-rendering losses need float32)."""
    images = images.contiguous(memory_format=memory_format)
    with torch.autocast(images.device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        logits = network(images)
    return decoders.float_outputs(logits)


class _Trainer:
    def __init__(
        self, config: TrainConfig, run_dir: Path, context: distributed.DistributedContext, show_progress: bool
    ) -> None:
        self.config, self.run_dir, self.context = config, run_dir, context
        self.device = context.device
        torch.manual_seed(config.seed)
        self.model = to_training_layout(build_network(config.model, config.backbone_weights), self.device)
        finetune.freeze_stages(self.model.backbone, config.finetune.frozen_stages)
        self.network: torch.nn.Module = self.model
        if context.distributed:
            device_ids = [self.device] if self.device.type == "cuda" else None
            self.network = DistributedDataParallel(self.model, device_ids=device_ids)
        optim = config.optim
        self.optimizer = torch.optim.Adam(
            finetune.parameter_groups(self.model, optim),
            lr=optim.lr,
            betas=optim.betas,
            weight_decay=optim.weight_decay,
        )
        schedule = config.schedule
        swa_epochs = math.ceil(schedule.swa_fraction * schedule.epochs) if schedule.swa_fraction > 0 else 0
        self.swa_start = schedule.epochs - swa_epochs
        self.state = state.TrainingState(self.model, self.optimizer, AveragedModel(self.model) if swa_epochs else None)
        self.settings = config.rendering
        self.train_set, self.val_set = self._datasets()
        self.sampler = DistributedSampler(
            self.train_set,
            num_replicas=context.world_size,
            rank=context.rank,
            shuffle=True,
            seed=config.seed,
            drop_last=True,
        )
        self.batches_per_epoch = len(self.sampler) // schedule.batch_size
        if self.batches_per_epoch == 0:
            raise InvalidParameterError(
                f"{len(self.train_set)} training samples cannot fill one batch of {schedule.batch_size} "
                f"on each of {context.world_size} processes"
            )
        self.total_steps = schedule.epochs * self.batches_per_epoch
        self.log = state.RunLog(run_dir / state.LOG_FILE, context.is_main)
        self.show_progress = show_progress and context.is_main
        self.stop_requested = False

    def _datasets(self) -> tuple[LayoutTrainingSet, Optional[LayoutTrainingSet]]:
        config, height = self.config, self.config.model.input_height
        rays = config.rendering.secondary_rays or config.model.input_width
        decoder = decoders.DECODERS.lookup(config.model.decoder)
        cameras = config.rendering.n_secondary if decoder.secondary_cameras else 0
        corners = decoder.corner_map
        augment = build_augmentation(config.augment)
        samples = build_dataset(config.data.train.kind, config.data.train.options, height)
        iterations = config.schedule.iterations_per_epoch
        length = None if iterations is None else iterations * config.schedule.batch_size * self.context.world_size
        train_set = LayoutTrainingSet(samples, height, cameras, rays, config.seed, augment, length, corners)
        val_set = None
        if config.data.val is not None:
            val_samples = build_dataset(config.data.val.kind, config.data.val.options, height)
            val_set = LayoutTrainingSet(val_samples, height, cameras, rays, config.seed + 1, corner_map=corners)
        return train_set, val_set

    def fit(self, resume: bool) -> TrainResult:
        point = self._start(resume)
        metrics: dict[str, float] = {}
        epochs = self.config.schedule.epochs
        with self._stop_signals():
            for epoch in range(point.epoch, epochs):
                step = self._train_epoch(epoch, point.batch if epoch == point.epoch else 0, point.step)
                point = state.ResumePoint(epoch + 1, 0, step)
                metrics = self._end_epoch(epoch, point)
        checkpoint = self.run_dir / state.LAST_CHECKPOINT if self.context.is_main else None
        return TrainResult(self.run_dir, point.epoch, point.step, metrics, checkpoint)

    def _start(self, resume: bool) -> state.ResumePoint:
        last = self.run_dir / state.LAST_CHECKPOINT
        if not resume:
            if last.exists():
                raise InvalidParameterError(
                    f"{self.run_dir} already holds a run; pass --resume or choose another --out"
                )
            if self.config.init_checkpoint is not None:
                _load_initial_weights(self.model, self.config)
            if self.context.is_main:
                save_config(self.config, self.run_dir / state.CONFIG_FILE)
                (self.run_dir / state.LOG_FILE).unlink(missing_ok=True)  # a new run, not a failed one's tail
            self.log.write(
                "start",
                world_size=self.context.world_size,
                device=str(self.device),
                batches_per_epoch=self.batches_per_epoch,
            )
            return state.ResumePoint()
        if not last.exists():
            raise InvalidParameterError(f"{self.run_dir}: nothing to resume ({state.LAST_CHECKPOINT} not found)")
        checkpoint = load_checkpoint(last)
        state.check_resumable(checkpoint, self.config, self.context.world_size)
        point = state.restore(checkpoint, self.state)
        self.log.write("resume", epoch=point.epoch, batch=point.batch, step=point.step)
        return point

    def _loader(self, epoch: int, skip_batches: int) -> DataLoader:
        self.train_set.set_epoch(epoch)
        self.sampler.set_epoch(epoch)
        batch_size = self.config.schedule.batch_size
        batches = BatchSampler(_SkipFirst(self.sampler, skip_batches * batch_size), batch_size, drop_last=True)
        return DataLoader(self.train_set, batch_sampler=batches, collate_fn=collate, num_workers=self.config.workers)

    def _set_training_mode(self) -> None:
        finetune.set_training_mode(self.network, self.model.backbone, self.config.finetune)

    def _train_epoch(self, epoch: int, skip_batches: int, step: int) -> int:
        self._set_training_mode()
        schedule = self.config.schedule
        with self._progress() as progress:
            task = progress.add_task(
                f"epoch {epoch + 1}/{schedule.epochs}", total=self.batches_per_epoch, completed=skip_batches, loss=""
            )
            window_start, window_images = time.perf_counter(), 0
            batches = iter(self._loader(epoch, skip_batches))
            for index in range(skip_batches, self.batches_per_epoch):
                batch = self._next_batch(batches, state.ResumePoint(epoch, index, step))
                result = self._step(batch, step)
                step += 1
                window_images += len(batch.samples) * self.context.world_size
                progress.update(task, advance=1, loss=f"loss {result['loss']:.4f}")
                if step % schedule.log_every == 0:
                    rate = window_images / max(time.perf_counter() - window_start, 1e-9)
                    self.log.write("train", epoch=epoch, batch=index, step=step, images_per_s=round(rate, 3), **result)
                    window_start, window_images = time.perf_counter(), 0
                if self.context.any_true(self.stop_requested):
                    self._interrupt(state.ResumePoint(epoch, index + 1, step))
        return step

    def _next_batch(self, batches: Iterator[Batch], point: state.ResumePoint) -> Batch:
        """The next batch; a loader worker killed by the same Ctrl-C becomes a clean interruption."""
        try:
            return next(batches)
        except RuntimeError:
            if self.stop_requested:
                self._interrupt(point)
            raise

    def _step(self, batch: Batch, step: int) -> dict[str, float]:
        learning_rate = self.config.optim.learning_rate(step, self.total_steps)
        rates = finetune.set_learning_rates(self.optimizer, learning_rate)
        images = self.model.normalize(batch.images.to(self.device))  # move uint8, 4× less than float32
        logits = forward_logits(self.network, images, self.config.precision)
        targets = batch.targets.to(self.device)
        result = decoders.decoder_losses(self.config.model.decoder, logits, targets, self.config.loss, self.settings)
        if not torch.isfinite(result.total):
            raise InvalidParameterError(
                f"training diverged at step {step}: the loss is {float(result.total)} (optim.lr "
                f"{learning_rate:g} too high?); the last checkpoint, if any, is {self.run_dir / state.LAST_CHECKPOINT}"
            )
        self.optimizer.zero_grad(set_to_none=True)
        result.total.backward()
        self.optimizer.step()
        return {**result.as_floats(), "lr": learning_rate, "lr_backbone": rates.get(finetune.BACKBONE_GROUP, 0.0)}

    def _end_epoch(self, epoch: int, point: state.ResumePoint) -> dict[str, float]:
        swa = self.state.swa
        if swa is not None and epoch >= self.swa_start:
            swa.update_parameters(self.model)
        final = epoch == self.config.schedule.epochs - 1
        swa_final = final and swa is not None
        if swa_final:
            self._update_swa_batchnorm(swa)
        metrics: dict[str, float] = {}
        if self.context.is_main and self.val_set is not None:
            metrics = self._validate(self.model, self.val_set)
            if swa_final:
                metrics.update({f"swa_{k}": v for k, v in self._validate(swa.module, self.val_set).items()})
            self.log.write("val", epoch=epoch, step=point.step, **metrics)
        if self.context.is_main:
            path = state.write_checkpoint(
                self.run_dir,
                self.config,
                self.state,
                point,
                metrics,
                world_size=self.context.world_size,
                swa_final=swa_final,
            )
            self.log.write("checkpoint", epoch=epoch, step=point.step, path=str(path))
        self.context.barrier()
        return metrics

    def _validate(self, model: torch.nn.Module, val_set: LayoutTrainingSet) -> dict[str, float]:
        loader = DataLoader(
            val_set,
            batch_size=self.config.schedule.batch_size,
            shuffle=False,
            collate_fn=collate,
            num_workers=self.config.workers,
        )
        metrics = validate(
            model, self.model.normalize, loader, self.config.loss, self.settings, self.device, self.config.model.decoder
        )
        self._set_training_mode()
        return metrics

    def _update_swa_batchnorm(self, swa: AveragedModel) -> None:
        """Recompute the SWA model's BatchNorm statistics, but for the frozen ones, on one epoch of training batches."""
        loader = self._loader(self.config.schedule.epochs, 0)
        images = (self.model.normalize(batch.images) for batch in loader)
        if finetune.update_swa_batchnorm(swa.module, images, self.device, self.config.finetune):
            self.log.write("swa_batchnorm", batches=self.batches_per_epoch)

    def _interrupt(self, point: state.ResumePoint) -> None:
        if self.context.is_main:
            state.write_checkpoint(self.run_dir, self.config, self.state, point, {}, world_size=self.context.world_size)
            self.log.write("interrupted", epoch=point.epoch, batch=point.batch, step=point.step)
        self.context.barrier()
        raise TrainingInterrupted(
            f"training stopped at step {point.step}; continue with --resume "
            f"(checkpoint {self.run_dir / state.LAST_CHECKPOINT})"
        )

    @contextmanager
    def _stop_signals(self) -> Iterator[None]:
        """SIGINT/SIGTERM set a flag checked after every step (main thread only)."""

        def request_stop(signum: int, frame: Any) -> None:
            self.stop_requested = True

        try:
            previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not the main thread: signals cannot be caught here
            previous = {}
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _progress(self) -> Progress:
        return Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[loss]}"),
            TimeRemainingColumn(),
            disable=not self.show_progress,
            transient=False,
        )
