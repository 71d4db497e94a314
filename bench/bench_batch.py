"""Batch throughput: ``seg2reg batch`` engines against the in-process predictor's CPU time per image.

Makes ``--images`` distinct panoramas from ``../shared/data/demo_panos`` in a temporary folder
(each demo panorama turned about the vertical by a random whole number of columns, every other one
mirrored: the same rooms, other bytes and other layouts), then

1. the baseline: the in-process ``LayoutPredictor`` with one onnxruntime, OpenCV and BLAS thread,
   CPU seconds per image (``time.process_time``) over ``--baseline`` of them after a warm-up;
2. each engine of ``--engines`` (local, ray) runs the whole job into a fresh OUT, from the call of
   ``run_batch`` to its return (start-up, model loads and the commits included).

The target of issue 36 is throughput ≥ 0.9 × cores / (CPU-s per image) for local, 0.85 × for ray.

    python bench/bench_batch.py [--images 200] [--engines local ray] [--workers N] [--baseline 20]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_service import cpu_description  # noqa: E402

from seg2reg.service.batch import BatchConfig, LocalEngine, WorkerSetup, available_cpus, run_batch  # noqa: E402
from seg2reg.service.runtime.blas import limit_blas_threads  # noqa: E402
from seg2reg.service.runtime.predictor import LayoutPredictor  # noqa: E402

DEMO = Path(os.environ.get("SEG2REG_DATA", "../shared/data")) / "demo_panos"


def make_inputs(folder: Path, count: int, seed: int = 0) -> list[Path]:
    """``count`` JPEG panoramas in ``folder``, made from the demo panoramas (module docstring)."""
    sources = sorted(p for p in DEMO.rglob("*") if p.suffix.lower() in (".jpg", ".png"))
    if not sources:
        raise SystemExit(f"no demo panoramas under {DEMO}")
    images = [cv2.imread(str(path)) for path in sources]
    images = [image for image in images if image is not None and image.shape[1] == 2 * image.shape[0]]
    rng = np.random.default_rng(seed)
    paths = []
    for index in range(count):
        image = images[index % len(images)]
        turned = np.roll(image, int(rng.integers(1, image.shape[1])), axis=1)
        if index % 2:
            turned = turned[:, ::-1]
        path = folder / f"pano-{index:05d}.jpg"
        cv2.imwrite(str(path), np.ascontiguousarray(turned), [cv2.IMWRITE_JPEG_QUALITY, 92])
        paths.append(path)
    return paths


def baseline_cpu_seconds(paths: list[Path], count: int) -> float:
    """CPU seconds per image of the in-process predictor, one thread each, over ``count`` images."""
    cv2.setNumThreads(1)
    limit_blas_threads()
    predictor = LayoutPredictor(intra_op_threads=1)
    predictor.predict(paths[0])  # warm-up
    start = time.process_time()
    for path in paths[1 : count + 1]:
        predictor.predict(path)
    return (time.process_time() - start) / count


def run_engine(name: str, folder: Path, out: Path, workers: int) -> tuple[float, int]:
    """(seconds, failed inputs) of one whole job."""
    setup = WorkerSetup(None)
    if name == "ray":
        from seg2reg.service.batch.ray_engine import RayEngine

        engine = RayEngine(setup, workers=workers)
    else:
        engine = LocalEngine(setup, workers=workers)
    start = time.perf_counter()
    report = run_batch(BatchConfig(str(folder), out, setup=setup), engine)
    return time.perf_counter() - start, report.failed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=200)
    parser.add_argument("--engines", nargs="+", default=["local"], choices=["local", "ray"])
    parser.add_argument("--workers", type=int, default=None, help="default: the CPUs available")
    parser.add_argument("--baseline", type=int, default=20, help="images timed in process")
    args = parser.parse_args()
    cores = args.workers or available_cpus()
    print(cpu_description())
    with tempfile.TemporaryDirectory(prefix="seg2reg-bench-batch-") as scratch:
        folder = Path(scratch) / "in"
        folder.mkdir()
        paths = make_inputs(folder, args.images)
        per_image = baseline_cpu_seconds(paths, min(args.baseline, len(paths) - 1))
        ceiling = cores / per_image
        print(f"in-process predictor, 1 thread: {per_image:.3f} CPU-s per image -> ceiling {ceiling:.2f} img/s")
        print(f"{'engine':8s} {'images':>7s} {'workers':>8s} {'seconds':>8s} {'img/s':>7s} {'x ceiling':>10s}")
        for name in args.engines:
            seconds, failed = run_engine(name, folder, Path(scratch) / f"out-{name}", cores)
            rate = args.images / seconds
            note = f"  ({failed} failed)" if failed else ""
            print(f"{name:8s} {args.images:7d} {cores:8d} {seconds:8.1f} {rate:7.2f} {rate / ceiling:10.2f}{note}")


if __name__ == "__main__":
    main()
