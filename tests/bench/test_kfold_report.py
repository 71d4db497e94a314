"""``bench/kfold_report.py``: the K-fold tables, on a ``results.json`` whose means and rankings are
known by hand."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from kfold_report import pooled_confidence, pooled_samples, report_tables  # noqa: E402


def _samples(pairs: list[tuple[float, float]]) -> list[dict]:
    return [{"secondary": {"confidence": c, "iou_2d": iou}} for c, iou in pairs]


def _reversed(pairs: list[tuple[float, float]]) -> list[dict]:
    """The confidences in reverse order against the same IoUs."""
    return _samples([(c, iou) for (c, _), (_, iou) in zip(pairs[::-1], pairs)])


def _fold(parent: float, tuned: float, samples: list[tuple[float, float]]) -> dict:
    scores = {"raw": {"n": len(samples), "iou_2d": tuned}, "visible": {"n": len(samples), "iou_2d": tuned}}
    run = {"n_train": 10, "minutes": 5.0, **scores, "synthetic": {"iou_2d": 0.9}, "mp3d": {"iou_2d": 0.8}}
    return {
        "runs": {"train-all": run, "train-4": {"raw": {"iou_2d": parent}}},
        "parent": {"raw": {"iou_2d": parent}, "visible": {"iou_2d": parent}},
        "parent_samples": {"raw": _samples(samples), "visible": _samples(samples)},
        "finetuned_samples": {"raw": _reversed(samples), "visible": _samples(samples)},
    }


RESULTS = {
    "setup": {"recipe": {"image_height": None}},
    "folds": [["complete_room_01"], ["complete_room_02", "complete_room_03"]],
    "bundled_forgetting": {"synthetic": {"iou_2d": 0.95}, "mp3d": {"iou_2d": 0.85}},
    "fold0": _fold(0.5, 0.6, [(0.9, 0.9), (0.2, 0.3)]),
    "fold1": _fold(0.7, 0.9, [(0.8, 0.8), (0.6, 0.5), (None, 0.0)]),
}


def test_the_fold_table_has_each_fold_and_the_mean_of_folds() -> None:
    tables = report_tables(RESULTS)
    assert "| 0 | 01 | 2 | 10 | 0.500 → 0.600 | 0.500 → 0.600 |" in tables
    assert "| 1 | 02, 03 | 3 | 10 | 0.700 → 0.900 | 0.700 → 0.900 |" in tables
    assert "| mean of folds | | | | 0.600 → 0.750 | 0.600 → 0.750 |" in tables  # (0.5 + 0.7) / 2, (0.6 + 0.9) / 2
    assert "| 0 | 0.500 | – | – | 0.600 |" in tables  # the curve: 4 panoramas measured, 8 and 16 not
    assert "| bundled | 0.950 | 0.850 | |" in tables and "| fold 1 | 0.900 | 0.800 | 5.0 |" in tables


def test_the_confidence_table_pools_the_folds_and_leaves_out_invalid_layouts() -> None:
    parent = pooled_samples(RESULTS, "parent", "raw")
    assert len(parent) == 5
    quality = pooled_confidence(parent)
    # confidence 0.9, 0.8, 0.6, 0.2 against IoU 0.9, 0.8, 0.5, 0.3: the same order; the layout
    # without a confidence is left out.
    assert quality["n"] == 4 and quality["spearman"] == 1.0 and quality["auroc_iou_below_0.7"] == 1.0
    # fine-tuned raw, each fold's confidences reversed: (0.2, 0.9), (0.9, 0.3), (0.6, 0.5), (0.8, 0.0).
    reversed_quality = pooled_confidence(pooled_samples(RESULTS, "finetuned", "raw"))
    # Ranks (1, 4), (4, 2), (2, 3), (3, 1): Σd² = 18, ρ = 1 − 6·18 / (4·15) = −0.8.
    assert reversed_quality["n"] == 4 and abs(reversed_quality["spearman"] + 0.8) < 1e-12
    tables = report_tables(RESULTS)
    assert "| bundled, raw | 4 | 1.000 | 1.000 |" in tables
    assert "| fine-tuned, visible | 4 | 1.000 | 1.000 |" in tables
