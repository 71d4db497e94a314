"""``seg2reg compare``: pairing by name, the bootstrap interval against the normal one, and bad reports."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import pytest
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.evaluation.compare import bootstrap_interval, compare_reports
from seg2reg.service.core.errors import InvalidParameterError


def _report(
    scores: dict[str, float], heights: Optional[dict[str, Optional[float]]] = None, model: str = "m"
) -> dict[str, object]:
    heights = heights or {name: 0.1 for name in scores}
    samples = [
        {
            "name": name,
            "secondary": {"iou_2d": iou, "iou_3d": iou, "height_abs_error": heights[name]},
            "primary": {"iou_2d": iou, "iou_3d": iou, "height_abs_error": heights[name]},
        }
        for name, iou in scores.items()
    ]
    return {"model": model, "n": len(samples), "samples": samples}


def test_images_are_paired_by_name_whatever_their_order() -> None:
    a = _report({"r1": 0.5, "r2": 0.7, "r3": 0.9, "only_a": 0.1})
    b = _report({"r3": 0.8, "r1": 0.8, "r2": 0.7, "only_b": 1.0})
    result = compare_reports(a, b, resamples=200)
    # Paired: r1 +0.3, r2 0, r3 −0.1 → mean +0.2 / 3; A's mean (0.5 + 0.7 + 0.9) / 3 = 0.7.
    assert result.n == 3 and result.only_in_a == 1 and result.only_in_b == 1
    assert result.mean_a == pytest.approx(0.7) and result.mean_b == pytest.approx(2.3 / 3)
    assert result.mean_difference == pytest.approx(0.2 / 3)
    assert (result.n_better, result.n_worse, result.n_tied) == (1, 1, 1)
    low, high = result.interval
    assert -0.1 - 1e-12 <= low <= result.mean_difference <= high <= 0.3 + 1e-12


def test_a_constant_difference_has_a_zero_width_interval() -> None:
    a = _report({f"r{i}": 0.5 + 0.01 * i for i in range(20)})
    b = _report({f"r{i}": 0.52 + 0.01 * i for i in range(20)})
    result = compare_reports(a, b)
    assert result.mean_difference == pytest.approx(0.02)
    assert result.interval == pytest.approx((0.02, 0.02))
    assert result.n_better == 20


def test_the_bootstrap_interval_matches_the_normal_one_for_many_images() -> None:
    # Second method: for n = 2,000 differences the mean is near normal, so the 95 % interval is
    # mean ± 1.96 · sd / √n (sd with n in the denominator, as the bootstrap resamples the data).
    differences = np.random.default_rng(7).normal(0.01, 0.05, size=2000)
    low, high = bootstrap_interval(differences, 0.95, 4000)
    half = 1.959964 * differences.std() / np.sqrt(len(differences))
    assert low == pytest.approx(differences.mean() - half, abs=0.12 * half)
    assert high == pytest.approx(differences.mean() + half, abs=0.12 * half)


def _resampled_interval(differences: np.ndarray, confidence: float, resamples: int, seed: int) -> tuple[float, float]:
    # The hand-written interval the module used before scipy's: draw n of n with replacement,
    # take each draw's mean, read the two tail quantiles.
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(differences), size=(resamples, len(differences)))
    means = differences[draws].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(low), float(high)


@pytest.mark.parametrize("confidence", [0.9, 0.95])
def test_scipys_bootstrap_gives_the_hand_written_interval_within_monte_carlo_noise(confidence: float) -> None:
    # A fixed, skewed sample of 40 paired differences (a few big wins, many small losses).
    differences = np.random.default_rng(3).exponential(0.05, size=40) - 0.04
    low, high = bootstrap_interval(differences, confidence, 10_000, seed=11)
    ref_low, ref_high = _resampled_interval(differences, confidence, 10_000, seed=5)
    # Monte Carlo noise of a tail quantile of 10,000 resampled means is 1-3 % of the width over
    # seeds; the "basic" (reflected) interval on this skewed sample is off by ~4.7 %.
    width = ref_high - ref_low
    assert width > 0.01
    assert low == pytest.approx(ref_low, abs=0.035 * width)
    assert high == pytest.approx(ref_high, abs=0.035 * width)
    # Same seed, same interval: a report pair is always summarised the same way.
    assert bootstrap_interval(differences, confidence, 10_000, seed=11) == (low, high)


def test_a_single_image_has_no_interval(tmp_path: Path) -> None:
    result = compare_reports(_report({"r1": 0.5}), _report({"r1": 0.6}))
    assert result.n == 1 and result.mean_difference == pytest.approx(0.1) and result.interval is None
    a = _write(tmp_path / "a.json", _report({"r1": 0.5}))
    b = _write(tmp_path / "b.json", _report({"r1": 0.6}))
    output = _run([str(a), str(b)]).output
    assert "B − A: +0.1000, no interval from a single image" in output and "interval [" not in output


def test_lower_height_error_is_better_and_unknown_heights_are_left_out() -> None:
    a = _report({"r1": 0.5, "r2": 0.5, "r3": 0.5}, {"r1": 0.2, "r2": 0.1, "r3": None})
    b = _report({"r1": 0.5, "r2": 0.5, "r3": 0.5}, {"r1": 0.1, "r2": 0.3, "r3": 0.1})
    result = compare_reports(a, b, metric="height_abs_error", resamples=100)
    assert result.n == 2 and result.n_unknown == 1
    assert result.mean_difference == pytest.approx(0.05)
    assert (result.n_better, result.n_worse) == (1, 1)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"metric": "rmse"}, "metric must be one of"),
        ({"mode": "both"}, "mode must be one of"),
        ({"confidence": 1.0}, "confidence"),
        ({"resamples": 0}, "resamples"),
        ({"resamples": 99}, "resamples must be 100–1,000,000"),
        ({"resamples": 1_000_001}, "resamples must be 100–1,000,000"),
    ],
)
def test_bad_options_are_clear_errors(options: dict[str, object], message: str) -> None:
    report = _report({"r1": 0.5})
    with pytest.raises(InvalidParameterError, match=message):
        compare_reports(report, report, **options)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "0.5", True, [0.5]])
def test_a_metric_that_is_not_a_finite_number_is_refused(value: object) -> None:
    bad = _report({"r1": 0.5, "r2": 0.6})
    bad["samples"][1]["secondary"]["iou_2d"] = value  # type: ignore[index]
    with pytest.raises(InvalidParameterError, match="'r2': secondary iou_2d is .*, not a finite number"):
        compare_reports(_report({"r1": 0.5, "r2": 0.6}), bad)


def test_reports_without_a_common_image_or_with_a_repeated_one_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="share no image"):
        compare_reports(_report({"r1": 0.5}), _report({"r2": 0.5}))
    repeated = _report({"r1": 0.5})
    repeated["samples"] = repeated["samples"] * 2  # type: ignore[operator]
    with pytest.raises(InvalidParameterError, match="scored twice"):
        compare_reports(repeated, _report({"r1": 0.5}))


def _write(path: Path, report: dict[str, object]) -> Path:
    path.write_text(json.dumps(report))
    return path


def _run(args: Sequence[str]):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(app, ["compare", *args])


def test_cli_prints_the_paired_difference_and_writes_json(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.json", _report({"r1": 0.5, "r2": 0.7}, model="old"))
    b = _write(tmp_path / "b.json", _report({"r1": 0.6, "r2": 0.7, "r9": 0.2}, model="new"))
    result = _run([str(a), str(b), "--json", str(tmp_path / "c.json")])
    assert result.exit_code == 0, result.output
    assert "B − A: +0.0500" in result.output and "(model new): 0.6500" in result.output
    assert "better on 1 images, worse on 0, equal on 1" in result.output and "1 only in B" in result.output
    written = json.loads((tmp_path / "c.json").read_text())
    assert written["n"] == 2 and written["mean_difference"] == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("not json", "not a JSON report"),
        ('{"n": 3}', "no per-image samples"),
        ("[1, 2]", "no per-image samples"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ],
)
def test_cli_refuses_a_file_that_is_not_a_report(tmp_path: Path, content: str, message: str) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    good = _write(tmp_path / "good.json", _report({"r1": 0.5}))
    result = _run([str(good), str(bad), "--json", str(tmp_path / "c.json")])
    assert result.exit_code == 2
    assert "error:" in result.stderr and message in result.stderr and str(bad) in result.stderr
    assert not (tmp_path / "c.json").exists()


def test_cli_names_a_missing_file(tmp_path: Path) -> None:
    good = _write(tmp_path / "good.json", _report({"r1": 0.5}))
    result = _run([str(good), str(tmp_path / "absent.json")])
    assert result.exit_code == 2 and "absent.json" in result.stderr


def test_cli_refuses_to_write_the_comparison_over_an_input(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.json", _report({"r1": 0.5, "r2": 0.7}))
    b = _write(tmp_path / "b.json", _report({"r1": 0.6, "r2": 0.7}))
    before = a.read_bytes()
    result = _run([str(a), str(b), "--json", str(tmp_path / "." / "a.json")])
    assert result.exit_code == 2 and "is also an input" in result.stderr
    assert a.read_bytes() == before


def test_cli_says_when_the_comparison_cannot_be_written(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.json", _report({"r1": 0.5, "r2": 0.7}))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = _run([str(a), str(a), "--json", str(blocker / "c.json")])
    assert result.exit_code == 2 and "cannot write" in result.stderr and "Traceback" not in result.output
