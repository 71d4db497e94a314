"""Benchmark of the upright alignment: ``estimate_alignment`` + ``rectify_panorama``.

Renders one synthetic room, tilts it by 12° (pitch and roll mixed) and times, at 512×1024 and
1024×2048, the estimate (on a downscaled copy: faces of ``WORKING_FACE`` pixels), the remap
and both together: median and minimum over ``--runs`` runs after one warm-up (which also builds
the cached remap tables). "cpu" is the process CPU time of the pair (all threads).

The anchor is HorizonNet's preprocessing (``preprocess.py``: ``pano_lsd_align`` vanishing-point
alignment), which takes about 4.5 s per 512×1024 panorama on this project's CPU.

    python bench/bench_alignment.py [--runs 15] [--image PANORAMA] [--cv2-threads 1 2]

BLAS is held at one thread, as the predictor holds it (``service/runtime/blas.py``): OpenBLAS threads
spinning after the estimate's small products would otherwise compete with the segment detector's
second thread. ``--cv2-threads 1 2`` times each setting of ``cv2.setNumThreads`` in turn within
every run (the estimate detects segments on two threads when OpenCV has two), so the rows are
measured under the same load.

``--image`` times a real panorama instead (resized to each size), e.g. HorizonNet's tilted demo
``../shared/data/demo_panos/no_gt/horizonnet_demo_unaligned.png``, whose confidence under 0.5
makes the estimate run its second (equalised) pass: the slow path.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for bench_service below

from bench_service import cpu_description  # noqa: E402

from seg2reg.data.synth import generate_sample  # noqa: E402
from seg2reg.service.core.geometry.rectify import gravity_to_rotation, rectify_panorama  # noqa: E402
from seg2reg.service.core.geometry.upright import WORKING_FACE, estimate_alignment  # noqa: E402
from seg2reg.service.runtime.blas import limit_blas_threads  # noqa: E402

HORIZONNET_ALIGN_S = 4.5
"""HorizonNet's pano_lsd_align per 512×1024 panorama on this CPU, seconds (the anchor)."""
TILT_DEG = 12.0
BUDGET_MS = {512: 100.0, 1024: 300.0}


def _thread_report() -> str:
    env = {name: os.environ.get(name, "unset") for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    env_text = " ".join(f"{k}={v}" for k, v in env.items())
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"cv2.getNumThreads()={cv2.getNumThreads()} {env_text} loadavg={load} nice={os.nice(0)}"


def tilted_room(height: int) -> np.ndarray:
    """A synthetic room (seed 7) seen by a camera tilted ``TILT_DEG``, (H, 2H, 3) uint8."""
    t, azimuth = np.radians(TILT_DEG), 0.6
    gravity = [np.sin(t) * np.cos(azimuth), np.sin(t) * np.sin(azimuth), np.cos(t)]
    return rectify_panorama(generate_sample(7, height, 2 * height).image, gravity_to_rotation(gravity).T)


def bench(
    height: int, runs: int, path: Path | None = None, cv2_threads: tuple[int, ...] = (2,)
) -> dict[int, dict[str, tuple[float, float]]]:
    """Per OpenCV thread count, the median and minimum ms of the estimate, the remap, both
    ("total") and the CPU time of both; the thread counts take turns within each run."""
    if path is None:
        image = tilted_room(height)
    else:
        image = cv2.resize(cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB), (2 * height, height))
    rectify_panorama(image, estimate_alignment(image).rotation)
    samples = {t: {"estimate": [], "rectify": [], "total": [], "cpu": []} for t in cv2_threads}
    for _ in range(runs):
        for threads in cv2_threads:
            cv2.setNumThreads(threads)
            start, cpu_start = time.perf_counter(), time.process_time()
            alignment = estimate_alignment(image)
            middle = time.perf_counter()
            rectify_panorama(image, alignment.rotation)
            end = time.perf_counter()
            samples[threads]["estimate"].append((middle - start) * 1e3)
            samples[threads]["rectify"].append((end - middle) * 1e3)
            samples[threads]["total"].append((end - start) * 1e3)
            samples[threads]["cpu"].append((time.process_time() - cpu_start) * 1e3)
    return {t: {name: (float(np.median(v)), float(np.min(v))) for name, v in s.items()} for t, s in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="timed runs per size (≥ 5)")
    parser.add_argument("--image", type=Path, default=None, help="a real panorama instead of the synthetic room")
    parser.add_argument("--cv2-threads", type=int, nargs="+", default=[2], help="cv2.setNumThreads settings to compare")
    args = parser.parse_args()
    limit_blas_threads()
    print(cpu_description())
    print(_thread_report())
    source = str(args.image) if args.image else f"synthetic room tilted {TILT_DEG}°"
    print(f"{source}, cube faces {WORKING_FACE}² px; [median (min) ms]")
    columns = " ".join(f"{name:>16}" for name in ("estimate", "rectify", "total", "cpu"))
    print(f"{'size':<10} {'cv2':>3} {columns}   budget   vs HorizonNet")
    for height in (512, 1024):
        for threads, result in bench(height, max(args.runs, 5), args.image, tuple(args.cv2_threads)).items():
            cells = " ".join(f"{m:8.1f} ({n:5.1f})" for m, n in result.values())
            ratio = HORIZONNET_ALIGN_S * 1e3 / result["total"][0]
            anchor = f"{ratio:6.0f}× faster" if height == 512 else "     (anchor is 512×1024)"
            print(f"{height}x{2 * height:<5} {threads:>3} {cells}   {BUDGET_MS[height]:5.0f}   {anchor}")


if __name__ == "__main__":
    main()
