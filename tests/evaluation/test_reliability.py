"""The confidence-quality figures of ``seg2reg evaluate`` against independent computations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.stats import spearmanr

from seg2reg.evaluation.reliability import auroc, confidence_report, reliability_table, spearman


def _pairwise_auroc(confidence: np.ndarray, iou: np.ndarray, threshold: float) -> float:
    """Every (bad, good) pair: 1 when the bad layout is less confident, ½ on a tie."""
    bad, good = confidence[iou < threshold], confidence[iou >= threshold]
    wins = [1.0 if b < g else 0.5 if b == g else 0.0 for b, g in itertools.product(bad, good)]
    return float(np.mean(wins))


def test_spearman_matches_scipy_with_ties() -> None:
    rng = np.random.default_rng(3)
    confidence = np.round(rng.uniform(size=40), 1)  # many ties
    iou = confidence + rng.normal(0, 0.2, 40)
    assert spearman(confidence, iou) == pytest.approx(spearmanr(confidence, iou).statistic)
    assert spearman([0.5, 0.5, 0.5], [0.1, 0.2, 0.3]) is None


def test_auroc_is_the_share_of_well_ordered_pairs() -> None:
    rng = np.random.default_rng(4)
    iou = rng.uniform(0.3, 1.0, 50)
    confidence = np.round(iou + rng.normal(0, 0.15, 50), 1)
    assert auroc(confidence, iou, 0.7) == pytest.approx(_pairwise_auroc(confidence, iou, 0.7))
    assert auroc([0.2, 0.9], [0.5, 0.95]) == 1.0 and auroc([0.9, 0.2], [0.5, 0.95]) == 0.0
    assert auroc([0.5, 0.6], [0.8, 0.9]) is None  # no bad layout


def test_reliability_table_bins_by_hand() -> None:
    confidence = [0.1, 0.55, 0.58, 0.95, 1.0]
    iou = [0.2, 0.6, 0.8, 0.9, 0.97]
    rows = reliability_table(confidence, iou, edges=(0.0, 0.5, 0.6, 1.0))
    assert [r["n"] for r in rows] == [1, 2, 2]
    assert rows[1]["mean_iou"] == pytest.approx(0.7) and rows[1]["mean_confidence"] == pytest.approx(0.565)
    assert rows[1]["share_below"] == pytest.approx(0.5)  # 0.6 < 0.7, 0.8 is not
    assert rows[2]["bin"] == "[0.60, 1.00]" and rows[2]["mean_iou"] == pytest.approx(0.935)


def test_report_leaves_out_layouts_without_confidence() -> None:
    report = confidence_report([None, 0.9, 0.4, 0.8], [0.0, 0.95, 0.5, 0.85])
    assert report is not None and report["n"] == 3
    assert report["spearman"] == pytest.approx(1.0) and report["auroc_iou_below_0.7"] == 1.0
    assert report["mean_abs_error"] == pytest.approx((0.05 + 0.1 + 0.05) / 3)
    assert confidence_report([None], [0.0]) is None
