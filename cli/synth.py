"""``seg2reg synth``: write synthetic room panoramas with exact layout labels."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from seg2reg.cli.console import exit_on_error, fail

_CONTACT_SHEET_SAMPLES = 16


def synth(
    out: Path = typer.Option(..., "--out", help="Output folder (created if missing)."),
    n: int = typer.Option(..., "--n", min=1, help="Number of samples."),
    size: str = typer.Option("512x1024", "--size", help="Image size HEIGHTxWIDTH (width = 2·height)."),
    seed: int = typer.Option(0, "--seed", min=0, help="First seed; samples use seeds seed … seed+n−1."),
    workers: int = typer.Option(1, "--workers", min=1, help="Worker processes."),
    image_format: str = typer.Option("jpg", "--format", help="Image format: jpg or png."),
    contact_sheet: Optional[Path] = typer.Option(
        None, "--contact-sheet", help="Also write a PNG (or JPEG) grid of the first 16 samples here."
    ),
    config_path: Optional[Path] = typer.Option(
        None,
        "--config",
        help="YAML/JSON file of generator settings (SynthConfig fields, e.g. "
        "'adjacent_room_probability: 1.0'); the others keep their defaults.",
    ),
) -> None:
    """Render N synthetic rooms (image + JSON label with seed, generator version and settings) into OUT."""
    from seg2reg.data.synth.batch import check_contact_sheet_path, parse_size, write_contact_sheet, write_dataset
    from seg2reg.data.synth.config import SynthConfig, load_synth_config
    from seg2reg.data.synth.storage import load_sample

    with exit_on_error():
        height, width = parse_size(size)
        config = load_synth_config(config_path) if config_path is not None else SynthConfig()
        if image_format not in ("jpg", "png"):
            raise fail(f"--format must be jpg or png, got {image_format!r}")
        if contact_sheet is not None:
            check_contact_sheet_path(contact_sheet)
        started = time.perf_counter()
        step = max(1, n // 20)

        def report(done: int) -> None:
            if done % step == 0 or done == n:
                rate = done / (time.perf_counter() - started)
                print(f"{done}/{n} samples ({rate:.1f}/s)", file=sys.stderr, flush=True)

        seeds = range(seed, seed + n)
        write_dataset(out, seeds, height, width, config, workers=workers, image_format=image_format, on_done=report)
        if contact_sheet is not None:
            first = [load_sample(out / f"synth-{s}.json") for s in list(seeds)[:_CONTACT_SHEET_SAMPLES]]
            write_contact_sheet(contact_sheet, first)
            typer.echo(f"contact sheet: {contact_sheet}")
    typer.echo(f"wrote {n} samples to {out}")


def register(app: typer.Typer) -> None:
    """Add ``synth`` to the root app."""
    app.command("synth")(synth)
