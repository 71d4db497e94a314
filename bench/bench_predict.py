"""Benchmark of ``LayoutPredictor.predict`` per stage on an oracle ONNX model.

The oracle model (``tests/service/oracle_model.py``, built with ``onnx``: install the
``test`` extra) returns the exact density logits of a known room, so the network stage is
a near-free constant and the numbers isolate decode, resize, onnxruntime overhead and the
layout engine. The input is a JPEG panorama of ``--image-height`` rows (decoded at reduced
scale when it is larger than the network input); the model input and logit map are
``--height`` × 2·height. Prints the median and minimum of each stage over ``--runs`` runs
after one warm-up, and the thread settings in effect.

    python bench/bench_predict.py [--height 512] [--image-height 1024] [--runs 9] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tests.service.oracle_model

from seg2reg.service.predictor import LayoutPredictor  # noqa: E402
from tests.service.oracle_model import encode_image, oracle_logits, oracle_metadata, write_oracle_model  # noqa: E402


def _panorama_jpeg(height: int) -> bytes:
    """A smooth (JPEG-friendly) random panorama, ``height`` × 2·height."""
    coarse = np.random.default_rng(0).integers(0, 256, (16, 32, 3), dtype=np.uint8)
    return encode_image(cv2.resize(coarse, (2 * height, height), interpolation=cv2.INTER_CUBIC), ".jpg")


def _run(predictor: LayoutPredictor, image: bytes, secondary: bool, runs: int) -> dict[str, list[float]]:
    predictor.predict(image, secondary=secondary)
    samples: dict[str, list[float]] = {}
    for _ in range(runs):
        for stage, ms in predictor.predict(image, secondary=secondary).timings_ms.items():
            samples.setdefault(stage, []).append(ms)
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=int, default=512, help="network input and logit rows")
    parser.add_argument("--image-height", type=int, default=1024, help="JPEG panorama rows")
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    args = parser.parse_args()

    metadata = oracle_metadata(input_height=args.height, input_width=2 * args.height)
    with tempfile.TemporaryDirectory() as scratch:
        model = write_oracle_model(Path(scratch) / "oracle.onnx", oracle_logits(args.height), metadata=metadata)
        predictor = LayoutPredictor(model, intra_op_threads=args.threads)
    image = _panorama_jpeg(args.image_height)
    print(
        f"threads: onnxruntime intra-op {args.threads}, cv2 {cv2.getNumThreads()}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, cores {os.cpu_count()}"
    )
    print(
        f"image {args.image_height}×{2 * args.image_height} JPEG ({len(image)} B), "
        f"network {args.height}×{2 * args.height}"
    )
    print(f"median (min) ms over {args.runs} runs")
    for secondary in (False, True):
        samples = _run(predictor, image, secondary, args.runs)
        cells = [f"{stage} {statistics.median(ms):.1f} ({min(ms):.1f})" for stage, ms in samples.items()]
        print(f"secondary={secondary!s:5}  " + "  ".join(cells))


if __name__ == "__main__":
    main()
