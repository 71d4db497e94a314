"""``seg2reg export-onnx``: checkpoint → ONNX model (uint8 input, in-graph normalisation), checked."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from seg2reg.cli.console import exit_on_error, fail

EXIT_PARITY_FAILED = 1


def register(app: typer.Typer) -> None:
    """Add the ``export-onnx`` command to the root app."""
    app.command("export-onnx")(export_onnx)


def export_onnx(
    checkpoint: Annotated[Path, typer.Argument(help="Training checkpoint (seg2reg-checkpoint-1).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The .onnx file to write.")],
    height: Annotated[
        Optional[int], typer.Option(min=32, help="Input H in pixels (default: the training size).")
    ] = None,
    width: Annotated[Optional[int], typer.Option(min=64, help="Input W in pixels (must be 2H).")] = None,
    int8: Annotated[
        Optional[Path], typer.Option("--int8", help="Also write a static int8 model calibrated on this image folder.")
    ] = None,
    int8_out: Annotated[Optional[Path], typer.Option(help="Where the int8 model goes (default OUT.int8.onnx).")] = None,
    name: Annotated[Optional[str], typer.Option(help="Model name recorded in the metadata.")] = None,
    no_swa: Annotated[
        bool, typer.Option("--no-swa", help="Export the final weights even if SWA weights exist.")
    ] = False,
) -> None:
    """Export a checkpoint to ONNX and print the torch/onnxruntime parity report."""
    if checkpoint.is_dir():
        raise fail(f"{checkpoint}: a folder, not a checkpoint file (a run folder holds last.pt)")
    if not checkpoint.is_file():
        raise fail(f"{checkpoint}: checkpoint not found")
    if out.suffix.lower() != ".onnx" or out.is_dir():
        raise fail(f"--out {out}: name the .onnx file to write")
    if int8_out is not None and int8 is None:
        raise fail("--int8-out names where the int8 model goes: give --int8 CALIBRATION_DIR too")
    if height is not None and width is not None and width != 2 * height:
        raise fail(f"--width must be 2 × --height, got {height}×{width}")
    with exit_on_error():
        from seg2reg.model.export import ExportError
        from seg2reg.model.export import export_onnx as run_export

        try:
            report = run_export(
                checkpoint,
                out,
                height=height,
                width=width,
                int8_calibration_dir=int8,
                int8_out_path=int8_out,
                name=name,
                prefer_swa=not no_swa,
            )
        except ExportError as exc:
            raise fail(exc.message, EXIT_PARITY_FAILED) from exc
    typer.echo(report.format())
