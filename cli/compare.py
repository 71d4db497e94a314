"""``seg2reg compare``: is model B better than model A on the same images, beyond chance?"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from seg2reg.cli.console import check_output_file, exit_on_error
from seg2reg.service.core.files import write_atomically

if TYPE_CHECKING:
    from seg2reg.evaluation.compare import Comparison


def register(app: typer.Typer) -> None:
    """Add the ``compare`` command to the root app."""
    app.command("compare")(compare)


def compare(
    report_a: Annotated[Path, typer.Argument(help="`seg2reg evaluate --json` report of model A (the baseline).")],
    report_b: Annotated[Path, typer.Argument(help="Report of model B on the same dataset.")],
    metric: Annotated[str, typer.Option(help="iou_2d, iou_3d or height_abs_error.")] = "iou_2d",
    mode: Annotated[str, typer.Option(help="secondary (the default pipeline) or primary.")] = "secondary",
    confidence: Annotated[float, typer.Option(help="Coverage of the bootstrap interval.")] = 0.95,
    resamples: Annotated[int, typer.Option(help="Bootstrap draws of the images.")] = 10_000,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the comparison here.")] = None,
) -> None:
    """Pair two evaluate reports image by image: mean difference B − A, its bootstrap interval, and
    on how many images B is better or worse."""
    from seg2reg.evaluation import compare as comparison

    if json_out is not None:
        check_output_file(json_out, inputs=(report_a, report_b))
    with exit_on_error():
        reports = comparison.load_report(report_a), comparison.load_report(report_b)
        result = comparison.compare_reports(
            *reports,
            metric=metric,
            mode=mode,
            confidence=confidence,
            resamples=resamples,
            labels=(str(report_a), str(report_b)),
        )
    typer.echo(format_comparison(result, reports[0].get("model"), reports[1].get("model"), report_a, report_b))
    if json_out is not None:
        with exit_on_error():
            write_atomically(json_out, json.dumps(asdict(result), indent=2) + "\n")


def format_comparison(
    result: "Comparison", model_a: Optional[str], model_b: Optional[str], path_a: Path, path_b: Path
) -> str:
    """The comparison as a few lines of text."""
    if result.interval is None:
        spread = "no interval from a single image"
    else:
        low, high = result.interval
        spread = (
            f"{result.confidence:.0%} interval [{low:+.4f}, {high:+.4f}] "
            f"(bootstrap, {result.resamples:,} draws of the images)"
        )
    lines = [
        f"{result.metric} ({result.mode}), {result.n} images in both reports",
        f"A {path_a} (model {model_a}): {result.mean_a:.4f}",
        f"B {path_b} (model {model_b}): {result.mean_b:.4f}",
        f"B − A: {result.mean_difference:+.4f}, {spread}",
        f"B better on {result.n_better} images, worse on {result.n_worse}, equal on {result.n_tied}",
    ]
    skipped = [(result.only_in_a, "only in A"), (result.only_in_b, "only in B"), (result.n_unknown, "metric unknown")]
    if any(count for count, _ in skipped):
        lines.append("not paired: " + ", ".join(f"{count} {why}" for count, why in skipped if count))
    return "\n".join(lines)
