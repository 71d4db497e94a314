"""``seg2reg finetune``: adapt a model to a folder of your labelled panoramas (torch imported lazily)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from seg2reg.cli.console import exit_on_error, fail

if TYPE_CHECKING:
    from seg2reg.model.training.adapt import AdaptRecipe, AdaptResult, SavedRun

EXIT_INTERRUPTED = 130
RECIPE_OPTIONS = (
    "steps",
    "batch_size",
    "lr",
    "backbone_lr_scale",
    "frozen_stages",
    "synthetic_fraction",
    "image_height",
    "holdout_fraction",
    "seed",
)
"""The options that make the recipe (``AdaptRecipe`` fields): a resumed run keeps its own."""


def finetune(
    context: typer.Context,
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
    steps: Annotated[
        int,
        typer.Option(
            min=1,
            help="The budget: optimizer steps of --batch-size images, rounded up to whole checkpoints of at "
            "most 25 steps (37 trains 38).",
        ),
    ] = 300,
    batch_size: Annotated[int, typer.Option(min=1, help="Images per step.")] = 4,
    lr: Annotated[
        float, typer.Option(min=0.0, help="Peak learning rate of the head, > 0 (cosine to 5 % of it).")
    ] = 2e-4,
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
        float,
        typer.Option(min=0.0, max=0.9, help="Share of room groups held out and scored before/after (0: train on all)."),
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Training and hold-out split seed.")] = 0,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in OUT from its last checkpoint, with its own options.")
    ] = False,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Fine-tune from a seg2reg model on your labelled panoramas, export it, score it on held-out rooms."""
    given = {name: value for name, value in context.params.items() if name in RECIPE_OPTIONS}
    with exit_on_error():
        from seg2reg.model.training.adapt import AdaptRecipe, SavedRun, adapt
        from seg2reg.model.training.trainer import TrainingInterrupted

        recipe = AdaptRecipe(**given)
        saved = SavedRun.read(out) if resume else None
        if saved is not None:
            recipe, model = _resumed(context, saved, labels, model, recipe)
        try:
            result = adapt(labels, out, recipe, parent=model, resume=resume, show_progress=progress)
        except TrainingInterrupted as exc:
            raise fail(exc.message, code=EXIT_INTERRUPTED) from exc
    _print_result(result, out)


def _resumed(
    context: typer.Context, saved: "SavedRun", labels: Path, model: Optional[Path], recipe: "AdaptRecipe"
) -> tuple["AdaptRecipe", Path]:
    """The saved run's recipe and parent; exits when an option given on this command line differs."""
    typed = {name: getattr(recipe, name) for name in RECIPE_OPTIONS}
    differing = [
        f"--{name.replace('_', '-')} {getattr(saved.recipe, name)} (given {typed[name]})"
        for name in RECIPE_OPTIONS
        if _given_on_the_command_line(context, name) and typed[name] != getattr(saved.recipe, name)
    ]
    if model is not None and model.resolve() != saved.parent:
        differing.append(f"--model {saved.parent} (given {model})")
    if labels.resolve() != saved.labels:
        differing.append(f"LABELS {saved.labels} (given {labels})")
    if differing:
        raise fail(f"--resume continues {context.params['out']} as it was started: {'; '.join(differing)}")
    return saved.recipe, saved.parent


def _given_on_the_command_line(context: typer.Context, name: str) -> bool:
    source = context.get_parameter_source(name)  # typer's own click: its enum, compared by name
    return source is not None and source.name == "COMMANDLINE"


def _print_result(result: "AdaptResult", out: Path) -> None:
    from seg2reg.model.training.adapt import HOLDOUT_REPORTS

    steps = result.train.step
    typer.echo(
        f"fine-tuned on {result.n_train} labelled panoramas ({steps} step{'s' if steps != 1 else ''}): "
        f"{result.model_path}"
    )
    typer.echo(f"labelled set sha256 {result.labels_sha256}")
    if result.holdout is None:
        return
    before, after = result.holdout["parent"], result.holdout["finetuned"]
    typer.echo(f"held-out rooms, {after['n']} panoramas (secondary cameras, raw polygon, as `seg2reg evaluate`):")
    typer.echo(f"  {'':<12}{'2D IoU':>8}{'3D IoU':>8}")
    for label, scores in (("parent", before), ("fine-tuned", after)):
        typer.echo(f"  {label:<12}{scores['iou_2d']:>8.4f}{scores['iou_3d']:>8.4f}")
    typer.echo(
        f"  {'change':<12}{after['iou_2d'] - before['iou_2d']:>+8.4f}{after['iou_3d'] - before['iou_3d']:>+8.4f}"
    )
    reports = [str(out / HOLDOUT_REPORTS[role]) for role in ("parent", "finetuned")]
    typer.echo(f"paired interval: seg2reg compare {reports[0]} {reports[1]}")


def register(app: typer.Typer) -> None:
    """Add ``finetune`` to the root app."""
    app.command("finetune")(finetune)
