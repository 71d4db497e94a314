"""``seg2reg finetune``: adapt a model to a folder of your labelled panoramas (torch imported lazily)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from seg2reg.cli.console import exit_on_error, fail

EXIT_INTERRUPTED = 130


def finetune(
    labels: Annotated[
        Path,
        typer.Argument(
            help="Folder of panoramas, each with <stem>.edited.json, <stem>.json (seg2reg layout JSON) "
            "or <stem>.txt (HorizonNet label_cor) beside it; subfolders group panoramas of one room."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="Run folder: checkpoints, log.jsonl, model.onnx.")],
    model: Annotated[
        Optional[Path], typer.Option("--model", "-m", help="Parent seg2reg ONNX model (default: the bundled one).")
    ] = None,
    steps: Annotated[int, typer.Option(min=1, help="The budget: optimizer steps of --batch-size images.")] = 300,
    batch_size: Annotated[int, typer.Option(min=1, help="Images per step.")] = 4,
    lr: Annotated[float, typer.Option(min=0.0, help="Peak learning rate of the head (cosine schedule).")] = 2e-4,
    backbone_lr_scale: Annotated[float, typer.Option(min=0.0, help="Backbone learning rate over the head's.")] = 0.5,
    frozen_stages: Annotated[int, typer.Option(min=0, max=5, help="Leading backbone stages kept fixed.")] = 0,
    synthetic_fraction: Annotated[
        float, typer.Option(min=0.0, max=0.95, help="Share of rendered rooms in each batch (against forgetting).")
    ] = 0.25,
    image_height: Annotated[
        Optional[int],
        typer.Option(min=32, help="Training and export height H (W = 2H); default: the parent model's."),
    ] = None,
    holdout_fraction: Annotated[
        float, typer.Option(min=0.0, max=0.9, help="Share of room groups held out to score before/after.")
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Training and hold-out split seed.")] = 0,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in OUT from its last checkpoint.")] = False,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Fine-tune from a seg2reg model on your labelled panoramas, export it, score it on held-out rooms."""
    with exit_on_error():
        from seg2reg.model.training.adapt import AdaptRecipe, adapt
        from seg2reg.model.training.trainer import TrainingInterrupted

        recipe = AdaptRecipe(
            steps=steps,
            batch_size=batch_size,
            lr=lr,
            backbone_lr_scale=backbone_lr_scale,
            frozen_stages=frozen_stages,
            synthetic_fraction=synthetic_fraction,
            image_height=image_height,
            holdout_fraction=holdout_fraction,
            seed=seed,
        )
        try:
            result = adapt(labels, out, recipe, parent=model, resume=resume, show_progress=progress)
        except TrainingInterrupted as exc:
            raise fail(f"{exc.message}; continue with --resume", code=EXIT_INTERRUPTED) from exc
    typer.echo(f"fine-tuned on {result.n_train} labelled panoramas ({result.train.step} steps): {result.model_path}")
    typer.echo(f"labelled set sha256 {result.labels_sha256}")
    if result.holdout is not None:
        before, after = result.holdout["parent"], result.holdout["finetuned"]
        typer.echo(
            f"held out ({after['n']} panoramas): 2D IoU {before['iou_2d']:.3f} -> {after['iou_2d']:.3f}, "
            f"3D IoU {before['iou_3d']:.3f} -> {after['iou_3d']:.3f}"
        )


def register(app: typer.Typer) -> None:
    """Add ``finetune`` to the root app."""
    app.command("finetune")(finetune)
