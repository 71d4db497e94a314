"""``seg2reg predict``'s inputs (folders, ``--recursive``) and ``--out`` for several images; the help texts."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from seg2reg.cli.main import COMMAND_MODULES, app

runner = CliRunner()


def _predict(*args: object):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["predict", *map(str, args)])


@pytest.fixture()
def nested(tmp_path: Path, panorama_png: bytes) -> Path:
    """``rooms/`` holding no image of its own: ``a/hall.png``, ``b/deep/study.jpg`` and an empty ``c/``."""
    root = tmp_path / "rooms"
    for relative in ("a/hall.png", "b/deep/study.png"):
        (root / relative).parent.mkdir(parents=True, exist_ok=True)
        (root / relative).write_bytes(panorama_png)
    (root / "c").mkdir()
    (root / "c" / "readme.txt").write_text("no image here")
    return root


def test_a_folder_of_subfolders_names_them_without_recursive(
    oracle_model_path: Path, nested: Path, tmp_path: Path
) -> None:
    result = _predict(nested, "--out-dir", tmp_path / "out", "-m", oracle_model_path)
    assert result.exit_code == 2
    assert f"error: {nested}: no images in this folder, but a/, b/ hold some: give --recursive" in result.stderr
    assert "c/" not in result.stderr  # c holds no image
    assert not (tmp_path / "out").exists()


def test_recursive_takes_the_images_of_every_subfolder(oracle_model_path: Path, nested: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = _predict(nested, "--recursive", "--out-dir", out, "-m", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    # The outputs mirror the subfolders: a room group's labels stay in its folder.
    assert sorted(path.relative_to(out).as_posix() for path in out.rglob("*.json")) == [
        "a/hall.json",
        "b/deep/study.json",
    ]


def test_a_grouped_folder_labelled_in_place_keeps_each_label_beside_its_panorama(
    oracle_model_path: Path, nested: Path, panorama_png: bytes
) -> None:
    (nested / "a" / "study.png").write_bytes(panorama_png)  # a second "study" in another room group
    result = _predict(nested, "-r", "--out-dir", nested, "--overlay", nested, "-m", oracle_model_path)
    assert result.exit_code == 0, result.output
    labels = sorted(path.relative_to(nested).as_posix() for path in nested.rglob("*.json"))
    assert labels == ["a/hall.json", "a/study.json", "b/deep/study.json"]
    assert (nested / "b" / "deep" / "study.overlay.png").is_file()


def test_images_beside_subfolders_are_taken_with_a_note(
    oracle_model_path: Path, nested: Path, tmp_path: Path, panorama_png: bytes
) -> None:
    (nested / "top.png").write_bytes(panorama_png)
    out = tmp_path / "out"
    result = _predict(nested, "--out-dir", out, "-m", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    assert [path.name for path in out.iterdir()] == ["top.json"]
    assert f"note: {nested}: skipping the images in a/, b/ (give --recursive)" in result.stderr
    recursive = _predict(nested, "-r", "--out-dir", tmp_path / "all", "-m", oracle_model_path, "--no-secondary")
    assert recursive.exit_code == 0 and "note:" not in recursive.stderr
    written = sorted(path.relative_to(tmp_path / "all").as_posix() for path in (tmp_path / "all").rglob("*.json"))
    assert written == ["a/hall.json", "b/deep/study.json", "top.json"]


def test_a_folder_predicted_again_leaves_out_the_overlays_drawn_beside_its_panoramas(
    oracle_model_path: Path, tmp_path: Path, panorama_png: bytes
) -> None:
    folder = tmp_path / "labels"
    folder.mkdir()
    for stem in ("hall", "study"):
        (folder / f"{stem}.png").write_bytes(panorama_png)
    for run in range(2):
        result = _predict(folder, "--out-dir", folder, "--overlay", folder, "-m", oracle_model_path)
        assert result.exit_code == 0, (run, result.output)
    names = sorted(path.name for path in folder.iterdir())
    assert names == ["hall.json", "hall.overlay.png", "hall.png", "study.json", "study.overlay.png", "study.png"]


def test_files_of_one_image_go_into_the_out_dir_that_is_about_to_be_made(
    oracle_model_path: Path, tmp_path: Path, panorama_png: bytes
) -> None:
    image, out = tmp_path / "hall.png", tmp_path / "new"
    image.write_bytes(panorama_png)
    result = _predict(image, "--out-dir", out, "--overlay", out, "--plan", out, "-m", oracle_model_path)
    assert result.exit_code == 0, result.output
    assert sorted(path.name for path in out.iterdir()) == ["hall.json", "hall.overlay.png", "hall.plan.svg"]


@pytest.mark.parametrize("option", ["--out", "--overlay", "--plan"])
def test_an_output_file_name_for_several_images_is_refused(
    oracle_model_path: Path, nested: Path, tmp_path: Path, option: str
) -> None:
    target = tmp_path / "x.json"
    result = _predict(nested / "a" / "hall.png", nested / "b" / "deep" / "study.png", option, target,
                      "-m", oracle_model_path)  # fmt: skip
    assert result.exit_code == 2
    assert f"{option} {target} must be an existing directory when predicting 2 images" in result.stderr
    assert not target.exists()  # no folder named x.json either


def test_an_existing_folder_named_like_a_file_takes_several_images(
    oracle_model_path: Path, nested: Path, tmp_path: Path
) -> None:
    target = tmp_path / "x.json"
    target.mkdir()
    result = _predict(nested, "-r", "--out", target, "--plan", target, "-m", oracle_model_path, "--no-secondary")
    assert result.exit_code == 0, result.output
    names = sorted(path.relative_to(target).as_posix() for path in target.rglob("*") if path.is_file())
    assert names == ["a/hall.json", "a/hall.plan.svg", "b/deep/study.json", "b/deep/study.plan.svg"]


def _help_texts() -> dict[str, str]:
    """``--help`` of the root app and of every command (by the typer app's own command names)."""
    names = sorted(typer.main.get_command(app).commands)  # type: ignore[attr-defined]
    assert len(names) == len(COMMAND_MODULES)
    texts = {"": runner.invoke(app, ["--help"]).stdout}
    texts.update({name: runner.invoke(app, [name, "--help"]).stdout for name in names})
    return texts


def test_no_help_shows_a_type_beside_a_flag() -> None:
    texts = _help_texts()
    assert "--version" in texts[""] and "--secondary" in texts["predict"]
    for name, text in texts.items():
        assert "<bool>" not in text, name
    assert "<float>" in texts["predict"]  # the types of options that take a value are still shown


def test_the_version_line_has_no_type() -> None:
    line = next(line for line in runner.invoke(app, ["--help"]).stdout.splitlines() if "--version" in line)
    assert line.split("--version")[1].split()[:2] == ["Print", "the"]


def test_serve_help_names_the_page_and_the_endpoints() -> None:
    text = " ".join(runner.invoke(app, ["serve", "--help"], terminal_width=200).stdout.split())
    for endpoint in ("POST /layout", "GET /healthz", "GET /readyz", "GET /docs", "GET /openapi.json", "GET /"):
        assert endpoint in text, endpoint
