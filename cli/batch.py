"""``seg2reg batch INPUT --out OUT``: the layouts of many panoramas, as one Parquet table.

INPUT is a folder (searched recursively), a glob (quoted), a manifest (``.csv``, ``.jsonl`` or
``.parquet`` with a ``path``/``uri`` column, optional ``camera_height`` and ``options`` per row)
or one image; paths may be fsspec URIs (``s3://...``). OUT is a folder holding a Parquet dataset
(``pyarrow.parquet.read_table(OUT)``) with one row per input: every field of the layout JSON,
warnings, timings, the model's name and sha256, or the input's error code and message
(``seg2reg.service.batch.rows``). ``--write json,overlay,plan,mesh`` also writes those files per
input under ``OUT/_files/``, atomically.

Re-running the same command skips the inputs already done (same content, options and model) and
computes the rest; a killed job loses at most its uncommitted rows (``--commit-every``). A bad
input is an error row, never a failed job; the exit status is 0 even when some inputs failed (the
table says which), 2 when the job could not run.

``--engine local`` (default) runs worker processes here, one per CPU this process may use;
``--engine ray`` runs on Ray Data (``pip install 'seg2reg[ray]'``): an embedded local cluster,
or the cluster at ``--address`` (``auto``, ``ray://head:10001``; see docs/scale-out.md).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn
from rich.text import Text

from seg2reg.cli.console import exit_on_error, fail
from seg2reg.cli.layout_flags import ModelPath, with_layout_flags
from seg2reg.service.core.options import LayoutOptions

BATCH_HINT = "pip install 'seg2reg[batch]'"
ENGINES = ("local", "ray")


def register(app: typer.Typer) -> None:
    """Add the ``batch`` command to the root app."""
    app.command("batch")(with_layout_flags(batch))


class _Rate(ProgressColumn):
    """Inputs per second of this run, and the time left at that rate."""

    def render(self, task: Any) -> Text:
        rate = task.fields.get("rate")
        if not rate:
            return Text("-- img/s  ETA --:--", style="progress.data.speed")
        left = max(0.0, (task.total or 0) - task.completed) / rate
        minutes, seconds = divmod(int(round(left)), 60)
        eta = f"{minutes // 60}:{minutes % 60:02d}:{seconds:02d}"
        return Text(f"{rate:.2f} img/s  ETA {eta}", style="progress.data.speed")


def _check_engine(value: str) -> str:
    if value not in ENGINES:
        raise typer.BadParameter(f"must be one of {', '.join(ENGINES)}, got {value!r}")
    return value


def batch(
    source: Annotated[str, typer.Argument(metavar="INPUT", help="Folder (recursive), glob, manifest or image.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder: the Parquet dataset.")],
    write: Annotated[
        str, typer.Option(help="Per-input files under OUT/_files, comma-separated: json,overlay,plan,mesh.")
    ] = "",
    engine: Annotated[str, typer.Option(help="local (processes here) or ray.", callback=_check_engine)] = "local",
    workers: Annotated[
        Optional[int], typer.Option(min=1, help="Worker processes or Ray actors (default: the CPUs available).")
    ] = None,
    address: Annotated[
        Optional[str], typer.Option(help="Ray cluster to join (auto, ray://host:10001); default: a local one.")
    ] = None,
    model: ModelPath = None,
    retry_failed: Annotated[bool, typer.Option(help="Recompute the inputs whose row is an error.")] = False,
    commit_every: Annotated[int, typer.Option(min=1, help="Rows per committed part file.")] = 256,
    chunk: Annotated[int, typer.Option(min=1, help="Inputs handed to a worker at once.")] = 4,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
    *,
    options: LayoutOptions,
) -> None:
    """Compute the layout of every panorama of INPUT into one Parquet table under OUT (resumable).

    A manifest row's ``camera_height`` and ``options`` override the flags for its input.
    """
    try:
        from seg2reg.service.batch import BatchConfig, LocalEngine, WorkerSetup
    except ModuleNotFoundError as exc:
        raise fail(f"seg2reg batch needs pyarrow (missing module {exc.name!r}): {BATCH_HINT}") from exc
    with exit_on_error():
        setup = WorkerSetup(None if model is None else str(model.resolve()))
        writes = tuple(dict.fromkeys(name.strip() for name in write.split(",") if name.strip()))
        config = BatchConfig(source, out, options, setup, writes, retry_failed, commit_every)
        if engine == "ray":
            from seg2reg.service.batch.ray_engine import RayEngine

            runner: Any = RayEngine(setup, workers=workers, chunk=chunk, address=address)
        else:
            runner = LocalEngine(setup, workers=workers, chunk=chunk)
        report = _run(config, runner, progress)
    typer.echo(
        f"{report.inputs} inputs: {report.skipped} already done, {report.computed} computed "
        f"({report.failed} failed) in {report.seconds:.1f} s -> {escape(str(out))}"
    )


def _run(config: Any, runner: Any, show: bool) -> Any:
    from seg2reg.service.batch import run_batch

    if not show:
        return run_batch(config, runner)
    columns = [
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        _Rate(),
        TextColumn("{task.fields[failed]} failed"),
    ]
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task("batch", total=None, failed=0, rate=None)
        first: list[float] = []

        def update(finished: int, total: int, failed: int) -> None:
            now = time.monotonic()
            if not first:
                first.extend((now, float(finished)))
            elapsed = now - first[0]
            rate = (finished - first[1]) / elapsed if elapsed > 0 and finished > first[1] else None
            bar.update(task, completed=finished, total=total, failed=failed, rate=rate)

        report = run_batch(config, runner, update)
        bar.update(task, description="done")
    return report
