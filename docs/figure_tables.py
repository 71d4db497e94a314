"""The figures computed from the settings model, the demo panoramas and the evaluation sets (``docs/figures.py``).

Each function takes the figures' shared context and returns the text between its markers; the
real panoramas come from ``$SEG2REG_DATA`` (default ``../shared/data`` beside the clone).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shlex
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA_ENV = "SEG2REG_DATA"
MP3D_LABEL = "demo_panos/with_gt/mp3d_1LXtFkjw3qL_4b77e304d83943999198c3cd4457512c.json"
TILTED_DEMOS = (
    ("HorizonNet's tilted demo", "horizonnet_demo_unaligned.png"),
    ("LayoutNet's tilted demo", "layoutnet_demo_unaligned.png"),
    ("HorizonNet's aligned demo", "horizonnet_demo_aligned.png"),
    ("LayoutNet's aligned demo", "layoutnet_demo_aligned.png"),
)
PLAN_SOURCE_DEMO = "dulanet_fig_001.jpg"


def data_dir() -> Path:
    """``$SEG2REG_DATA`` (relative: to the current folder), else ``../shared/data`` beside the clone."""
    configured = os.environ.get(DATA_ENV, "").strip()
    return Path(configured).expanduser().resolve() if configured else ROOT.parent / "shared" / "data"


def _markdown_table(header: tuple[str, ...], rows: list[tuple[Any, ...]]) -> str:
    """A Markdown table; a cell may hold no pipe (GitHub and MkDocs would read it differently)."""
    cells = [str(cell) for row in rows for cell in row]
    if any("|" in cell for cell in cells):
        raise ValueError(f"a table cell holds a pipe: {next(cell for cell in cells if '|' in cell)!r}")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(map(str, row)) + " |" for row in rows]) + "\n"


def block(text: str) -> str:
    """A figure that stands apart: blank lines between it and its markers (Markdown sees no HTML block)."""
    return "\n\n" + text.strip("\n") + "\n\n"


def minus(number: str) -> str:
    """A printed number with the typographic minus the docs use."""
    return number.replace("-", "−")


# -- the settings -------------------------------------------------------------------------------------


def env_default(field: Any) -> str:
    """A setting's default as its environment variable would spell it (blank: unset)."""
    value = field.get_default(call_default_factory=True)
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (frozenset, set)):
        return ",".join(sorted(str(item).lower() for item in value))
    if isinstance(value, list):
        return json.dumps(value)
    return str(value)


def settings_table() -> str:
    """Every field of ``ServiceSettings``: its variable, its default and its description."""
    from seg2reg.service.rest.settings import ENV_PREFIX, ServiceSettings

    rows = []
    for name, field in ServiceSettings.model_fields.items():
        default = env_default(field)
        description = " ".join(field.description.split())
        rows.append((f"`{ENV_PREFIX}{name.upper()}`", f"`{default}`" if default else "unset", description))
    return _markdown_table(("variable", "default", "what it sets"), rows)


# -- the demo panoramas -------------------------------------------------------------------------------


def mp3d_bathroom(context: Any) -> str:
    """The README's sentence on the MatterportLayout bathroom: corners, area and 2D IoU with its label."""
    from seg2reg.data.panoannotator import load_panoannotator_file
    from seg2reg.service.core.metrics import iou_2d

    label = data_dir() / MP3D_LABEL
    layout = context.layout(label.with_suffix(".png"))
    iou = iou_2d(layout.floor_polygon, load_panoannotator_file(label).floor_polygon)
    return f"{layout.n_vertices} corners, {layout.area_m2:.2f} m² (2D IoU {iou:.2f} against its human label)"


def make_mp3d_plan(context: Any, out: Path) -> None:
    from figures import predict_files

    files = predict_files((data_dir() / MP3D_LABEL).with_suffix(".png"), context.work / "mp3d")
    target = out / "docs/images/mp3d-bathroom-plan.svg"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(files["plan"].read_bytes())


def _tilted_demos(context: Any) -> list[tuple[str, Any, Any]]:
    """Each tilted or aligned demo's title and its layouts with ``align`` auto (the default) and off."""
    folder = data_dir() / "demo_panos/no_gt"
    return [
        (title, context.layout(folder / name), context.layout(folder / name, align="off"))
        for title, name in TILTED_DEMOS
    ]


def alignment_demos(context: Any) -> str:
    """The tilt estimated on the four demo panoramas and their plane agreement with and without alignment."""
    rows = []
    for title, auto, off in _tilted_demos(context):
        tilt = float(np.degrees(np.arccos(np.clip(auto.alignment.rotation[2, 2], -1.0, 1.0))))
        action = "applied" if auto.alignment_applied else "skipped"
        pitch = f" (pitch {minus(f'{auto.alignment.pitch_deg:.2f}')}°)" if auto.alignment_applied else ""
        rows.append(
            (title, f"{tilt:.2f}°{pitch}, {action}", f"{auto.plane_agreement:.3f}", f"{off.plane_agreement:.3f}")
        )
    header = ("panorama", "estimated tilt", "plane agreement, `--align auto`", "`--align off`")
    return block(_markdown_table(header, rows))


def alignment_demos_off(context: Any) -> str:
    """The wrong rooms of the tilted demos without alignment, against their levelled areas."""
    tilted = [(auto, off) for title, auto, off in _tilted_demos(context) if auto.alignment_applied]
    heights = sorted({f"{off.layout_height:.2f}" for _, off in tilted})
    off_areas = " and ".join(f"{off.area_m2:.2f}" for _, off in tilted)
    levelled = " and ".join(f"{auto.area_m2:.2f}" for auto, _ in tilted)
    return f"layout height {' and '.join(heights)} m, areas of {off_areas} m² against {levelled} m² levelled"


def demo_agreement(context: Any) -> str:
    """The range of ``plane_agreement`` over the demo panoramas (default options), and the tilted ones'."""
    images = sorted(path for path in (data_dir() / "demo_panos").glob("*/*") if path.suffix in (".jpg", ".png"))
    values = [context.layout(path).plane_agreement for path in images]
    tilted = " and ".join(
        f"{auto.plane_agreement:.2f}" for _, auto, _ in _tilted_demos(context) if auto.alignment_applied
    )
    return f"{min(values):.2f}–{max(values):.2f} on the demo panoramas, the two tilted ones {tilted}"


def plan_sources(context: Any) -> str:
    """``dulanet_fig_001`` traced from the ceiling line and from the floor line."""
    from seg2reg.service.core.options import LayoutOptions

    image, predictor, rows = data_dir() / "demo_panos/no_gt" / PLAN_SOURCE_DEMO, context.predictor(), []
    for source in ("ceiling", "floor"):
        walls = predictor.predict(image, LayoutOptions(plan_source=source, include_primary=True))
        raw = predictor.predict(image, LayoutOptions(plan_source=source, polygon="raw"))
        primary = _area(walls.primary_polygon)
        name = f"{source} (default)" if source == "ceiling" else source
        rows.append((name, walls.n_vertices, f"{walls.area_m2:.2f} m²", f"{raw.area_m2:.2f} m²", f"{primary:.2f} m²"))
    header = ("plan source", "corners", "area", "dense polygon before the wall fit", "primary camera only")
    return block(_markdown_table(header, rows))


def _area(polygon: Any) -> float:
    x, y = np.asarray(polygon, float).T
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


# -- the slow tables ----------------------------------------------------------------------------------

ACCURACY_ROWS = (
    ("synthetic test, 100 rooms", "seg2reg synth --out synth_test --n 100 --seed 5000000 --size 512x1024",
     "seg2reg evaluate --dataset synthetic --root synth_test"),
    ("ZInD sample, 13 primary panos, raw layouts", None,
     "seg2reg evaluate --dataset zind --root $SEG2REG_DATA/zind_sample"),
    ("ZInD sample, 26 panos, visible layouts", None,
     "seg2reg evaluate --dataset zind --root $SEG2REG_DATA/zind_sample --zind-layout visible --zind-all-panos"),
    ("MatterportLayout example", None, f"seg2reg evaluate --dataset mp3d-json --root $SEG2REG_DATA/{MP3D_LABEL}"),
)  # fmt: skip
"""The README's accuracy table: each row's data, the command that makes its set (or None) and the evaluation."""


def _seg2reg(command: str, cwd: Path) -> None:
    """One documented ``seg2reg`` command, ``$SEG2REG_DATA`` expanded, run in-process from ``cwd``."""
    from typer.testing import CliRunner

    from seg2reg.cli.main import app

    argv = shlex.split(command.replace("$SEG2REG_DATA", str(data_dir())))[1:]
    previous = Path.cwd()
    os.chdir(cwd)
    try:
        result = CliRunner().invoke(app, argv)
    finally:
        os.chdir(previous)
    if result.exit_code != 0:
        raise RuntimeError(f"{command} failed: {result.output[-2000:]}")


def _scores(report: dict[str, Any], mode: str) -> str:
    return f"{report['modes'][mode]['iou_2d']:.3f} / {report['modes'][mode]['iou_3d']:.3f}"


SHORT_NAMES = ("synthetic test (100)", "ZInD raw (13)", "ZInD visible (26)", "MatterportLayout example")
"""The accuracy rows' names in docs/accuracy.md."""


def _report(context: Any, row: int, extra: str = "") -> dict[str, Any]:
    """The ``--json`` report of row ``row``'s documented evaluation with ``extra`` options, computed once."""

    def evaluate() -> dict[str, Any]:
        work, (_, make, command) = context.work / "accuracy", ACCURACY_ROWS[row]
        work.mkdir(parents=True, exist_ok=True)
        if make:
            context.once(f"made {make}", lambda: _seg2reg(make, work))
        name = f"report{row}{extra.replace(' ', '').replace('-', '_')}.json"
        _seg2reg(f"{command}{extra} --json {name}", work)
        return json.loads((work / name).read_text(encoding="utf-8"))

    return context.once(f"report {row}{extra}", evaluate)


def accuracy_table(context: Any) -> str:
    """The README's accuracy table: each documented command run, its ``--json`` report read."""
    rows = []
    for n, (data, make, evaluate) in enumerate(ACCURACY_ROWS):
        default, floor = _report(context, n), _report(context, n, " --plan-source floor")
        command = f"`{make} && {evaluate}`" if make else f"`{evaluate}`"
        rows.append((data, command, _scores(default, "primary"), f"**{_scores(default, 'secondary')}**",
                     _scores(floor, "secondary")))  # fmt: skip
    header = ("data", "command", "primary only", "default (32 secondary cameras)", "`--plan-source floor`")
    return block(_markdown_table(header, rows))


def _share(value: float) -> str:
    return f"{value:.2f}".rstrip("0").rstrip(".")


def polygon_table(context: Any) -> str:
    """docs/accuracy.md's raw and wall polygons scored by the same commands (default options)."""
    rows = []
    for n, name in enumerate(SHORT_NAMES):
        for polygon, report in (("raw", _report(context, n)), ("walls", _report(context, n, " --polygon walls"))):
            ious = [f"{report['iou_2d']:.4f}", f"{report['iou_3d']:.4f}"]
            ious = [f"**{iou}**" for iou in ious] if polygon == "walls" else ious
            corners = f"{_share(report['corners_exact'])} / {_share(report['corners_within_1'])}"
            rows.append((name if polygon == "raw" else "", polygon, *ious, corners,
                         f"{report['corner_error_pct']:.3f}", f"{report['pixel_error_pct']:.3f}"))  # fmt: skip
    header = ("data", "polygon", "2D IoU", "3D IoU", "corners exact / ±1", "CE %", "PE %")
    return block(_markdown_table(header, rows))


def height_errors(context: Any) -> str:
    """Mean |layout height error| of the default and the floor plan, per accuracy row."""
    names = ("synthetic", "ZInD raw", "ZInD visible", "MP3D")
    errors = [
        (_report(context, n)["height_abs_error"], _report(context, n, " --plan-source floor")["height_abs_error"])
        for n in range(len(names))
    ]
    return ", ".join(f"{name} {default:.3f} / {floor:.3f}" for name, (default, floor) in zip(names, errors))


def _bench(name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TILT_ROOMS, TILT_SIZE = 20, 512
"""``python bench/alignment_accuracy.py --rooms 20 --size 512``, as docs/alignment.md quotes it."""


def tilt_table(context: Any) -> str:
    """``bench/alignment_accuracy.py``'s mean 2D IoU per tilt bucket, with and without alignment."""
    bench = _bench("alignment_accuracy")
    reference, rows = bench.measure(context.predictor(), TILT_ROOMS, TILT_SIZE)
    lines = []
    for (low, high), row in rows.items():
        off, auto = float(np.mean(row["off"])), float(np.mean(row["auto"]))
        lines.append((f"{low:g}–{high:g}°", f"{off:.4f}", f"{auto:.4f}", minus(f"{auto - reference:+.4f}"),
                      f"{row['applied']} of {TILT_ROOMS}"))  # fmt: skip
    intro = (
        f"The floor plan of a tilted capture matches the upright one's (`python bench/alignment_accuracy.py\n"
        f"--rooms {TILT_ROOMS} --size {TILT_SIZE}`: {TILT_ROOMS} synthetic test rooms, each tilted once per bucket at "
        f"a random azimuth,\nbundled model, mean 2D IoU against the exact room; upright {reference:.4f}):\n\n"
    )
    header = ("tilt", "`--align off`", "`--align auto`", "auto − upright", "levelled")
    return block(intro + _markdown_table(header, lines))
