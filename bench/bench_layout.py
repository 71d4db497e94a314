"""Benchmark of ``density_to_layout``.

Runs the layout engine on the oracle logit map of a synthetic L-shaped room (6 × 5 m,
camera 1.6 m high in one arm) at 256×512 and 512×1024, with and without secondary cameras,
and prints the median and minimum wall time of each stage over ``--runs`` runs after one
warm-up, with the thread settings in effect. "cpu" is the process CPU time of the call
(all threads): on a shared, busy VM it shows what the engine itself needs.

    python bench/bench_layout.py [--runs 15]
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from seg2reg.service.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.layout import density_to_layout
from seg2reg.service.options import DEFAULT_SECONDARY_SAMPLES, LayoutOptions

ROOM = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.0], [4.5, 1.0], [4.5, 3.5], [-1.5, 3.5]])
"""Floor polygon, canonical units (= metres for a 1.6 m camera)."""
LAYOUT_HEIGHT = 2.8
STAGES = ("primary", "height", "secondary", "merge", "total")
COLUMNS = (*STAGES, "wall", "cpu")


def _thread_report() -> str:
    env = {name: os.environ.get(name, "unset") for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    env_text = " ".join(f"{k}={v}" for k, v in env.items())
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"cpus={os.cpu_count()} cv2.getNumThreads()={cv2.getNumThreads()} {env_text} loadavg={load}"


def bench(height: int, secondary: bool, runs: int) -> dict[str, tuple[float, float]]:
    """Median and minimum ms per stage, the end-to-end wall time ("wall") and CPU time ("cpu")."""
    logits = density_logits_from_layout(ROOM, LAYOUT_HEIGHT, height, 2 * height)
    density_to_layout(logits, LayoutOptions(secondary=secondary, simplify_m=0.0))
    samples: dict[str, list[float]] = {stage: [] for stage in COLUMNS}
    for _ in range(runs):
        start, cpu_start = time.perf_counter(), time.process_time()
        layout = density_to_layout(logits, LayoutOptions(secondary=secondary, simplify_m=0.0))
        samples["wall"].append((time.perf_counter() - start) * 1e3)
        samples["cpu"].append((time.process_time() - cpu_start) * 1e3)
        for stage in STAGES:
            samples[stage].append(layout.timings_ms[stage])
    return {stage: (float(np.median(v)), float(np.min(v))) for stage, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="timed runs per configuration (≥ 7)")
    args = parser.parse_args()
    print(_thread_report())
    print(f"defaults: 32 secondary cameras × 256 rays × {DEFAULT_SECONDARY_SAMPLES} samples, far 16, MST merge")
    header = "size       secondary " + " ".join(f"{s:>16}" for s in COLUMNS)
    print(header + "   [median (min) ms]")
    for height in (256, 512):
        for secondary in (False, True):
            result = bench(height, secondary, max(args.runs, 7))
            cells = " ".join(f"{m:8.1f} ({n:5.1f})" for m, n in (result[s] for s in COLUMNS))
            print(f"{height}x{2 * height:<6} {str(secondary):>9} {cells}")


if __name__ == "__main__":
    main()
