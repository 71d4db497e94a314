"""Fit the mapping of ``Layout.confidence`` (``seg2reg.service.core.confidence``) on rendered rooms.

Renders ``--n`` rooms from each of two seed ranges no model was trained on (training uses seeds
below 1,000,000; the synthetic test sets 5,000,000–5,399,999 and 7,000,000–): seeds 6,000,000–
with the default generator and 6,100,000– with the fine-tuning stage's neighbouring rooms,
closets and hallways (``configs/default-finetune.yaml``), where layouts fail more often. Each
room runs the bundled model once; its layout (``evaluate.SCORING_OPTIONS`` with
``polygon="walls"``, the corners ``predict`` returns) gives the signals and the true 2D IoU.
The fit is a logistic regression of the IoU (cross-entropy with the IoU as a soft label, a
small L2 penalty on standardised features, each coefficient on the side ``SIGNS`` gives); the
coefficients it prints, in the raw features, are pasted into ``service/core/confidence.py`` as
``CONFIDENCE_INTERCEPT`` and ``CONFIDENCE_COEFFICIENTS``.

    python bench/fit_confidence.py --n 200 --out bench/confidence_fit.json

``--rows FILE`` keeps the measured rows (JSON lines) and reuses those already there.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from seg2reg.data.synth.config import SynthConfig
from seg2reg.data.synth.generator import generate_sample
from seg2reg.evaluation.evaluate import SCORING_OPTIONS
from seg2reg.evaluation.reliability import auroc, spearman
from seg2reg.service.core.confidence import CONFIDENCE_COEFFICIENTS
from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.runtime.predictor import LayoutPredictor

SEED_RANGES = {"default": 6_000_000, "neighbours": 6_100_000}
NEIGHBOURS = SynthConfig(
    adjacent_room_probability=0.8,
    adjacent_floor_probability=0.5,
    adjacent_wall_probability=0.3,
    hallway_probability=0.05,
    closet_probability=0.12,
    plain_closet_probability=0.75,
)
L2 = 1e-2
"""Penalty on the standardised coefficients (the fit has ~400 rooms for 6 features)."""

_predictor: LayoutPredictor | None = None


def _measure(job: tuple[str, int]) -> dict[str, object]:
    """One room: its signals, confidence cost and true IoUs (walls and raw polygon)."""
    global _predictor
    if _predictor is None:
        _predictor = LayoutPredictor(intra_op_threads=1)
    kind, seed = job
    sample = generate_sample(seed, 512, 1024, NEIGHBOURS if kind == "neighbours" else None)
    outputs = _predictor.predict_outputs(sample.image, SCORING_OPTIONS).outputs
    row: dict[str, object] = {"kind": kind, "seed": seed}
    try:
        walls = _predictor.layout_from_outputs(outputs, SCORING_OPTIONS.replace(polygon="walls"))
        raw = _predictor.layout_from_outputs(outputs, SCORING_OPTIONS)
    except NoValidLayoutError:
        return {**row, "invalid": True}
    assert walls.confidence_signals is not None
    return {
        **row,
        "features": walls.confidence_signals.features(),
        "iou_walls": iou_2d(walls.floor_polygon, sample.floor_polygon),
        "iou_raw": iou_2d(raw.floor_polygon, sample.floor_polygon),
        "confidence_ms": walls.timings_ms["confidence"],
        "engine_ms": walls.timings_ms["total"],
    }


def collect(n: int, rows_path: Path | None, workers: int) -> list[dict[str, object]]:
    """The rows of ``n`` rooms per seed range, reusing those in ``rows_path``."""
    known: dict[tuple[str, int], dict[str, object]] = {}
    if rows_path is not None and rows_path.exists():
        for line in rows_path.read_text().splitlines():
            row = json.loads(line)
            known[(row["kind"], row["seed"])] = row
    jobs = [(kind, start + i) for i in range(n) for kind, start in SEED_RANGES.items()]  # any prefix: both kinds
    missing = [job for job in jobs if job not in known]
    with multiprocessing.Pool(workers) as pool:
        for row in pool.imap_unordered(_measure, missing):
            known[(row["kind"], row["seed"])] = row
            if rows_path is not None:
                with rows_path.open("a") as handle:
                    handle.write(json.dumps(row) + "\n")
    return [known[job] for job in jobs]


SIGNS = {
    "plane_agreement": 1,
    "wall_support": 1,
    "secondary_consistency": 1,
    "log_corners": -1,
    "boundary_sharpness": 1,
}
"""The direction each signal moves the IoU in, by construction (more agreement, support,
consistency or sharpness: better; more corners: harder). The fit keeps every coefficient on its
side (or 0): a signal collinear with another must not flip and then carry the other's weight
with the wrong sign onto real rooms, where the two part."""


def fit(features: np.ndarray, iou: np.ndarray, signs: list[int]) -> tuple[float, np.ndarray]:
    """(intercept, coefficients) of sigmoid(b + x·w) ≈ IoU, in the raw features, sign(w_i) ∈ {0, signs[i]}."""
    mean, scale = features.mean(axis=0), features.std(axis=0) + 1e-9
    standard = (features - mean) / scale
    target = np.clip(iou, 0.0, 1.0)

    def loss(w: np.ndarray) -> float:
        z = standard @ w[1:] + w[0]
        # cross-entropy with soft labels: log(1 + e^z) − y·z, stable
        return float(np.mean(np.logaddexp(0.0, z) - target * z) + L2 * np.sum(w[1:] ** 2))

    bounds = [(None, None)] + [(0, None) if sign > 0 else (None, 0) for sign in signs]
    w = minimize(loss, np.zeros(features.shape[1] + 1), method="L-BFGS-B", bounds=bounds).x
    coefficients = w[1:] / scale
    return float(w[0] - np.dot(coefficients, mean)), coefficients


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=200, help="rooms per seed range")
    parser.add_argument("--out", type=Path, required=True, help="JSON of the coefficients and fit figures")
    parser.add_argument("--rows", type=Path, help="JSON lines of the measured rooms (reused)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    rows = [row for row in collect(args.n, args.rows, args.workers) if not row.get("invalid")]
    names = list(CONFIDENCE_COEFFICIENTS)
    features = np.array([[row["features"][name] for name in names] for row in rows])
    iou = np.array([row["iou_walls"] for row in rows])
    intercept, coefficients = fit(features, iou, [SIGNS[name] for name in names])
    confidence = 1.0 / (1.0 + np.exp(-(intercept + features @ coefficients)))
    cost = np.array([row["confidence_ms"] for row in rows]) / np.array([row["engine_ms"] for row in rows])
    report = {
        "command": f"python bench/fit_confidence.py --n {args.n} --out {args.out}",
        "n_rooms": len(rows),
        "n_invalid": 2 * args.n - len(rows),
        "intercept": intercept,
        "coefficients": dict(zip(names, coefficients.tolist())),
        "in_sample": {
            "spearman": spearman(confidence, iou),
            "auroc_iou_below_0.7": auroc(confidence, iou, 0.7),
            "mean_abs_error": float(np.mean(np.abs(confidence - iou))),
            "mean_iou": float(iou.mean()),
            "n_iou_below_0.7": int((iou < 0.7).sum()),
        },
        "confidence_ms_median": float(np.median([row["confidence_ms"] for row in rows])),
        "confidence_share_of_engine_median": float(np.median(cost)),
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
