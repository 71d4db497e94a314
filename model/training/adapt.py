"""Adapting an exported model to a user's rooms: ``seg2reg finetune`` as a library.

One call, ``adapt``, takes a folder of labelled panoramas (``seg2reg.data.labelled``) and a
parent seg2reg ONNX model (default: the bundled one) and, in ``run_dir``:

1. restores the parent's torch weights from its ONNX initializers (``onnx_restore``) into
   ``parent.pt``, so any model seg2reg exported can be fine-tuned without retraining it;
2. trains from them (``trainer.train``, resumable) on the folder's training groups mixed with
   rendered rooms at ``synthetic_fraction``, with LayoutWarp and photometric augmentation, the
   backbone's BatchNorm statistics frozen (the restored BatchNorms carry the folded shifts);
3. exports ``model.onnx`` at the training resolution, with the parity check; its metadata's
   ``training.train_config.provenance`` names the parent (name and SHA-256), the labelled set's
   SHA-256 (the whole folder, held-out part included), its size, the panoramas trained on and the
   recipe;
4. scores parent and child on the held-out groups (``--holdout-fraction``), when there are any, and
   writes both reports (``holdout-parent.json``, ``holdout-finetuned.json``: ``seg2reg evaluate
   --json``'s form, for ``seg2reg compare``).

``run.json`` keeps what the run was started with (labels folder, parent, recipe), so that
``seg2reg finetune … --resume`` continues it as it was, from any working directory.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional

from seg2reg.data.labelled import labels_digest, load_labelled_dir
from seg2reg.model.checkpoint import load_checkpoint, save_checkpoint
from seg2reg.model.export import ExportReport, export_onnx
from seg2reg.model.onnx_file import ExportError
from seg2reg.model.onnx_restore import read_metadata, restore_network
from seg2reg.model.training import state
from seg2reg.model.training.config import TrainConfig
from seg2reg.model.training.trainer import TrainResult, train
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.json_text import parse_json
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH

PARENT_CHECKPOINT = "parent.pt"
MODEL_FILE = "model.onnx"
RUN_FILE = "run.json"
HOLDOUT_REPORTS = {"parent": "holdout-parent.json", "finetuned": "holdout-finetuned.json"}
CHECKPOINT_STEPS = 25
"""At most this many steps pass between two checkpoints (``checkpoint_interval``)."""
MIN_LR_FRACTION = 0.05
"""Where the cosine schedule ends, as a share of the peak learning rate (2e-4 → 1e-5)."""
WARMUP_STEPS = 20
"""Linear warm-up of a run of 200 steps or more; a shorter run warms up over a tenth of its steps."""
SYNTHETIC_SEED = 7_000_000
"""First seed of the rendered rooms mixed in (apart from the bundled model's training seeds)."""


@dataclass(frozen=True)
class AdaptRecipe:
    """The fine-tuning recipe; the defaults are those the K-fold measurement ran
    (``bench/finetune_kfold.py``, MODEL_CARD.md).

    Attributes:
        steps: optimizer steps, the budget (time ≈ steps × batch_size / images per second),
            rounded up to whole checkpoints (``training_steps``: 300 stays 300, 30 stays 30, 37
            becomes 38).
        batch_size: images per step.
        lr: the head's peak learning rate (> 0; cosine to ``min_lr`` after ``warmup_steps``).
        min_lr: the schedule's end; None, the default: ``MIN_LR_FRACTION`` of ``lr``.
        warmup_steps: linear warm-up; None, the default: ``WARMUP_STEPS``, or a tenth of a shorter run.
        backbone_lr_scale: the backbone's learning rate over the head's.
        frozen_stages: leading backbone stages kept fixed (``FinetuneConfig``).
        synthetic_fraction: share of each batch drawn from rendered rooms, against forgetting.
        image_height: training and export resolution H (W = 2H); None, the default: the
            parent's input size. A smaller one costs what the parent knows at full resolution,
            on every room the labels do not cover (``docs/finetune.md``, "What the half
            resolution costs"), for about 4× less compute at half the height.
        holdout_fraction: share of the folder's groups held out for the before/after score.
        seed: training and split seed.
        workers: data-loader worker processes.
    """

    steps: int = 300
    batch_size: int = 4
    lr: float = 2e-4
    min_lr: Optional[float] = None
    warmup_steps: Optional[int] = None
    backbone_lr_scale: float = 0.5
    frozen_stages: int = 0
    synthetic_fraction: float = 0.25
    image_height: Optional[int] = None
    holdout_fraction: float = 0.0
    seed: int = 0
    workers: int = 1

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1:
            raise InvalidParameterError(f"steps and batch_size must be ≥ 1, got {self.steps}, {self.batch_size}")
        if not 0.0 <= self.synthetic_fraction < 1.0:
            raise InvalidParameterError(f"synthetic_fraction must be in [0, 1), got {self.synthetic_fraction}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise InvalidParameterError(f"lr must be a number > 0, got {self.lr}")
        if not 0.0 <= self.end_lr <= self.lr:
            raise InvalidParameterError(f"min_lr must be in [0, lr = {self.lr}], got {self.min_lr}")
        if self.seed < 0:
            raise InvalidParameterError(f"seed must be ≥ 0, got {self.seed}")

    @property
    def end_lr(self) -> float:
        """The learning rate the cosine schedule ends at."""
        return self.lr * MIN_LR_FRACTION if self.min_lr is None else self.min_lr

    @property
    def warmup(self) -> int:
        """Warm-up steps: ``warmup_steps``, else ``WARMUP_STEPS`` capped at a tenth of the run (≥ 1)."""
        return self.warmup_steps if self.warmup_steps is not None else max(1, min(WARMUP_STEPS, self.steps // 10))

    @property
    def training_steps(self) -> int:
        """The steps the run trains: ``steps`` rounded up to whole ``checkpoint_interval``s."""
        chunk = checkpoint_interval(self.steps)
        return math.ceil(self.steps / chunk) * chunk


@dataclass(frozen=True)
class AdaptResult:
    """What ``adapt`` made: the run, the exported model, and the held-out scores (or None)."""

    train: TrainResult
    export: ExportReport
    model_path: Path
    n_train: int
    labels_sha256: str
    holdout: Optional[dict[str, Any]]


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _labelled_source(root: Path, recipe: AdaptRecipe, split: str) -> dict[str, Any]:
    return {
        "kind": "labelled",
        "options": {
            "root": str(root),
            "split": split if recipe.holdout_fraction > 0 else "all",
            "holdout_fraction": recipe.holdout_fraction,
            "split_seed": recipe.seed,
        },
    }


def checkpoint_interval(steps: int) -> int:
    """Steps between two checkpoints (the trainer's epochs): ``steps`` cut into the fewest equal
    pieces of at most ``CHECKPOINT_STEPS``; a run trains ⌈steps / interval⌉ of them (so at most one
    step per piece more than ``steps``), and a stopped run loses at most one piece."""
    return math.ceil(steps / math.ceil(steps / CHECKPOINT_STEPS))


def adapt_config(root: Path, recipe: AdaptRecipe, model: dict[str, Any], parent_checkpoint: Path) -> TrainConfig:
    """The ``TrainConfig`` of one fine-tuning run (``model``: the parent's ``DensityNetConfig.to_dict()``)."""
    height = recipe.image_height or model["input_height"]
    chunk = checkpoint_interval(recipe.steps)
    images = recipe.training_steps * recipe.batch_size
    synthetic = {"kind": "generator", "options": {"n": images + 1, "seed": SYNTHETIC_SEED + recipe.seed}}
    mixture = {
        "real": _labelled_source(root, recipe, "train"),
        "synthetic": synthetic,
        "synthetic_fraction": recipe.synthetic_fraction,
        "n": images,
    }
    return TrainConfig.from_dict(
        {
            "model": {**model, "input_height": height, "input_width": 2 * height},
            "init_checkpoint": str(parent_checkpoint),
            "finetune": {"freeze_batchnorm": True, "frozen_stages": recipe.frozen_stages},
            "optim": {
                "lr": recipe.lr,
                "backbone_lr_scale": recipe.backbone_lr_scale,
                "warmup_steps": recipe.warmup,
                "lr_schedule": "cosine",
                "min_lr": recipe.end_lr,
            },
            "schedule": {
                "epochs": recipe.training_steps // chunk,
                "iterations_per_epoch": chunk,
                "batch_size": recipe.batch_size,
                "swa_fraction": 0.0,
                "log_every": 10,
                "keep_checkpoints": 1,
            },
            "data": {"train": {"kind": "mixture", "options": mixture}},
            "augment": {
                "layout_warp": {
                    "flip_probability": 0.5,
                    "rotation_probability": 1.0,
                    "stretch_probability": 0.3,
                    "camera_height_probability": 0.3,
                    "perturbation_probability": 0.2,
                },
                "randaugment": {"n_ops": 2, "magnitude": 5},
            },
            "rendering": {"n_secondary": 8, "secondary_rays": 128, "n_samples": 512, "far": 16.0},
            "seed": recipe.seed,
            "device": "cpu",
            "workers": recipe.workers,
        }
    )


def write_parent_checkpoint(parent: Path, run_dir: Path) -> tuple[Path, dict[str, Any], str]:
    """Restore ``parent``'s weights into ``run_dir/parent.pt``; (its path, model config dict, model name)."""
    network, metadata = restore_network(parent)
    path = run_dir / PARENT_CHECKPOINT
    config = network.config.to_dict()
    save_checkpoint(
        path,
        model_config=network.config,
        state_dict=network.state_dict(),
        train_config={"model": config},
        epoch=0,
        step=0,
        metrics={},
        extra={"restored_from": str(parent), "parent_name": metadata.name},
    )
    return path, config, metadata.name


def score_holdout(
    parent: Path, child: Path, root: Path, recipe: AdaptRecipe, run_dir: Path
) -> Optional[dict[str, Any]]:
    """Parent and child on the held-out groups (None when nothing is held out): each one's
    ``n``, mean 2D/3D IoU and height error, its full report written to ``HOLDOUT_REPORTS``."""
    if recipe.holdout_fraction <= 0:
        return None
    from seg2reg.evaluation.evaluate import evaluate, summarise
    from seg2reg.service.runtime.predictor import LayoutPredictor

    samples = load_labelled_dir(root, split="holdout", holdout_fraction=recipe.holdout_fraction, split_seed=recipe.seed)
    scores = {}
    for role, path in (("parent", parent), ("finetuned", child)):
        header = {"dataset": "labelled", "root": str(root), "split": "holdout", "model": str(path)}
        report = summarise(evaluate(LayoutPredictor(path), samples), header)
        write_atomically(run_dir / HOLDOUT_REPORTS[role], json.dumps(report, indent=2) + "\n")
        scores[role] = {key: report[key] for key in ("n", "iou_2d", "iou_3d", "height_abs_error")}
    return scores


@dataclass(frozen=True)
class SavedRun:
    """What a run was started with (``RUN_FILE``): absolute paths, so that it resumes from anywhere."""

    labels: Path
    parent: Path
    recipe: AdaptRecipe

    def write(self, run_dir: Path) -> None:
        document = {"labels": str(self.labels), "parent": str(self.parent), "recipe": dataclasses.asdict(self.recipe)}
        write_atomically(run_dir / RUN_FILE, json.dumps(document, indent=2) + "\n")

    @classmethod
    def read(cls, run_dir: Path) -> Optional["SavedRun"]:
        """The run in ``run_dir``, or None when it holds none (or one from before ``RUN_FILE``)."""
        path = Path(run_dir) / RUN_FILE
        if not path.is_file():
            return None
        try:
            document = parse_json(path.read_text(encoding="utf-8"))
            return cls(Path(document["labels"]), Path(document["parent"]), AdaptRecipe(**document["recipe"]))
        except (ValueError, KeyError, TypeError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
            raise InvalidParameterError(
                f"{path}: not the run file finetune wrote ({exc}); start a new run with another --out"
            ) from exc


def _start(run_dir: Path, parent: Path, resume: bool) -> tuple[Path, dict[str, Any], str]:
    """The parent's checkpoint in ``run_dir`` (restored now unless a resumed run has it), its model
    config and name."""
    checkpoint = run_dir / PARENT_CHECKPOINT
    if resume and checkpoint.exists():
        return checkpoint, load_checkpoint(checkpoint).model_config.to_dict(), read_metadata(parent).name
    if (run_dir / state.LAST_CHECKPOINT).exists():
        raise InvalidParameterError(f"{run_dir} already holds a run; pass --resume or choose another --out")
    return write_parent_checkpoint(parent, run_dir)


def _export(run_dir: Path, config: TrainConfig, provenance: dict[str, Any], name: str) -> tuple[Path, ExportReport]:
    """Export the run's last checkpoint with ``provenance`` in its metadata; the hint on failure."""
    last, model_path = run_dir / state.LAST_CHECKPOINT, run_dir / MODEL_FILE
    trained = load_checkpoint(last)
    trained = dataclasses.replace(trained, train_config={**trained.train_config, "provenance": provenance})
    try:
        return model_path, export_onnx(trained, model_path, height=config.model.input_height, name=name)
    except ExportError as exc:
        hint = (
            f"the trained weights are kept in {last}: `seg2reg export-onnx {last} --out model.onnx` "
            "exports them, without the provenance"
        )
        raise ExportError(f"{exc.message}\n{hint}") from exc


@contextlib.contextmanager
def _removed_on_failure(run_dir: Path) -> Iterator[None]:
    """A run folder this call creates is removed again when its set-up fails (nothing half-written)."""
    created = not run_dir.exists()
    try:
        yield
    except BaseException:
        if created:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def adapt(
    root: Path,
    run_dir: Path,
    recipe: AdaptRecipe = AdaptRecipe(),
    *,
    parent: Optional[Path] = None,
    resume: bool = False,
    show_progress: bool = True,
) -> AdaptResult:
    """Fine-tune ``parent`` (default: the bundled model) on the labelled folder ``root`` (module docstring).

    Raises:
        DatasetError: a bad label (before anything is trained or written).
        InvalidModelError: a parent whose weights cannot be restored.
        InvalidParameterError: a bad recipe, or an existing run without ``resume``.
        TrainingInterrupted: SIGINT/SIGTERM (``resume`` continues).
    """
    parent = (Path(parent) if parent is not None else BUNDLED_MODEL_PATH).resolve()
    root, run_dir = Path(root).resolve(), Path(run_dir)
    labelled = load_labelled_dir(root, split="all")
    split = "train" if recipe.holdout_fraction > 0 else "all"
    training = load_labelled_dir(root, split=split, holdout_fraction=recipe.holdout_fraction, split_seed=recipe.seed)
    if run_dir.exists() and not run_dir.is_dir():
        raise InvalidParameterError(f"{run_dir}: --out must be a folder for the run, and this is a file")
    with _removed_on_failure(run_dir):
        run_dir.mkdir(parents=True, exist_ok=True)
        checkpoint, model, parent_name = _start(run_dir, parent, resume)
        config = adapt_config(root, recipe, model, checkpoint.resolve())
        SavedRun(root, parent, recipe).write(run_dir)
    result = train(
        config, run_dir, resume=resume and (run_dir / state.LAST_CHECKPOINT).exists(), show_progress=show_progress
    )
    labels_sha256 = labels_digest(labelled)
    provenance = {
        "parent_model": parent_name,
        "parent_sha256": file_sha256(parent),
        "labels_sha256": labels_sha256,
        "n_labelled": len(labelled),
        "n_trained": len(training),
        "recipe": dataclasses.asdict(recipe),
    }
    model_path, report = _export(run_dir, config, provenance, f"{parent_name}-finetuned")
    holdout = score_holdout(parent, model_path, root, recipe, run_dir)
    return AdaptResult(result, report, model_path, len(training), labels_sha256, holdout)
