"""2D IoU of tilted panoramas with and without upright alignment, per tilt bucket.

Synthetic test rooms (seeds from 5,000,000, never trained on) are rendered upright, then seen by
a camera tilted by a known pitch/roll in each bucket and a random azimuth (``rectify_panorama``
with the inverse levelling rotation). Each is predicted by the model with ``align="off"`` and
``"auto"`` and scored against the room's exact polygon (2D IoU, the default wall polygon); the
upright render, predicted with ``align="off"``, is the reference.

    python bench/alignment_accuracy.py [--rooms 20] [--size 512] [--model M.onnx]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from seg2reg.data.synth import generate_sample
from seg2reg.service.core.geometry.rectify import gravity_to_rotation, rectify_panorama
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.runtime.predictor import LayoutPredictor

BUCKETS_DEG = ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0))
FIRST_SEED = 5_000_000


def tilted_view(image: np.ndarray, tilt_deg: float, azimuth: float) -> np.ndarray:
    """The panorama a camera tilted by ``tilt_deg`` towards ``azimuth`` (radians) would take."""
    t = np.radians(tilt_deg)
    gravity = np.array([np.sin(t) * np.cos(azimuth), np.sin(t) * np.sin(azimuth), np.cos(t)])
    return rectify_panorama(image, gravity_to_rotation(gravity).T)


def measure(predictor: LayoutPredictor, rooms: int, size: int) -> tuple[float, dict]:
    """The upright rooms' mean 2D IoU, and per tilt bucket the IoUs with ``align`` off and auto and
    how many were levelled (``docs/figures.py`` prints the same as a table)."""
    off, auto = LayoutOptions(align="off"), LayoutOptions(align="auto")
    rng = np.random.default_rng(0)
    upright, rows = [], {bucket: {"off": [], "auto": [], "applied": 0} for bucket in BUCKETS_DEG}
    for seed in range(FIRST_SEED, FIRST_SEED + rooms):
        sample = generate_sample(seed, size, 2 * size)
        upright.append(iou_2d(predictor.predict(sample.image, off).floor_polygon, sample.floor_polygon))
        for bucket in BUCKETS_DEG:
            image = tilted_view(sample.image, rng.uniform(*bucket), rng.uniform(0, 2 * np.pi))
            for name, options in (("off", off), ("auto", auto)):
                layout = predictor.predict(image, options)
                rows[bucket][name].append(iou_2d(layout.floor_polygon, sample.floor_polygon))
                rows[bucket]["applied"] += int(name == "auto" and layout.alignment_applied)
    return float(np.mean(upright)), rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=20)
    parser.add_argument("--size", type=int, default=512, help="panorama rows (columns: twice)")
    parser.add_argument("--model", type=Path, default=None, help="default: the bundled model")
    args = parser.parse_args()
    predictor = LayoutPredictor(args.model)
    reference, rows = measure(predictor, args.rooms, args.size)
    print(f"model {predictor.metadata.name}; {args.rooms} synthetic rooms at {args.size}×{2 * args.size}")
    print(f"upright, align off: mean 2D IoU {reference:.4f}")
    for bucket, row in rows.items():
        tilted_off, tilted_auto = float(np.mean(row["off"])), float(np.mean(row["auto"]))
        print(
            f"tilt {bucket[0]:g}–{bucket[1]:g}°: align off {tilted_off:.4f}, align auto {tilted_auto:.4f} "
            f"({tilted_auto - reference:+.4f} against upright; levelled {row['applied']} of {args.rooms})"
        )


if __name__ == "__main__":
    main()
