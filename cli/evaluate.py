"""``seg2reg evaluate``: mean 2D/3D IoU, height error, corner counts, corner and pixel error of a
model on a labelled dataset, scoring the raw merged polygon or its wall-line regularisation."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Callable, Iterator, Literal, Optional, Sequence

import typer
from rich.console import Console
from rich.progress import MofNCompleteColumn, Progress

from seg2reg.cli.console import PLAN_SOURCE_HELP, VIEWS_HELP, Views, check_output_file, exit_on_error, fail
from seg2reg.data.registry import dataset_kind, list_datasets
from seg2reg.service.core.files import staged_folder, write_atomically
from seg2reg.service.core.options import DEFAULT_PLAN_SOURCE, PlanSource, PolygonKind

if TYPE_CHECKING:
    from seg2reg.data.sample import LayoutSample
    from seg2reg.evaluation.evaluate import SampleResult

DATASET_HELP = "A dataset kind of the registry that reads --root: " + "; ".join(
    f"{name} ({dataset_kind(name).description})" for name in list_datasets(reads_root=True)
)
ZindLayout = Literal["raw", "complete", "visible"]
POLYGON_HELP = "Polygon scored: raw (the merged polygon, the paper's evaluation) or walls (its straight walls)."


def register(app: typer.Typer) -> None:
    """Add the ``evaluate`` command to the root app."""
    app.command("evaluate")(evaluate)


def evaluate(
    dataset: Annotated[str, typer.Option(help=DATASET_HELP)],
    root: Annotated[Path, typer.Option(help="Dataset folder (mp3d-json: also a single .json label).")],
    model: Annotated[
        Optional[Path], typer.Option("--model", "-m", help="Seg2Reg ONNX model (default: the bundled one).")
    ] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the full report here.")] = None,
    viz: Annotated[Optional[Path], typer.Option(help="Write per-image pictures into this folder.")] = None,
    zind_layout: Annotated[ZindLayout, typer.Option(help="ZInD polygon: raw, complete or visible.")] = "raw",
    zind_all_panos: Annotated[bool, typer.Option(help="ZInD: secondary panos too (not only primary).")] = False,
    limit: Annotated[Optional[int], typer.Option(min=1, help="Score at most this many images.")] = None,
    threads: Annotated[Optional[int], typer.Option(min=1, help="onnxruntime intra-op threads.")] = None,
    views: Annotated[Views, typer.Option(help=VIEWS_HELP)] = 1,
    plan_source: Annotated[PlanSource, typer.Option(help=PLAN_SOURCE_HELP)] = DEFAULT_PLAN_SOURCE,
    polygon: Annotated[PolygonKind, typer.Option(help=POLYGON_HELP)] = "raw",
) -> None:
    """Score a model: overall and per corner count, with and without secondary cameras."""
    from seg2reg.evaluation import evaluate as evaluation
    from seg2reg.service.runtime.predictor import LayoutPredictor

    if not root.exists():
        raise fail(f"{root}: no such file or directory")
    if json_out is not None:
        check_output_file(json_out, inputs=(root,))
    if viz is not None and viz.exists() and not viz.is_dir():
        raise fail(f"--viz {viz} is a file; name a folder")
    with exit_on_error(), _pictures(viz) as pictures:
        predictor = LayoutPredictor(model, intra_op_threads=threads)
        options = evaluation.SCORING_OPTIONS.replace(plan_source=plan_source, test_time_views=views, polygon=polygon)
        samples = evaluation.load_dataset(dataset, root, zind_layout=zind_layout, zind_all_panos=zind_all_panos)
        with _progress(samples, limit) as advance:
            on_sample = _visualiser(pictures, advance)
            results = evaluation.evaluate(predictor, samples, on_sample, limit=limit, options=options)
    if not results:
        raise fail(f"{root}: the dataset holds no samples")
    header = {
        "dataset": dataset,
        "root": str(root),
        "model": predictor.metadata.name,
        "test_time_views": views,
        "plan_source": plan_source,
        "polygon": polygon,
    }
    report = evaluation.summarise(results, header)
    if json_out is not None:  # before the tables: a reader that stops reading them early loses no report
        with exit_on_error():
            _write_json(json_out, report)
    _print_report(report)


@contextlib.contextmanager
def _pictures(viz: Optional[Path]) -> Iterator[Optional[Path]]:
    """Where the pictures go while scoring: a staging folder that lands in ``viz`` only if every image is scored."""
    if viz is None:
        yield None
        return
    with staged_folder(viz) as staging:
        yield staging


@contextlib.contextmanager
def _progress(samples: Sequence[Any], limit: Optional[int]) -> Iterator[Callable[[], None]]:
    """A rich progress bar on stderr (images scored, rate, time left); yields its ``advance``."""
    total = len(samples) if limit is None else min(len(samples), limit)
    columns = (*Progress.get_default_columns(), MofNCompleteColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as progress:
        task = progress.add_task("scoring", total=total)
        yield lambda: progress.advance(task)


def _visualiser(viz: Optional[Path], advance: Callable[[], None]) -> Callable[["LayoutSample", "SampleResult"], None]:
    from seg2reg.evaluation.visualization import write_visualisation

    def write(sample: "LayoutSample", result: "SampleResult") -> None:
        if viz is not None:
            write_visualisation(viz, sample, result.layouts)
        advance()

    return write


def _print_report(report: dict[str, Any]) -> None:
    from rich.table import Table

    polygon = report.get("polygon", "raw")
    walls = polygon == "walls"  # the raw polygon's hundreds of rendered vertices are no corners to count
    counted = "share" if walls else "with --polygon walls only"
    tables = [
        _mode_table(
            Table(title=f"{report['dataset']}: {report['n']} images, model {report['model']}, {polygon} polygon"),
            report,
            ("corners", "n", "2D IoU", "3D IoU", "height err", "height bias", "invalid"),
            _by_corners,
            lambda s: (
                _fmt(s["iou_2d"]),
                _fmt(s["iou_3d"]),
                _fmt(s["height_abs_error"]),
                _fmt(s["height_bias"]),
                str(s["n_invalid"]),
            ),
        ),
        _mode_table(  # corner-count accuracy (of straight walls only), and HorizonNet's corner and pixel errors
            Table(title=f"corner count right (exact, ±1): {counted}; corner and pixel error: %"),
            report,
            ("corners", "n", "exact", "±1", "CE %", "PE %"),
            _by_corners,
            lambda s: (
                _fmt(s["corners_exact"] if walls else None, 3),
                _fmt(s["corners_within_1"] if walls else None, 3),
                _fmt(s["corner_error_pct"], 3),
                _fmt(s["pixel_error_pct"], 3),
            ),
        ),
        _mode_table(  # the IoU per visibility bucket beside the bucket's visible IoU (the visible-walls score)
            Table(title=f"by visibility: ground truth's mean visible IoU {_fmt(report['visible_iou_2d'])}"),
            report,
            ("visible", "n", "visible IoU", "2D IoU", "3D IoU"),
            lambda summary: summary["by_visibility"].items(),
            lambda s: (_fmt(s["visible_iou_2d"]), _fmt(s["iou_2d"]), _fmt(s["iou_3d"])),
        ),
    ]
    if report.get("confidence_quality"):
        tables.append(_confidence_table(report["confidence_quality"], Table))
    for table in tables:
        Console().print(table)


def _by_corners(summary: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return [("all", summary), *summary["by_corners"].items()]


def _mode_table(
    table: Any,
    report: dict[str, Any],
    columns: tuple[str, ...],
    buckets: Callable[[dict[str, Any]], Any],
    cells: Callable[[dict[str, Any]], tuple[str, ...]],
) -> Any:
    """``table`` with a row per mode and bucket: the mode, the bucket, its n, then ``cells(stats)``."""
    for column in ("mode", *columns):
        table.add_column(column, justify="right")
    for mode, summary in report["modes"].items():
        for bucket, stats in buckets(summary):
            table.add_row(mode, bucket, str(stats["n"]), *cells(stats))
    return table


def _confidence_table(quality: dict[str, Any], table_type: Any) -> Any:
    """The confidence's reliability (bins against mean true 2D IoU), titled with its ρ and AUROC."""
    title = (
        f"confidence vs true 2D IoU ({quality['n']} valid layouts): Spearman ρ {_fmt(quality['spearman'], 3)}, "
        f"AUROC(IoU < 0.7) {_fmt(quality['auroc_iou_below_0.7'], 3)}, mean |error| {_fmt(quality['mean_abs_error'], 3)}"
    )
    table = table_type(title=title)
    for column in ("confidence", "n", "mean confidence", "mean IoU", "IoU < 0.7"):
        table.add_column(column, justify="right")
    for row in quality["reliability"]:
        table.add_row(
            row["bin"],
            str(row["n"]),
            _fmt(row["mean_confidence"], 3),
            _fmt(row["mean_iou"], 3),
            _fmt(row["share_below"], 2),
        )
    return table


def _fmt(value: Optional[float], digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _write_json(path: Path, report: dict[str, Any]) -> None:
    write_atomically(path, json.dumps(report, indent=2) + "\n")
