"""The figures the README and the docs show are those the code gives now (``docs/figures.py``).

Each tier is regenerated into a temporary folder and compared with the committed figures: the
``fast`` tier always, ``data`` with ``$SEG2REG_DATA``, ``browser`` with Chromium and its driver,
``slow`` (minutes) only with ``SEG2REG_SLOW_FIGURES=1``. The comparison itself is tested on
copies edited to be stale.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import sys
from pathlib import Path

import pytest
from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parents[1]
SLOW_ENV = "SEG2REG_SLOW_FIGURES"


def _load():
    spec = importlib.util.spec_from_file_location("figures", ROOT / "docs" / "figures.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["figures"] = module  # figure_tables imports it by that name
    spec.loader.exec_module(module)
    return module


figures = _load()


def _tier(name: str) -> list:
    return figures.select(None, (name,))


def test_every_figure_has_its_place_and_every_marker_its_figure() -> None:
    committed = figures.blocks(ROOT)
    texts = {figure.name for figure in figures.FIGURES if isinstance(figure, figures.TextFigure)}
    assert sorted(committed) == sorted(texts)
    for figure in figures.FIGURES:
        if isinstance(figure, figures.FileFigure):
            assert all((ROOT / path).is_file() for path in figure.paths), figure.name
    assert {figure.tier for figure in figures.FIGURES} == set(figures.TIERS)


def test_the_fast_figures_are_current() -> None:
    assert figures.stale(_tier("fast")) == []


def test_the_figures_of_the_real_panoramas_are_current(shared_data_dir: Path) -> None:
    assert figures.stale(_tier("data")) == []


@pytest.mark.slow
def test_the_screenshots_are_current() -> None:
    pytest.importorskip("selenium", reason="selenium is not installed (the test extra has it)")
    if figures.figure_pictures.chromium() is None:
        pytest.skip("Chromium and its driver are absent: apt-get install chromium chromium-driver")
    assert figures.stale(_tier("browser")) == []


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get(SLOW_ENV) != "1", reason=f"minutes of CPU: set {SLOW_ENV}=1")
def test_the_slow_figures_are_current(shared_data_dir: Path) -> None:
    assert figures.stale(_tier("slow")) == []


@pytest.fixture()
def clone(tmp_path: Path) -> Path:
    """A copy of the committed documents and pictures, to be edited."""
    for pattern in (*figures.DOCUMENTS, "docs/images/*"):
        for path in ROOT.glob(pattern):
            (tmp_path / path.relative_to(ROOT)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, tmp_path / path.relative_to(ROOT))
    return tmp_path


def test_an_edited_number_and_json_are_reported_stale_and_regenerated(clone: Path) -> None:
    readme, fields = clone / "README.md", clone / "docs" / "layout-fields.md"
    committed = figures.blocks(clone)["example-room"][0][1]
    area = committed.split(", ")[1]  # "9.38 m²"
    readme.write_text(readme.read_text().replace(f"-->{committed}<", f"-->{committed.replace(area, '9.99 m²')}<"))
    fields.write_text(fields.read_text().replace('"num_corners": ', '"num_corners": 1'))
    chosen = figures.select(["example-room", "json-example"], figures.TIERS)
    problems = figures.stale(chosen, root=clone)
    assert len(problems) == 2
    assert problems[0].startswith("README.md: figure example-room is stale") and "9.99 m²" in problems[0]
    assert problems[1].startswith("docs/layout-fields.md: figure json-example is stale")
    changed = figures.regenerate(chosen, root=clone)
    assert sorted(changed) == sorted([readme, fields])
    assert figures.blocks(clone)["example-room"][0][1] == committed
    assert readme.read_text() == (ROOT / "README.md").read_text()


def test_a_figure_without_its_markers_is_reported(clone: Path) -> None:
    fields = clone / "docs" / "layout-fields.md"
    fields.write_text(fields.read_text().replace("<!-- figure:json-example -->", ""))
    problems = figures.stale(figures.select(["json-example"], figures.TIERS), root=clone)
    assert problems == [
        "figure json-example: no '<!-- figure:json-example -->' block in " + ", ".join(figures.DOCUMENTS)
    ]


def _edited(image: Image.Image, box: tuple[int, int, int, int]) -> Image.Image:
    copy = image.convert("RGB")
    ImageDraw.Draw(copy).rectangle(box, fill=(0, 0, 0))
    return copy


def test_a_picture_is_stale_when_a_reader_would_see_a_change() -> None:
    pictures = figures.figure_pictures
    overlay = Image.open(ROOT / "docs/images/example-overlay.jpg")
    width, height = overlay.size
    assert pictures.image_differences(overlay, overlay) == []
    recoded = ROOT / "docs/images/example-overlay.jpg"
    assert pictures.image_differences(Image.open(recoded), overlay.convert("RGB").quantize(64)) == []  # not by pixels
    covered = _edited(overlay, (0, 0, width // 4, height // 4))  # a sixteenth of the picture blacked out
    assert "looks different" in pictures.image_differences(overlay, covered)[0]
    taller = overlay.resize((width, int(height * 1.1)))
    assert pictures.image_differences(overlay, taller) == [
        f"{width}×{height} pixels, the code gives {width}×{int(height * 1.1)}"
    ]


def test_a_plan_is_stale_when_a_text_or_a_coordinate_changes(tmp_path: Path) -> None:
    committed = ROOT / "docs/images/example-plan.svg"
    svg = committed.read_text()
    wall = re.search(r">(\d+\.\d\d m)<", svg).group(1)  # the first wall's label
    first = re.search(r'points="(-?\d+\.\d+)', svg).group(1)  # the first coordinate, 4 decimals
    cases = {
        "label": (svg.replace(f">{wall}<", ">99.99 m<", 1), "text"),
        "points": (svg.replace(f'points="{first}', f'points="1{first.lstrip("-")}', 1), "points"),
        "rounding": (svg.replace(f'points="{first}', f'points="{first}1', 1), None),
    }
    for name, (text, expected) in cases.items():
        (tmp_path / f"{name}.svg").write_text(text)
        found = figures.figure_pictures.differences(committed, tmp_path / f"{name}.svg")
        assert (found == []) if expected is None else (expected in found[0]), (name, found)


def test_a_screenshot_s_texts_are_compared_exactly(tmp_path: Path) -> None:
    committed = ROOT / "docs/images/screenshots.json"
    texts = json.loads(committed.read_text())
    assert texts["web-page.png"]["area"].endswith(" m²")
    texts["editor-after.jpg"]["corners"] = "9"
    (tmp_path / "screenshots.json").write_text(json.dumps(texts))
    found = figures.figure_pictures.differences(committed, tmp_path / "screenshots.json")
    assert len(found) == 1 and found[0].startswith("editor-after.jpg: committed")


def _settings_rows() -> list[tuple[str, str, str]]:
    """The committed settings list (docs/service.md): variable, default as written, description."""
    (document, text), *_ = figures.blocks(ROOT)["settings"]
    cells = [line.strip("| ").split(" | ") for line in text.strip().splitlines()[2:]]
    return [(variable.strip("`"), default.strip("`"), description) for variable, default, description in cells]


def test_the_settings_list_is_every_field_of_service_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every field, in order, with its description; each default, set as its variable, gives the default."""
    from seg2reg.service.rest.settings import ENV_PREFIX, ServiceSettings

    fields = ServiceSettings.model_fields
    rows = _settings_rows()
    assert [row[0] for row in rows] == [f"{ENV_PREFIX}{name.upper()}" for name in fields]
    for variable, _, _ in rows:
        monkeypatch.delenv(variable, raising=False)
    baseline = ServiceSettings()
    for (variable, default, description), (name, field) in zip(rows, fields.items()):
        assert description == " ".join(field.description.split()) and len(description) > 10, variable
        if default == "unset":
            assert getattr(baseline, name) is None, variable
            continue
        monkeypatch.setenv(variable, default)
        assert getattr(ServiceSettings(), name) == getattr(baseline, name), variable
        monkeypatch.delenv(variable)
