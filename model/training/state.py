"""What a training run writes and reads back: checkpoints with resume state, and the JSONL log.

A run folder holds::

    config.yaml          the TrainConfig (also inside every checkpoint)
    last.pt              the newest checkpoint: end of an epoch, or the step of an interruption
    epoch-0001.pt …      end-of-epoch checkpoints (the newest ``keep_checkpoints`` are kept)
    log.jsonl            one JSON object per line: train steps, epochs, validations, events

Checkpoints use ``seg2reg.model.checkpoint`` (``seg2reg-checkpoint-1``). Their ``extra`` holds
the resume point (next epoch and the batches of it already done), the torch RNG states and
the running SWA average (``swa_running``); ``swa_state_dict`` is set only once the average's
BatchNorm statistics are recomputed at the end of training, so every checkpoint that offers
SWA weights offers usable ones.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from torch.optim.swa_utils import AveragedModel

from seg2reg.model.checkpoint import Checkpoint, save_checkpoint
from seg2reg.model.training.config import TrainConfig
from seg2reg.service.core.errors import InvalidParameterError

LAST_CHECKPOINT = "last.pt"
CONFIG_FILE = "config.yaml"
LOG_FILE = "log.jsonl"
_EPOCH_PATTERN = re.compile(r"^epoch-(\d+)\.pt$")


@dataclass(frozen=True)
class ResumePoint:
    """Where training continues: epoch index, batches of that epoch already trained, global step."""

    epoch: int = 0
    batch: int = 0
    step: int = 0


@dataclass(frozen=True)
class TrainingState:
    """The mutable objects a checkpoint captures."""

    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    swa: Optional[AveragedModel]


def epoch_checkpoint_name(epochs_done: int) -> str:
    """``epoch-0007.pt`` for the checkpoint written after 7 completed epochs."""
    return f"epoch-{epochs_done:04d}.pt"


def write_checkpoint(
    run_dir: Path,
    config: TrainConfig,
    state: TrainingState,
    point: ResumePoint,
    metrics: Mapping[str, Any],
    *,
    world_size: int,
    swa_final: bool = False,
) -> Path:
    """Write ``last.pt`` (and ``epoch-N.pt`` when ``point`` is an epoch boundary); prune old epochs.

    Returns:
        The path of ``last.pt``.
    """
    extra: dict[str, Any] = {
        "next_epoch": point.epoch,
        "next_batch": point.batch,
        "world_size": world_size,
        "torch_rng_state": torch.get_rng_state(),
        "cuda_rng_states": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "swa_running": None if state.swa is None else state.swa.state_dict(),
    }
    arguments = dict(
        model_config=config.model,
        state_dict=state.model.state_dict(),
        train_config=config.to_dict(),
        epoch=point.epoch,
        step=point.step,
        metrics=dict(metrics),
        optimizer_state=state.optimizer.state_dict(),
        swa_state_dict=state.swa.state_dict() if swa_final and state.swa is not None else None,
        extra=extra,
    )
    if point.batch == 0:
        save_checkpoint(run_dir / epoch_checkpoint_name(point.epoch), **arguments)
        _prune(run_dir, config.schedule.keep_checkpoints)
    return save_checkpoint(run_dir / LAST_CHECKPOINT, **arguments)


def _prune(run_dir: Path, keep: int) -> None:
    epochs = sorted(
        (int(match.group(1)), path) for path in run_dir.iterdir() if (match := _EPOCH_PATTERN.match(path.name))
    )
    for _, path in epochs[:-keep]:
        path.unlink()


def check_resumable(checkpoint: Checkpoint, config: TrainConfig, world_size: int) -> None:
    """Refuse to resume with a different config, or mid-epoch with a different world size.

    The saved config is read back through ``TrainConfig.from_dict`` first, so keys added
    since the run started compare at their defaults.

    Raises:
        InvalidParameterError: naming the differing config sections.
    """
    saved, given = TrainConfig.from_dict(checkpoint.train_config).to_dict(), config.to_dict()
    differing = sorted(key for key in set(saved) | set(given) if saved.get(key) != given.get(key))
    if differing:
        raise InvalidParameterError(
            f"{checkpoint.source}: the config differs from the run's in {', '.join(differing)}; "
            "resume with the run's own config.yaml"
        )
    extra = checkpoint.extra
    if int(extra.get("next_batch", 0)) and int(extra.get("world_size", world_size)) != world_size:
        raise InvalidParameterError(
            f"{checkpoint.source}: interrupted mid-epoch with {extra['world_size']} processes; resume with as many"
        )


def restore(checkpoint: Checkpoint, state: TrainingState) -> ResumePoint:
    """Load weights, optimizer, SWA average and RNG states; return where to continue."""
    state.model.load_state_dict(checkpoint.state_dict)
    if checkpoint.optimizer_state is not None:
        state.optimizer.load_state_dict(checkpoint.optimizer_state)
    extra = checkpoint.extra
    if state.swa is not None and extra.get("swa_running") is not None:
        state.swa.load_state_dict(extra["swa_running"])
    if "torch_rng_state" in extra:
        torch.set_rng_state(extra["torch_rng_state"])
    if extra.get("cuda_rng_states") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(extra["cuda_rng_states"])
    return ResumePoint(int(extra.get("next_epoch", checkpoint.epoch)), int(extra.get("next_batch", 0)), checkpoint.step)


class RunLog:
    """Append-only JSONL log; ``enabled=False`` (non-zero ranks) writes nothing."""

    def __init__(self, path: Path, enabled: bool) -> None:
        self.path, self.enabled = path, enabled

    def write(self, event: str, **fields: Any) -> None:
        """Append ``{"event": event, "time": unix seconds, **fields}``."""
        if not self.enabled:
            return
        with self.path.open("a") as stream:
            stream.write(json.dumps({"event": event, "time": round(time.time(), 3), **fields}) + "\n")
