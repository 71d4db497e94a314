"""``seg2reg evaluate`` against the oracle model, whose prediction is known exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth import write_sample
from seg2reg.evaluation.evaluate import (
    ModeResult,
    SampleResult,
    _means,
    corner_bucket,
    score_mode,
    summarise,
    visibility_bucket,
)
from seg2reg.service.core.layout import Layout
from tests.service.oracle_model import (
    ORACLE_LAYOUT_HEIGHT,
    ORACLE_ROOM,
    oracle_logits,
    random_panorama,
    write_oracle_model,
)

SHRINK = 0.8
"""The second ground truth is the oracle room shrunk about the camera, with 0.8² of its area.

The rendered prediction P slightly overshoots the room R (the first exterior sample lies
just past each wall), so P ⊇ R ⊇ 0.8·R and IoU(P, 0.8·R) = 0.64·|R|/|P| = 0.64·IoU(P, R).
"""


@pytest.fixture(scope="module")
def oracle_model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The oracle room at a 256×512 logit resolution (fine enough for IoU ≥ 0.97)."""
    return write_oracle_model(tmp_path_factory.mktemp("oracle256") / "oracle.onnx", oracle_logits(256))


@pytest.fixture()
def synthetic_dir(tmp_path: Path) -> Path:
    root = tmp_path / "synthetic"
    for index, (polygon, height) in enumerate(
        [(ORACLE_ROOM, ORACLE_LAYOUT_HEIGHT), (ORACLE_ROOM * SHRINK, ORACLE_LAYOUT_HEIGHT)]
    ):
        sample = LayoutSample(
            image=random_panorama(64, seed=index),
            floor_polygon=polygon,
            layout_height=height,
            camera_height_m=1.5,
            name=f"room{index}",
        )
        write_sample(sample, root, image_format="png")
    return root


def test_corner_buckets_follow_horizonnet() -> None:
    assert [corner_bucket(n) for n in (4, 5, 6, 8, 10, 14)] == ["4", "odd", "6", "8", "10+", "10+"]


def test_visibility_buckets_and_their_means() -> None:
    assert [visibility_bucket(v) for v in (1.0, 0.9995, 0.95, 0.9, 0.5, None)] == [
        "whole",
        "whole",
        "most",
        "most",
        "part",
        "unknown",
    ]

    def sample(name: str, visible: float | None, iou: float) -> SampleResult:
        scored = ModeResult(iou, iou, 0.0, 0.0, 0.0)
        return SampleResult(name, 4, visible, scored, scored, {})

    report = summarise(
        [sample("a", 1.0, 0.9), sample("b", 0.6, 0.5), sample("c", 0.7, 0.4), sample("d", None, 0.2)], {}
    )
    assert report["visible_iou_2d"] == pytest.approx((1.0 + 0.6 + 0.7) / 3)
    by_visibility = report["modes"]["secondary"]["by_visibility"]
    assert sorted(by_visibility) == ["part", "unknown", "whole"]
    assert by_visibility["part"]["n"] == 2 and by_visibility["part"]["iou_2d"] == pytest.approx(0.45)
    assert by_visibility["part"]["visible_iou_2d"] == pytest.approx(0.65)
    assert by_visibility["unknown"]["visible_iou_2d"] is None and by_visibility["whole"]["iou_3d"] == pytest.approx(0.9)
    assert [s["visible_iou_2d"] for s in report["samples"]] == [1.0, 0.6, 0.7, None]


def test_height_errors_by_hand() -> None:
    square = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    sample = LayoutSample(
        image=random_panorama(64), floor_polygon=square, layout_height=2.5, camera_height_m=1.6, name="square"
    )

    def scored(height: float):
        layout = Layout(
            floor_polygon=square,
            layout_height=height,
            camera_height=1.6,
            primary_polygon=square,
            ceiling_polygon=square,
            secondary_cameras=np.zeros((0, 2)),
            plan_source="floor",
            plane_agreement=1.0,
        )
        return score_mode(layout, sample, None)

    tall, low = scored(3.0), scored(2.2)
    assert (tall.height_error, tall.height_abs_error, tall.height_rel_error) == pytest.approx((0.5, 0.5, 0.2))
    assert tall.iou_2d == pytest.approx(1.0) and tall.iou_3d == pytest.approx(2.5 / 3.0)
    means = _means([tall, low, score_mode(None, sample, "no_valid_layout")])
    assert means["height_bias"] == pytest.approx((0.5 - 0.3) / 2)
    assert means["height_abs_error"] == pytest.approx((0.5 + 0.3) / 2)
    assert means["n_invalid"] == 1 and means["iou_2d"] == pytest.approx(2 / 3)
    # The same square: right corner count; only the ceiling line moves (CE, PE > 0), none at 2.5.
    assert (tall.corners, tall.corner_count_error) == (4, 0)
    assert tall.corner_error_pct > 0 and tall.pixel_error_pct > 0
    exact = scored(2.5)
    assert exact.corner_error_pct == pytest.approx(0.0, abs=1e-12) and exact.pixel_error_pct == 0.0
    # The invalid prediction counts as a wrong corner count; CE and PE average the valid two.
    assert means["corners_exact"] == pytest.approx(2 / 3) and means["corners_within_1"] == pytest.approx(2 / 3)
    assert means["corner_error_pct"] == pytest.approx((tall.corner_error_pct + low.corner_error_pct) / 2)
    assert means["pixel_error_pct"] == pytest.approx((tall.pixel_error_pct + low.pixel_error_pct) / 2)


def test_evaluate_reports_known_ious(synthetic_dir: Path, oracle_model_path: Path, tmp_path: Path) -> None:
    report_path, viz = tmp_path / "report.json", tmp_path / "viz"
    result = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            "synthetic",
            "--root",
            str(synthetic_dir),
            "--model",
            str(oracle_model_path),
            "--json",
            str(report_path),
            "--viz",
            str(viz),
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads(report_path.read_text())
    assert report["n"] == 2 and report["test_time_views"] == 1 and report["plan_source"] == "ceiling"
    exact = shapely.Polygon(ORACLE_ROOM * SHRINK).area / shapely.Polygon(ORACLE_ROOM).area
    assert exact == pytest.approx(0.64)
    first, second = report["samples"]
    for mode in ("primary", "secondary"):
        assert first[mode]["iou_2d"] >= 0.97
        assert second[mode]["iou_2d"] == pytest.approx(exact * first[mode]["iou_2d"], abs=0.005)
        # Equal heights: the 3D IoU of the nested prisms equals the 2D IoU.
        assert second[mode]["iou_3d"] == pytest.approx(second[mode]["iou_2d"], abs=0.01)
        assert first[mode]["height_rel_error"] < 0.01
    headline = report["modes"]["secondary"]
    assert report["iou_2d"] == pytest.approx(np.mean([first["secondary"]["iou_2d"], second["secondary"]["iou_2d"]]))
    assert headline["by_corners"]["odd"]["n"] == 2 and headline["n_invalid"] == 0
    # The oracle maps draw the same room on both planes: the ceiling plan is kept, and agrees.
    assert headline["n_ceiling_plans"] == 2 and headline["plane_agreement"] >= 0.97
    # Both rooms are convex around the camera: seen whole.
    assert [s["visible_iou_2d"] for s in (first, second)] == pytest.approx([1.0, 1.0], abs=1e-4)
    assert headline["by_visibility"]["whole"]["n"] == 2 and "part" not in headline["by_visibility"]
    assert "by visibility" in result.output
    assert sorted(p.name for p in viz.iterdir()) == [
        "room0_pano.jpg",
        "room0_top.png",
        "room1_pano.jpg",
        "room1_top.png",
    ]


def test_evaluate_with_the_floor_plan(synthetic_dir: Path, oracle_model_path: Path, tmp_path: Path) -> None:
    report_path = tmp_path / "report.json"
    result = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            "synthetic",
            "--root",
            str(synthetic_dir),
            "--model",
            str(oracle_model_path),
            "--json",
            str(report_path),
            "--plan-source",
            "floor",
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads(report_path.read_text())
    assert report["plan_source"] == "floor" and report["modes"]["secondary"]["n_ceiling_plans"] == 0
    assert [s["secondary"]["plan_source"] for s in report["samples"]] == ["floor", "floor"]
    assert report["samples"][0]["secondary"]["iou_2d"] >= 0.97


def test_evaluate_scores_the_wall_polygon(synthetic_dir: Path, oracle_model_path: Path, tmp_path: Path) -> None:
    reports, printed = {}, {}
    for polygon in ("raw", "walls"):
        report_path = tmp_path / f"{polygon}.json"
        arguments = ["evaluate", "--dataset", "synthetic", "--root", str(synthetic_dir)]
        arguments += ["--model", str(oracle_model_path), "--json", str(report_path), "--polygon", polygon]
        result = CliRunner().invoke(app, arguments)
        assert result.exit_code == 0, result.output
        reports[polygon], printed[polygon] = json.loads(report_path.read_text()), " ".join(result.output.split())
    # The table counts corners of straight walls only: a raw polygon's rendered vertices are none.
    assert "exact, ±1): with --polygon walls only" in printed["raw"]
    assert "exact, ±1): share" in printed["walls"]
    raw, walls = reports["raw"], reports["walls"]
    assert raw["polygon"] == "raw" and walls["polygon"] == "walls"
    # The oracle pentagons come back with their 5 corners; the raw polygon keeps every rendered vertex.
    assert walls["corners_exact"] == 1.0 and raw["corners_exact"] == 0.0
    assert [s["secondary"]["corners"] for s in walls["samples"]] == [5, 5]
    assert walls["iou_2d"] >= raw["iou_2d"] - 0.005 and walls["iou_3d"] >= raw["iou_3d"] - 0.005
    # The first ground truth is the oracle room itself: its corners land within a pixel or two.
    first = walls["samples"][0]["secondary"]
    assert first["corner_error_pct"] < 0.2 and first["pixel_error_pct"] < 1.0
    assert walls["corner_error_pct"] > first["corner_error_pct"]
    assert "CE %" in result.output


def test_evaluate_rejects_unknown_polygon(oracle_model_path: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app,
        ["evaluate", "--dataset", "synthetic", "--root", str(tmp_path), "--model", str(oracle_model_path)]
        + ["--polygon", "dense"],
    )
    assert result.exit_code == 2
    assert "Invalid value for '--polygon'" in result.output and "'dense' is not one of" in result.output


def test_evaluate_rejects_unknown_dataset(oracle_model_path: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["evaluate", "--dataset", "coco", "--root", str(tmp_path), "--model", str(oracle_model_path)]
    )
    assert result.exit_code == 2
    assert (
        "unknown dataset kind 'coco'; choose one of horizonnet, labelled, mp3d-json, synthetic, zind" in result.output
    )


def test_evaluate_help_lists_the_choices() -> None:
    result = CliRunner().invoke(app, ["evaluate", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    for choices in ("<1|2|4>", "<ceiling|floor>", "<walls|raw>"):
        assert choices in result.output
    for kind in ("synthetic", "zind", "horizonnet", "mp3d-json", "labelled"):  # the registry's kinds that read --root
        assert f"{kind} (" in result.output


def test_evaluate_reports_missing_root(oracle_model_path: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["evaluate", "--dataset", "synthetic", "--root", str(tmp_path / "nope"), "--model", str(oracle_model_path)]
    )
    assert result.exit_code == 2
    assert "no such file" in result.output


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("layout_height", float("nan"), "layout_height must be a finite number > 0"),
        ("layout_height", 0, "layout_height must be a finite number > 0"),
        ("camera_height_m", -1, "camera_height_m must be a finite number > 0"),
        ("floor_polygon", [[1, 1], [-1, -1], [1, -1], [-1, 1]], "polygon is not simple"),
        ("floor_polygon", "abc", "floor_polygon"),
        ("image", "../room1.png", "image must be a file name beside the label"),
    ],
)
def test_a_bad_synthetic_label_stops_the_run_and_writes_nothing(
    synthetic_dir: Path, oracle_model_path: Path, tmp_path: Path, field: str, value: object, message: str
) -> None:
    label_path = synthetic_dir / "room1.json"
    label = json.loads(label_path.read_text())
    label[field] = value
    label_path.write_text(json.dumps(label))
    report_path, viz = tmp_path / "report.json", tmp_path / "viz"
    result = CliRunner().invoke(
        app,
        ["evaluate", "--dataset", "synthetic", "--root", str(synthetic_dir), "--model", str(oracle_model_path)]
        + ["--json", str(report_path), "--viz", str(viz)],
    )
    assert result.exit_code == 2, result.output
    assert "room1.json" in result.stderr and message in result.stderr and "Traceback" not in result.output
    # room0 was scored and drawn before room1 failed: none of its pictures is left behind.
    assert not report_path.exists() and not viz.exists()
    assert sorted(path.name for path in tmp_path.iterdir()) == ["synthetic"]


def test_evaluate_says_when_its_report_cannot_be_written_before_scoring(
    synthetic_dir: Path, oracle_model_path: Path, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = CliRunner().invoke(
        app,
        ["evaluate", "--dataset", "synthetic", "--root", str(synthetic_dir), "--model", str(oracle_model_path)]
        + ["--json", str(blocker / "report.json")],
    )
    assert result.exit_code == 2 and "cannot write" in result.stderr
    assert "scoring" not in result.output and "2D IoU" not in result.output
