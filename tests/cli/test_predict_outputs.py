"""``seg2reg predict`` writing the overlay, plan, mesh and HorizonNet files, for one image or many."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from seg2reg.cli import predict as predict_module
from seg2reg.cli.main import app
from seg2reg.data.horizonnet_folders import corners_to_layout, load_horizonnet_dir, read_label_cor
from seg2reg.service.core.errors import Seg2RegError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.outputs import OUTPUT_FORMATS
from seg2reg.service.outputs import mesh as mesh_module
from seg2reg.service.outputs.document import LayoutResponse

runner = CliRunner()
SVG = {"svg": "http://www.w3.org/2000/svg"}


def _predict(*args: object):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["predict", *map(str, args)])


@pytest.fixture()
def photos(tmp_path: Path, panorama_png: bytes) -> Path:
    """A folder of two 64×128 panoramas, ``hall.png`` and ``study.png``, and a text file."""
    folder = tmp_path / "photos"
    folder.mkdir()
    for name in ("hall.png", "study.png"):
        (folder / name).write_bytes(panorama_png)
    (folder / "notes.txt").write_text("not an image")
    return folder


def _svg_polygon(path: Path) -> np.ndarray:
    root = ET.fromstring(path.read_bytes())
    points = root.find("svg:g[@id='plan']/svg:polygon[@id='floor']", SVG).get("points")
    return np.array([pair.split(",") for pair in points.split()], dtype=float)


def test_one_image_writes_every_output(oracle_model_path: Path, photos: Path, tmp_path: Path) -> None:
    trimesh = pytest.importorskip("trimesh", reason="the mesh extra is not installed")
    out = tmp_path / "out"
    result = _predict(
        photos / "hall.png", "--out", out / "layout.json", "--overlay", out / "o.png", "--plan", out / "p.svg",
        "--mesh", out / "m.glb", "--model", oracle_model_path, "--no-secondary",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["layout.json", "m.glb", "o.png", "p.svg"]
    document = LayoutResponse.model_validate_json((out / "layout.json").read_text())
    overlay = cv2.imread(str(out / "o.png"))
    assert overlay.shape == (64, 128, 3)  # the input's own resolution
    np.testing.assert_allclose(_svg_polygon(out / "p.svg"), document.floor_polygon, atol=1e-4)
    scene = trimesh.load(str(out / "m.glb"), process=False)
    assert sorted(scene.geometry) == ["ceiling", "floor", "walls"]
    assert scene.geometry["floor"].area == pytest.approx(document.area_m2, rel=1e-3)
    assert f"-> {out / 'layout.json'}, {out / 'o.png'}, {out / 'p.svg'}, {out / 'm.glb'}:" in result.stdout


def test_horizonnet_format_writes_the_json_and_label_cor_beside_it(
    oracle_model_path: Path, photos: Path, tmp_path: Path
) -> None:
    out = tmp_path / "layout.json"
    reference = tmp_path / "reference.json"
    assert _predict(photos / "hall.png", "-o", reference, "-m", oracle_model_path, "--no-secondary").exit_code == 0
    result = _predict(
        photos / "hall.png", "-o", out, "-m", oracle_model_path, "--no-secondary", "--format", "horizonnet"
    )
    assert result.exit_code == 0, result.output
    document = json.loads(out.read_text())
    assert set(document) == {"z0", "z1", "uv"} and document["z0"] == 50.0 and document["z1"] < 0
    label = read_label_cor(tmp_path / "label_cor" / "layout.txt", 128, 64)
    polygon, height = corners_to_layout(label, 128, 64)
    expected = LayoutResponse.model_validate_json(reference.read_text())
    assert len(document["uv"]) == 2 * expected.num_corners == 2 * len(polygon)
    assert height == pytest.approx(expected.layout_height, abs=1e-3)  # camera 1.6 m: canonical = metres
    polygon, truth = orient_counterclockwise(polygon), np.array(expected.floor_polygon)
    start = int(np.argmin(np.hypot(*(truth - polygon[0]).T)))
    np.testing.assert_allclose(polygon, np.roll(truth, -start, axis=0), atol=1e-3)


def test_a_folder_into_out_dir_is_a_horizonnet_dataset_for_evaluate(
    oracle_model_path: Path, photos: Path, tmp_path: Path
) -> None:
    results = tmp_path / "results"
    result = _predict(photos, "--out-dir", results, "-m", oracle_model_path, "--format", "horizonnet")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in results.iterdir()) == ["hall.json", "label_cor", "study.json"]
    assert sorted(p.name for p in (results / "label_cor").iterdir()) == ["hall.txt", "study.txt"]
    shutil.copytree(photos, results / "img", ignore=shutil.ignore_patterns("*.txt"))
    assert [sample.name for sample in load_horizonnet_dir(results)] == ["hall", "study"]
    evaluated = runner.invoke(
        app, ["evaluate", "--dataset", "horizonnet", "--root", str(results), "--model", str(oracle_model_path)]
    )
    assert evaluated.exit_code == 0, evaluated.output


def test_several_images_write_each_output_into_its_folder(
    oracle_model_path: Path, photos: Path, tmp_path: Path
) -> None:
    results = tmp_path / "results"
    result = _predict(
        photos / "hall.png", photos / "study.png", "--out-dir", results, "--overlay", results, "--plan", results,
        "-m", oracle_model_path, "--no-secondary",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in results.iterdir())
    assert names == [
        "hall.json",
        "hall.overlay.png",
        "hall.plan.svg",
        "study.json",
        "study.overlay.png",
        "study.plan.svg",
    ]
    one = tmp_path / "one"
    assert _predict(photos / "hall.png", "--out-dir", one, "-m", oracle_model_path).exit_code == 0
    assert [p.name for p in one.iterdir()] == ["hall.json"]  # --out-dir is a folder even for one image


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--out", "a.json", "--out-dir", "d"], "give --out or --out-dir, not both"),
        ([], "nothing to write"),
        (["--plan", "p.svg", "--format", "horizonnet"], "--format horizonnet needs --out or --out-dir"),
        (
            ["--out", "a.json", "--plan", "a.json"],
            "--plan a.json: the plan output is image/svg+xml, its name must end in .svg",
        ),
        (["--format", "yaml", "--out", "a.json"], "Invalid value for '--format'"),
    ],
)
def test_conflicting_outputs_are_refused(
    oracle_model_path: Path,
    photos: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    arguments: list,
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    result = _predict(photos / "hall.png", "-m", oracle_model_path, *arguments)
    assert result.exit_code == 2 and message in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


@pytest.mark.parametrize(
    ("option", "name", "wanted"),
    [
        ("--overlay", "y.jpg", ".png"),
        ("--plan", "y.png", ".svg"),
        ("--mesh", "y.gltf", ".glb"),
        ("--out", "y", ".json"),
    ],
)
def test_a_file_named_for_another_format_is_refused(
    oracle_model_path: Path, photos: Path, tmp_path: Path, option: str, name: str, wanted: str
) -> None:
    result = _predict(photos / "hall.png", option, tmp_path / name, "-m", oracle_model_path)
    assert result.exit_code == 2 and f"its name must end in {wanted}" in result.stderr
    assert not (tmp_path / name).exists()
    upper = tmp_path / f"Y{wanted.upper()}"  # the suffix in any case
    assert _predict(photos / "hall.png", option, upper, "-m", oracle_model_path, "--no-secondary").exit_code == 0
    assert upper.is_file()


def test_the_flags_are_the_registrys_formats() -> None:
    files = [name for name, output in OUTPUT_FORMATS.items() if not output.document]
    assert files == ["overlay", "plan", "mesh"] and list(predict_module.DOCUMENTS) == ["json", "horizonnet"]
    help_text = _predict("--help").output
    for name in files:
        assert f"--{name}" in help_text


def test_an_output_never_replaces_an_input(oracle_model_path: Path, photos: Path) -> None:
    result = _predict(photos / "hall.png", "--overlay", photos / "hall.png", "-m", oracle_model_path)
    assert result.exit_code == 2 and "an output and an input" in result.stderr


def test_a_folder_without_images_is_refused(oracle_model_path: Path, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    result = _predict(tmp_path / "empty", "--out-dir", tmp_path / "out", "-m", oracle_model_path)
    assert result.exit_code == 2 and "no .jpg/" in result.stderr


def test_without_the_mesh_extra_nothing_is_written(
    oracle_model_path: Path, photos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "trimesh", None)
    result = _predict(
        photos / "hall.png", "-o", tmp_path / "a.json", "--mesh", tmp_path / "a.glb", "-m", oracle_model_path
    )
    assert result.exit_code == 2 and 'pip install "seg2reg[mesh]"' in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


def test_an_image_whose_mesh_fails_gets_no_file_at_all(
    oracle_model_path: Path, photos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("trimesh", reason="the mesh extra is not installed")

    def refuse(*args: object, **kwargs: object) -> bytes:
        raise Seg2RegError("the mesh could not be made")

    refusing = dataclasses.replace(mesh_module.FORMAT, write=refuse)
    monkeypatch.setattr(predict_module, "OUTPUT_FORMATS", {**OUTPUT_FORMATS, "mesh": refusing})
    out = tmp_path / "out"
    result = _predict(photos, "--out-dir", out, "--overlay", out, "--mesh", out, "-m", oracle_model_path)
    assert result.exit_code == 2
    assert f"error: {photos / 'hall.png'}: the mesh could not be made" in result.stderr
    assert not out.exists()
