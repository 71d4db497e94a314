"""Regenerate every figure the README and the docs show (numbers, tables, pictures), timings aside.

    python docs/figures.py                  # rewrite the figures in place
    python docs/figures.py --check          # regenerate into a temporary folder, list what differs
    python docs/figures.py --only json-example web-page --tiers fast data browser slow

A figure in a Markdown file sits between ``<!-- figure:NAME -->`` and ``<!-- /figure:NAME -->``
(inline in a sentence or around a block); a picture is a file under ``docs/images/``. Each figure
has a tier: ``fast`` (the bundled example and the code), ``data`` (the real panoramas of
``$SEG2REG_DATA``, default ``../shared/data``), ``browser`` (headless Chromium and
chromium-driver), ``slow`` (minutes: the accuracy and tilt tables). ``tests/test_figures.py``
checks the first three and, with ``SEG2REG_SLOW_FIGURES=1``, the slow one. Text is compared
exactly (it is printed at the precision the page shows); pictures by what a person sees
(``figure_pictures.py``). Timings are machine-dependent and never a figure.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import figure_pictures  # noqa: E402
import figure_tables  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = ("README.md", "MODEL_CARD.md", "docs/*.md")
TIERS = ("fast", "data", "browser", "slow")
EXAMPLE = "examples/synthetic_room.jpg"
_BLOCK = re.compile(r"<!-- figure:([a-z0-9-]+) -->(.*?)<!-- /figure:\1 -->", re.DOTALL)


@dataclass(frozen=True)
class TextFigure:
    """Text between markers: ``make(context)`` gives it (a block starts and ends with a newline)."""

    name: str
    tier: str
    make: Callable[["Context"], str]


@dataclass(frozen=True)
class FileFigure:
    """Files under the repository: ``make(context, out)`` writes them into ``out`` at their paths;
    ``differences(committed, fresh)`` says how a committed file differs from a fresh one."""

    name: str
    tier: str
    paths: tuple[str, ...]
    make: Callable[["Context", Path], None]
    differences: Callable[[Path, Path], list[str]]


class Context:
    """What several figures share, computed once: the example's CLI outputs, the predictor."""

    def __init__(self, work: Path) -> None:
        self.work = work
        self._cache: dict[str, Any] = {}

    def once(self, key: str, make: Callable[[], Any]) -> Any:
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def example(self) -> dict[str, Path]:
        """The README's command on the bundled example, run in-process: its JSON, overlay and plan."""
        return self.once("example", lambda: predict_files(ROOT / EXAMPLE, self.work / "example"))

    def layout(self, image: Path, **options: Any) -> Any:
        """The bundled model's layout of ``image`` with these ``LayoutOptions`` fields, computed once."""
        from seg2reg.service.core.options import LayoutOptions

        key = f"layout {image} {sorted(options.items())}"
        return self.once(key, lambda: self.predictor().predict(image, LayoutOptions(**options)))

    def predictor(self) -> Any:
        from seg2reg.service.runtime.predictor import LayoutPredictor

        return self.once("predictor", LayoutPredictor)


def predict_files(image: Path, out: Path, *options: str) -> dict[str, Path]:
    """``seg2reg predict IMAGE --out J --overlay O --plan P [OPTIONS]`` through the CLI itself."""
    from typer.testing import CliRunner

    from seg2reg.cli.main import app

    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "layout.json", "overlay": out / "overlay.png", "plan": out / "plan.svg"}
    argv = ["predict", str(image), "--out", str(paths["json"]), "--overlay", str(paths["overlay"])]
    result = CliRunner().invoke(app, [*argv, "--plan", str(paths["plan"]), *options])
    if result.exit_code != 0:
        raise RuntimeError(f"seg2reg {' '.join(argv)} failed: {result.output}")
    return paths


# -- the figures of the bundled example ---------------------------------------------------------------

JSON_LINES = (
    ("schema_version", "units"),
    ("floor_polygon",),
    ("layout_height", "camera_height", "area_m2", "num_corners"),
    ("wall_lengths_m",),
    ("plan_source", "plane_agreement"),
    ("confidence", "wall_confidence"),
    ("alignment",),
    ("primary_polygon",),
    ("model",),
    ("timing_ms",),
    ("warnings",),
)
"""The keys of the JSON example, a line each group; a key not listed gets a line of its own."""
JSON_WIDTH = 110
"""The JSON example's lines are broken at this width where they can be."""
SHOWN_ITEMS = 3
"""A list in the JSON example shows its first items, then ``"..."``."""


def _shortened(key: str, value: Any) -> Any:
    if key == "timing_ms":  # machine-dependent: the keys only
        return {stage: "..." for stage in value}
    if isinstance(value, list) and len(value) > SHOWN_ITEMS:
        return [*value[:SHOWN_ITEMS], "..."]
    return value


def _wrapped(item: str) -> str:
    """A long ``"key": {...}`` line broken after commas, its next lines under the first value."""
    if len(item) <= JSON_WIDTH or ": {" not in item:
        return item
    indent = " " * (item.index(": {") + 4)
    return textwrap.fill(item, JSON_WIDTH, subsequent_indent=indent, break_long_words=False, break_on_hyphens=False)


def json_example(context: Context) -> str:
    """The layout JSON of the README's quickstart, its lists shortened, one line per group of keys."""
    document = json.loads(context.example()["json"].read_text(encoding="utf-8"))
    groups = [[key for key in line if key in document] for line in JSON_LINES]
    listed = {key for line in JSON_LINES for key in line}
    groups = [group for group in groups if group] + [[key] for key in document if key not in listed]
    items = [", ".join(f"{json.dumps(k)}: {json.dumps(_shortened(k, document[k]), ensure_ascii=False)}" for k in g)
             for g in groups]  # fmt: skip
    text = "{" + ",\n ".join(_wrapped(item) for item in items) + "}"
    return figure_tables.block(f"```json\n{text}\n```")


def example_room(context: Context) -> str:
    """The README's sentence on the example room: its corners, area and height."""
    document = json.loads(context.example()["json"].read_text(encoding="utf-8"))
    return f"{document['num_corners']} corners, {document['area_m2']:.2f} m², height {document['layout_height']:.2f} m"


def make_example_pictures(context: Context, out: Path) -> None:
    files = context.example()
    figure_pictures.save_jpeg(files["overlay"], out / "docs/images/example-overlay.jpg")
    (out / "docs/images/example-plan.svg").write_bytes(files["plan"].read_bytes())


def settings_list(context: Context) -> str:
    """Every ``SEG2REG_*`` setting of ``ServiceSettings``: variable, default, description."""
    return figure_tables.block(figure_tables.settings_table())


def available_tiers() -> tuple[str, ...]:
    """The tiers this machine can make: ``data`` needs ``$SEG2REG_DATA``, ``browser`` Chromium."""
    missing = {"data": not figure_tables.data_dir().is_dir(), "browser": figure_pictures.chromium() is None}
    return tuple(tier for tier in TIERS if not missing.get(tier, False))


FIGURES: tuple[Any, ...] = (
    TextFigure("example-room", "fast", example_room),
    TextFigure("json-example", "fast", json_example),
    TextFigure("settings", "fast", settings_list),
    FileFigure(
        "example-pictures", "fast", ("docs/images/example-overlay.jpg", "docs/images/example-plan.svg"),
        make_example_pictures, figure_pictures.differences,
    ),
    TextFigure("mp3d-bathroom", "data", figure_tables.mp3d_bathroom),
    FileFigure(
        "mp3d-bathroom-plan", "data", ("docs/images/mp3d-bathroom-plan.svg",),
        figure_tables.make_mp3d_plan, figure_pictures.differences,
    ),
    TextFigure("alignment-demos", "data", figure_tables.alignment_demos),
    TextFigure("alignment-demos-off", "data", figure_tables.alignment_demos_off),
    TextFigure("plan-sources", "data", figure_tables.plan_sources),
    TextFigure("demo-agreement", "data", figure_tables.demo_agreement),
    FileFigure(
        "web-page", "browser", figure_pictures.SCREENSHOT_PATHS,
        figure_pictures.make_screenshots, figure_pictures.differences,
    ),
    TextFigure("accuracy", "slow", figure_tables.accuracy_table),
    TextFigure("polygons", "slow", figure_tables.polygon_table),
    TextFigure("height-errors", "slow", figure_tables.height_errors),
    TextFigure("tilt", "slow", figure_tables.tilt_table),
)  # fmt: skip
"""Every figure, by name (``--only``)."""


# -- finding, rewriting and checking them -------------------------------------------------------------


def documents(root: Path) -> list[Path]:
    return sorted({path for pattern in DOCUMENTS for path in root.glob(pattern)})


def blocks(root: Path) -> dict[str, list[tuple[Path, str]]]:
    """Each text figure's committed text, by name: ``(document, text)`` per place it appears."""
    found: dict[str, list[tuple[Path, str]]] = {}
    for document in documents(root):
        for match in _BLOCK.finditer(document.read_text(encoding="utf-8")):
            found.setdefault(match.group(1), []).append((document, match.group(2)))
    return found


def select(names: list[str] | None, tiers: tuple[str, ...]) -> list[Any]:
    unknown = sorted(set(names or []) - {figure.name for figure in FIGURES})
    if unknown:
        raise SystemExit(f"unknown figure(s) {', '.join(unknown)}: {', '.join(f.name for f in FIGURES)}")
    return [f for f in FIGURES if f.tier in tiers and (not names or f.name in names)]


def stale(figures: list[Any], root: Path = ROOT, work: Path | None = None) -> list[str]:
    """What differs between the figures committed under ``root`` and those the code gives now."""
    with tempfile.TemporaryDirectory() as temporary:
        work = work or Path(temporary)
        context, committed, problems = Context(work / "context"), blocks(root), []
        for figure in figures:
            if isinstance(figure, TextFigure):
                problems += _text_problems(figure, committed.get(figure.name, []), context, root)
                continue
            figure.make(context, work / "fresh")
            for path in figure.paths:
                if not (root / path).is_file():
                    problems.append(f"{path}: missing (figure {figure.name})")
                    continue
                problems += [f"{path}: {problem}" for problem in figure.differences(root / path, work / "fresh" / path)]
        return problems


def _text_problems(figure: TextFigure, places: list[tuple[Path, str]], context: Context, root: Path) -> list[str]:
    if not places:
        return [f"figure {figure.name}: no '<!-- figure:{figure.name} -->' block in {', '.join(DOCUMENTS)}"]
    fresh = figure.make(context)
    return [
        f"{document.relative_to(root)}: figure {figure.name} is stale:\n  committed {text!r}\n  the code  {fresh!r}"
        for document, text in places
        if text != fresh
    ]


def regenerate(figures: list[Any], root: Path = ROOT) -> list[Path]:
    """Rewrite the figures under ``root`` in place; the files changed."""
    changed = []
    with tempfile.TemporaryDirectory() as temporary:
        context = Context(Path(temporary) / "context")
        texts = {f.name: f.make(context) for f in figures if isinstance(f, TextFigure)}
        for document in documents(root):
            old = document.read_text(encoding="utf-8")
            new = _BLOCK.sub(lambda m: _replace(m, texts), old)
            if new != old:
                document.write_text(new, encoding="utf-8")
                changed.append(document)
        for figure in (f for f in figures if isinstance(f, FileFigure)):
            figure.make(context, Path(temporary) / "fresh")
            for path in figure.paths:  # a picture that looks the same is left as it is
                fresh = Path(temporary) / "fresh" / path
                if not (root / path).is_file() or figure.differences(root / path, fresh):
                    (root / path).write_bytes(fresh.read_bytes())
                    changed.append(root / path)
    return changed


def _replace(match: re.Match[str], texts: dict[str, str]) -> str:
    name = match.group(1)
    return match.group(0) if name not in texts else f"<!-- figure:{name} -->{texts[name]}<!-- /figure:{name} -->"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="report stale figures, change nothing")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="these figures only")
    parser.add_argument("--tiers", nargs="+", choices=TIERS, help="default: every tier this machine can make")
    args = parser.parse_args(argv)
    tiers = tuple(args.tiers or available_tiers())
    if set(TIERS) - set(tiers):
        print(f"not made: the {', '.join(sorted(set(TIERS) - set(tiers)))} figures", file=sys.stderr)
    figures = select(args.only, tiers)
    if args.check:
        problems = stale(figures)
        print("\n".join(problems) or f"{len(figures)} figures up to date")
        return 1 if problems else 0
    for path in regenerate(figures):
        print(f"rewrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
