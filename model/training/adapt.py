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
   SHA-256, its size and the recipe;
4. scores parent and child on the held-out groups (``--holdout-fraction``), when there are any.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import torch

from seg2reg.data.labelled import labels_digest, load_labelled_dir
from seg2reg.model.checkpoint import load_checkpoint, save_checkpoint
from seg2reg.model.export import ExportReport, export_onnx
from seg2reg.model.onnx_file import ExportError
from seg2reg.model.onnx_restore import read_metadata, restore_network
from seg2reg.model.training import state
from seg2reg.model.training.config import TrainConfig
from seg2reg.model.training.trainer import TrainResult, train
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH

PARENT_CHECKPOINT = "parent.pt"
MODEL_FILE = "model.onnx"
CHECKPOINT_STEPS = 25
"""About how many steps pass between two checkpoints (``checkpoint_interval``)."""
SYNTHETIC_SEED = 7_000_000
"""First seed of the rendered rooms mixed in (apart from the bundled model's training seeds)."""


@dataclass(frozen=True)
class AdaptRecipe:
    """The fine-tuning recipe; the defaults are those the K-fold measurement ran
    (``bench/finetune_kfold.py``, MODEL_CARD.md).

    Attributes:
        steps: optimizer steps, the budget (time ≈ steps × batch_size / images per second); above
            ``CHECKPOINT_STEPS`` rounded up to a multiple of it.
        batch_size: images per step.
        lr: the head's peak learning rate (cosine to ``min_lr`` after ``warmup_steps``).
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
    min_lr: float = 1e-5
    warmup_steps: int = 20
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
    """Steps between two checkpoints (the trainer's epochs): ``CHECKPOINT_STEPS``, or ``steps``
    when fewer; a run trains ⌈steps / interval⌉ of them, so a stopped run loses at most one."""
    return min(steps, CHECKPOINT_STEPS)


def adapt_config(root: Path, recipe: AdaptRecipe, model: dict[str, Any], parent_checkpoint: Path) -> TrainConfig:
    """The ``TrainConfig`` of one fine-tuning run (``model``: the parent's ``DensityNetConfig.to_dict()``)."""
    height = recipe.image_height or model["input_height"]
    chunk = checkpoint_interval(recipe.steps)
    images = math.ceil(recipe.steps / chunk) * chunk * recipe.batch_size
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
                "warmup_steps": recipe.warmup_steps,
                "lr_schedule": "cosine",
                "min_lr": recipe.min_lr,
            },
            "schedule": {
                "epochs": math.ceil(recipe.steps / chunk),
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


def score_holdout(parent: Path, child: Path, root: Path, recipe: AdaptRecipe) -> Optional[dict[str, Any]]:
    """Mean 2D/3D IoU of parent and child on the held-out groups (None when nothing is held out)."""
    if recipe.holdout_fraction <= 0:
        return None
    from seg2reg.evaluation.evaluate import evaluate, summarise
    from seg2reg.service.runtime.predictor import LayoutPredictor

    samples = load_labelled_dir(root, split="holdout", holdout_fraction=recipe.holdout_fraction, split_seed=recipe.seed)
    scores = {}
    for role, path in (("parent", parent), ("finetuned", child)):
        report = summarise(evaluate(LayoutPredictor(path), samples), {"model": str(path)})
        scores[role] = {key: report[key] for key in ("n", "iou_2d", "iou_3d", "height_abs_error")}
    return scores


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
    parent = Path(parent) if parent is not None else BUNDLED_MODEL_PATH
    root, run_dir = Path(root), Path(run_dir)
    training = load_labelled_dir(
        root,
        split="train" if recipe.holdout_fraction > 0 else "all",
        holdout_fraction=recipe.holdout_fraction,
        split_seed=recipe.seed,
    )
    labels_sha256 = labels_digest(training)
    if run_dir.exists() and not run_dir.is_dir():
        raise InvalidParameterError(f"{run_dir}: --out must be a folder for the run, and this is a file")
    run_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = run_dir / PARENT_CHECKPOINT
    if resume and checkpoint.exists():
        model = torch.load(checkpoint, weights_only=True)["model_config"]
        parent_name = read_metadata(parent).name
    else:
        if (run_dir / state.LAST_CHECKPOINT).exists():
            raise InvalidParameterError(f"{run_dir} already holds a run; pass --resume or choose another --out")
        checkpoint, model, parent_name = write_parent_checkpoint(parent, run_dir)
    config = adapt_config(root, recipe, model, checkpoint)
    result = train(
        config, run_dir, resume=resume and (run_dir / state.LAST_CHECKPOINT).exists(), show_progress=show_progress
    )
    model_path = run_dir / MODEL_FILE
    provenance = {
        "parent_model": parent_name,
        "parent_sha256": file_sha256(parent),
        "labels_sha256": labels_sha256,
        "n_labelled": len(training),
        "recipe": dataclasses.asdict(recipe),
    }
    last = run_dir / state.LAST_CHECKPOINT
    trained = load_checkpoint(last)
    trained = dataclasses.replace(trained, train_config={**trained.train_config, "provenance": provenance})
    try:
        report = export_onnx(trained, model_path, height=config.model.input_height, name=f"{parent_name}-finetuned")
    except ExportError as exc:
        hint = (
            f"the trained weights are kept in {last}: `seg2reg export-onnx {last} --out model.onnx` "
            "exports them, without the provenance"
        )
        raise ExportError(f"{exc.message}\n{hint}") from exc
    holdout = score_holdout(parent, model_path, root, recipe)
    return AdaptResult(result, report, model_path, len(training), labels_sha256, holdout)
