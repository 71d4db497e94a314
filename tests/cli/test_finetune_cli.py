"""``seg2reg finetune`` from the command line: a bad label is a clear error and nothing is written."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from seg2reg.cli.main import app
from seg2reg.data.painted import PaintedRooms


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
