"""End-to-end latency of ``seg2reg predict`` on a real model: JPEG file → layout.

Times ``LayoutPredictor.predict(path)`` (read + decode + resize + onnxruntime + layout
engine with or without secondary cameras + simplification), per stage, median (min) over
``--runs`` runs after one warm-up, with the thread settings printed.

    python bench/bench_end_to_end.py [--model M.onnx] [--image examples/synthetic_room.jpg]
                                     [--runs 15] [--threads 2]

Without ``--model`` the bundled default model is measured.
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

import cv2

from seg2reg.service.predictor import LayoutPredictor

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "synthetic_room.jpg"


def _stage_samples(predictor: LayoutPredictor, image: Path, secondary: bool, runs: int) -> dict[str, list[float]]:
    predictor.predict(image, secondary=secondary)
    samples: dict[str, list[float]] = {}
    for _ in range(runs):
        for stage, ms in predictor.predict(image, secondary=secondary).timings_ms.items():
            samples.setdefault(stage, []).append(ms)
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="ONNX model (default: the bundled one)")
    parser.add_argument("--image", type=Path, default=EXAMPLE, help="panorama file")
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    args = parser.parse_args()

    predictor = LayoutPredictor(args.model, intra_op_threads=args.threads)
    meta = predictor.metadata
    print(f"model {meta.name} ({predictor.model_path.name}, {predictor.model_path.stat().st_size / 1e6:.1f} MB), "
          f"input {meta.input_height}×{meta.input_width}; image {args.image.name}")
    print(f"threads: onnxruntime intra-op {args.threads}, cv2 {cv2.getNumThreads()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, cores {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"median (min) ms over {args.runs} runs")
    for secondary in (False, True):
        samples = _stage_samples(predictor, args.image, secondary, args.runs)
        cells = [f"{stage} {statistics.median(ms):.1f} ({min(ms):.1f})" for stage, ms in samples.items()]
        print(f"secondary={secondary!s:5}  " + "  ".join(cells))


if __name__ == "__main__":
    main()
