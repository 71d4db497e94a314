"""``seg2reg finetune`` from the command line: bad labels and options are clear errors and nothing is
written; ``--resume`` continues a run with its own recipe."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from seg2reg.cli.main import app
from seg2reg.data.painted import PaintedRooms
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.labelled_folder import write_labelled_folder


def test_a_self_intersecting_label_exits_2_naming_the_file(tmp_path: Path) -> None:
    room = PaintedRooms(1, seed=2, height=64)[0]
    cv2.imwrite(str(tmp_path / "pano.png"), room.image[..., ::-1])
    bowtie = [[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]]
    label = tmp_path / "pano.json"
    label.write_text(json.dumps({"floor_polygon": bowtie, "layout_height": 2.8, "camera_height": 1.6}))
    result = CliRunner().invoke(app, ["finetune", str(tmp_path), "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert str(label) in result.output and "not simple" in result.output
    assert not (tmp_path / "run").exists()


def test_an_out_that_is_a_file_exits_2_saying_so_and_leaves_it(tmp_path: Path) -> None:
    room = PaintedRooms(1, seed=2, height=64)[0]
    cv2.imwrite(str(tmp_path / "pano.png"), room.image[..., ::-1])
    square = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
    label = {"floor_polygon": square, "layout_height": 2.8, "camera_height": 1.6}
    (tmp_path / "pano.json").write_text(json.dumps(label))
    out = tmp_path / "notes.txt"
    out.write_text("mine")
    result = CliRunner().invoke(app, ["finetune", str(tmp_path), "--out", str(out)])
    assert result.exit_code == 2
    assert f"{out}: --out must be a folder" in result.output
    assert out.read_text() == "mine"


def test_a_learning_rate_of_zero_exits_2_before_anything_is_written(tmp_path: Path) -> None:
    labels = write_labelled_folder(tmp_path / "labels", n=2)
    result = CliRunner().invoke(app, ["finetune", str(labels), "--out", str(tmp_path / "run"), "--lr", "0"])
    assert result.exit_code == 2 and "lr must be a number > 0, got 0.0" in result.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_resume_continues_the_run_as_it_was_started_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    labels, run = write_labelled_folder(tmp_path / "labels", n=2), tmp_path / "run"
    monkeypatch.chdir(tmp_path)
    recipe = ["--steps", "3", "--batch-size", "1", "--image-height", "64", "--no-progress"]
    first = CliRunner().invoke(app, ["finetune", "labels", "--out", "run", *recipe])
    assert first.exit_code == 0, first.output
    assert "(3 steps)" in first.stdout and "held-out" not in first.stdout
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    # Only the folders: the recipe comes from the run (a 64-pixel model, 3 steps), not the defaults.
    resumed = CliRunner().invoke(app, ["finetune", str(labels), "--out", str(run), "--resume", "--no-progress"])
    assert resumed.exit_code == 0, resumed.output
    assert "(3 steps)" in resumed.stdout
    assert LayoutPredictor(run / "model.onnx").metadata.input_height == 64
    changed = CliRunner().invoke(app, ["finetune", str(labels), "--out", str(run), "--resume", "--steps", "6"])
    assert changed.exit_code == 2
    assert f"--resume continues {run} as it was started: --steps 3 (given 6)" in changed.stderr
