"""``seg2reg train``: train a density network from a YAML config (torch is imported lazily)."""

from __future__ import annotations

from pathlib import Path

import typer

from seg2reg.cli.console import exit_on_error, fail

EXIT_INTERRUPTED = 130


def train(
    config: Path = typer.Option(..., "--config", help="Training config YAML (see configs/tiny.yaml)."),
    out: Path = typer.Option(..., "--out", help="Run folder: config.yaml, checkpoints, log.jsonl."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in OUT from its last checkpoint."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Train Seg2Reg on CPU or CUDA; launch under torchrun for several processes/GPUs."""
    with exit_on_error():
        from seg2reg.model.training.config import load_config
        from seg2reg.model.training.trainer import TrainingInterrupted
        from seg2reg.model.training.trainer import train as run_training

        try:
            result = run_training(load_config(config), out, resume=resume, show_progress=progress)
        except TrainingInterrupted as exc:
            raise fail(exc.message, code=EXIT_INTERRUPTED) from exc
    if result.checkpoint is None:
        return
    summary = ", ".join(f"{k}={v:.4f}" for k, v in result.metrics.items() if "iou" in k)
    typer.echo(f"trained {result.epochs} epochs ({result.step} steps); checkpoint {result.checkpoint}")
    if summary:
        typer.echo(summary)


def register(app: typer.Typer) -> None:
    """Add ``train`` to the root app."""
    app.command("train")(train)
