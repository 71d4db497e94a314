"""How well ``Layout.confidence`` ranks and predicts the true 2D IoU (``seg2reg evaluate``).

* ``spearman``: Spearman's ρ between confidence and IoU (Pearson's r of their average ranks).
* ``auroc``: the area under the ROC curve of confidence as a detector of bad layouts (IoU below a
  threshold): the probability that a random bad layout gets a lower confidence than a random
  good one, ties counting half.
* ``reliability_table``: confidence bins against the mean true IoU of the layouts in each
  (a calibrated confidence has mean confidence ≈ mean IoU in every bin).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import rankdata

BAD_IOU = 0.7
"""A layout below this 2D IoU is one a person should check (the AUROC's positive class)."""

RELIABILITY_BINS = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Edges of the reliability table's confidence bins (the last bin includes 1)."""


def spearman(confidence: ArrayLike, iou: ArrayLike) -> Optional[float]:
    """Spearman's ρ; None for fewer than 3 pairs or a constant side."""
    a, b = rankdata(np.asarray(confidence, float)), rankdata(np.asarray(iou, float))
    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    return float(np.corrcoef(a, b)[0, 1])


def auroc(confidence: ArrayLike, iou: ArrayLike, threshold: float = BAD_IOU) -> Optional[float]:
    """P(confidence of a bad layout < confidence of a good one), ties ½; None without both kinds."""
    score = -np.asarray(confidence, float)  # bad layouts should score high
    bad = np.asarray(iou, float) < threshold
    n_bad, n_good = int(bad.sum()), int((~bad).sum())
    if n_bad == 0 or n_good == 0:
        return None
    ranks = rankdata(score)
    return float((ranks[bad].sum() - n_bad * (n_bad + 1) / 2) / (n_bad * n_good))


def reliability_table(
    confidence: ArrayLike, iou: ArrayLike, edges: Sequence[float] = RELIABILITY_BINS
) -> list[dict[str, object]]:
    """One row per non-empty bin [lo, hi): ``bin``, ``n``, ``mean_confidence``, ``mean_iou``,
    ``share_below`` (of IoU < ``BAD_IOU``)."""
    c, y = np.asarray(confidence, float), np.asarray(iou, float)
    rows = []
    for index, (low, high) in enumerate(zip(edges[:-1], edges[1:])):
        last = index == len(edges) - 2
        chosen = (c >= low) & ((c <= high) if last else (c < high))
        if chosen.any():
            rows.append(
                {
                    "bin": f"[{low:.2f}, {high:.2f}{']' if last else ')'}",
                    "n": int(chosen.sum()),
                    "mean_confidence": float(c[chosen].mean()),
                    "mean_iou": float(y[chosen].mean()),
                    "share_below": float((y[chosen] < BAD_IOU).mean()),
                }
            )
    return rows


def confidence_report(confidence: Sequence[Optional[float]], iou: Sequence[float]) -> Optional[dict[str, object]]:
    """``spearman``, ``auroc_iou_below_0.7`` and ``reliability`` of the layouts that have a
    confidence (invalid layouts, IoU 0, have none and are left out); None when none has."""
    pairs = [(c, y) for c, y in zip(confidence, iou) if c is not None]
    if not pairs:
        return None
    c, y = np.array(pairs, dtype=float).T
    return {
        "n": len(pairs),
        "spearman": spearman(c, y),
        "auroc_iou_below_0.7": auroc(c, y, BAD_IOU),
        "mean_abs_error": float(np.mean(np.abs(c - y))),
        "reliability": reliability_table(c, y),
    }
