"""``seg2reg compare``: two ``seg2reg evaluate`` reports on the same images, paired image by image.

Two models' means on a few dozen rooms differ by chance as well as by skill. Pairing the images
removes the spread between rooms (an easy room is easy for both), and a bootstrap over the
images says how far the mean difference could move with another draw of rooms: the percentile
interval of the mean of the per-image differences B − A over ``resamples`` draws of n images
with replacement. Images are matched by their report name; unmatched ones are counted, not scored.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from seg2reg.evaluation.evaluate import MODES
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.json_text import parse_json

HIGHER_IS_BETTER = {"iou_2d": True, "iou_3d": True, "height_abs_error": False}
"""The per-image metrics a comparison can pair, and which direction is better."""

METRICS = tuple(HIGHER_IS_BETTER)
DEFAULT_CONFIDENCE = 0.95
DEFAULT_RESAMPLES = 10_000
RESAMPLES_RANGE = (100, 1_000_000)
"""Bootstrap draws allowed: fewer give no stable percentile; more hold gigabytes of means for nothing."""

Report = Mapping[str, Any]


@dataclass(frozen=True)
class Comparison:
    """Report B against report A on the images both scored.

    Attributes:
        metric, mode: what was paired (``METRICS``; ``evaluation.MODES``).
        n: images paired (in both reports, with the metric known in both).
        mean_a, mean_b: means of the metric over those images.
        mean_difference: mean of B − A (positive: B scores higher).
        interval: (low, high) bootstrap percentile interval of ``mean_difference``; None for a
            single image, whose resamples are all that image and say nothing about the spread.
        confidence: the interval's coverage, in (0, 1).
        resamples: bootstrap draws behind ``interval``.
        n_better, n_worse, n_tied: images on which B is better, worse, equal (by ``HIGHER_IS_BETTER``).
        only_in_a, only_in_b: images one report has and the other lacks.
        n_unknown: images in both whose metric is missing in either (height of an invalid layout).
    """

    metric: str
    mode: str
    n: int
    mean_a: float
    mean_b: float
    mean_difference: float
    interval: Optional[tuple[float, float]]
    confidence: float
    resamples: int
    n_better: int
    n_worse: int
    n_tied: int
    only_in_a: int
    only_in_b: int
    n_unknown: int


def load_report(path: Union[str, Path]) -> Report:
    """A report written by ``seg2reg evaluate --json``.

    Raises:
        InvalidParameterError: the file is not JSON or has no per-image ``samples``; the message names it.
    """
    try:
        report = parse_json(Path(path).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidParameterError(f"{path}: not a JSON report: {exc}") from exc
    except RecursionError as exc:
        raise InvalidParameterError(f"{path}: not a JSON report: nested too deeply") from exc
    if not isinstance(report, dict) or not isinstance(report.get("samples"), list):
        raise InvalidParameterError(f"{path}: not a `seg2reg evaluate --json` report (no per-image samples)")
    return report


def per_image(report: Report, metric: str, mode: str, label: str = "report") -> dict[str, Any]:
    """Image name → the metric's value (None where unknown) in ``mode``.

    Raises:
        InvalidParameterError: a sample lacks the name, the mode or the metric, a name repeats, or a
            value is neither null nor a finite number.
    """
    values: dict[str, Any] = {}
    for sample in report["samples"]:
        try:
            name, value = sample["name"], sample[mode][metric]
        except (KeyError, TypeError) as exc:
            raise InvalidParameterError(f"{label}: a sample has no {mode} {metric}") from exc
        if not isinstance(name, str):
            raise InvalidParameterError(f"{label}: an image name is {name!r}, not a string")
        if name in values:
            raise InvalidParameterError(f"{label}: image {name!r} is scored twice")
        if value is not None and not _is_finite_number(value):
            raise InvalidParameterError(f"{label}: image {name!r}: {mode} {metric} is {value!r}, not a finite number")
        values[name] = value
    return values


def _is_finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


def bootstrap_interval(
    differences: NDArray[np.float64],
    confidence: float = DEFAULT_CONFIDENCE,
    resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile interval of the mean of ``differences`` (n,) over ``resamples`` draws of n with replacement.

    ``scipy.stats.bootstrap`` (percentile method) draws the resamples from a generator seeded
    with ``seed``, 1,000 at a time, so a given report pair always gets the same interval.
    """
    result = stats.bootstrap(
        (np.asarray(differences, dtype=np.float64),),
        np.mean,
        n_resamples=resamples,
        batch=1000,
        confidence_level=confidence,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    low, high = result.confidence_interval
    return float(low), float(high)


def compare_reports(
    report_a: Report,
    report_b: Report,
    metric: str = "iou_2d",
    mode: str = "secondary",
    confidence: float = DEFAULT_CONFIDENCE,
    resamples: int = DEFAULT_RESAMPLES,
    labels: tuple[str, str] = ("report A", "report B"),
) -> Comparison:
    """Pair the images of two reports and compare their ``metric`` in ``mode`` (B − A).

    Raises:
        InvalidParameterError: unknown metric or mode, confidence outside (0, 1), resamples outside
            ``RESAMPLES_RANGE``, a malformed report, or no image with the metric known in both.
    """
    _check_options(metric, mode, confidence, resamples)
    a = per_image(report_a, metric, mode, labels[0])
    b = per_image(report_b, metric, mode, labels[1])
    common = [name for name in a if name in b]
    known = [name for name in common if a[name] is not None and b[name] is not None]
    if not known:
        raise InvalidParameterError(f"{labels[0]} and {labels[1]} share no image with a known {mode} {metric}")
    values_a = np.array([a[name] for name in known], dtype=np.float64)
    values_b = np.array([b[name] for name in known], dtype=np.float64)
    differences = values_b - values_a
    gain = differences if HIGHER_IS_BETTER[metric] else -differences
    return Comparison(
        metric=metric,
        mode=mode,
        n=len(known),
        mean_a=float(values_a.mean()),
        mean_b=float(values_b.mean()),
        mean_difference=float(differences.mean()),
        interval=bootstrap_interval(differences, confidence, resamples) if len(known) > 1 else None,
        confidence=confidence,
        resamples=resamples,
        n_better=int((gain > 0).sum()),
        n_worse=int((gain < 0).sum()),
        n_tied=int((gain == 0).sum()),
        only_in_a=len(a) - len(common),
        only_in_b=len(b) - len(common),
        n_unknown=len(common) - len(known),
    )


def _check_options(metric: str, mode: str, confidence: float, resamples: int) -> None:
    if metric not in HIGHER_IS_BETTER:
        raise InvalidParameterError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    if mode not in MODES:
        raise InvalidParameterError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if not 0.0 < confidence < 1.0:
        raise InvalidParameterError(f"confidence must be in (0, 1), got {confidence}")
    low, high = RESAMPLES_RANGE
    if not low <= resamples <= high:
        raise InvalidParameterError(f"resamples must be {low:,}–{high:,}, got {resamples:,}")
