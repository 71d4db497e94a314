"""Benchmark of ``density_to_layout`` over a fixed set of rooms (issue 24).

Runs the layout engine, default options (32 secondary cameras, MST merge, walls), on the exact
logit maps (``density_logits_from_layout``) of ``ROOMS``: 16 seeded floor plans — boxes, L, T
and U shapes, long corridors — from 3 m to 12 m across, each with the camera at a seeded
position inside, at 256×512 and 512×1024. For each room the median of ``--runs`` runs (after a
warm-up) of three engines, timed in the same run, interleaved room by room:

- **engine**: ``density_to_layout`` as it is;
- **primary**: the same with ``secondary=False`` (the floor the cost is measured against);
- **reference**: the engine with its secondary cameras, marching and MST merge frozen as they were
  at commit efdcd34 (``bench/reference_engine.py``, called directly by ``reference_layout.py``),
  so a speed-up is measured against today's engine on the same CPU and load.

It prints per stage the median and maximum over the rooms, the IoU of each engine's floor
polygon against the room's truth (and the largest |ΔIoU| between engine and reference), the
reference's median and minimum IoU over ``--seeds`` camera seeds with whether the engine's lie
within that spread (the cameras are random draws: ``_seed_spread``), and
the ratios engine / primary and engine / reference, per room then median and max. The CPU, its
SIMD flags, the thread settings and the load average are printed first: on a busy or different
machine the absolute times move, the ratios measured in the same run much less. ``--clock cpu``
times every stage by the process CPU time instead of the wall clock (the engine's own
``time.perf_counter`` is swapped for ``time.process_time``): on a shared machine whose other
jobs preempt this one, that is what the engine itself needs (all threads summed).

    python bench/bench_layout.py [--runs 5] [--sizes 256 512] [--seeds 4] [--per-room] [--clock cpu]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import types
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for the sibling modules below

from bench_service import cpu_description  # noqa: E402
from reference_layout import reference_layout  # noqa: E402

from seg2reg.service.core import layout as layout_module  # noqa: E402
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout  # noqa: E402
from seg2reg.service.core.layout import density_to_layout  # noqa: E402
from seg2reg.service.core.metrics import iou_2d  # noqa: E402
from seg2reg.service.core.options import DEFAULT_SECONDARY_SAMPLES, LayoutOptions  # noqa: E402

IOU_TOLERANCE = 0.001
"""The issue's "IoU unchanged within 0.001", applied beyond the reference's own seed spread."""

STAGES = ("primary", "height", "secondary", "merge", "walls", "total")


def _box(w: float, d: float) -> np.ndarray:
    return np.array([[0, 0], [w, 0], [w, d], [0, d]], dtype=np.float64)


def _l_shape(w: float, d: float, arm_w: float, arm_d: float) -> np.ndarray:
    return np.array([[0, 0], [w, 0], [w, arm_d], [arm_w, arm_d], [arm_w, d], [0, d]], dtype=np.float64)


def _t_shape(w: float, bar: float, stem_w: float, stem_d: float) -> np.ndarray:
    a, b = (w - stem_w) / 2, (w + stem_w) / 2
    return np.array(
        [[a, 0], [b, 0], [b, stem_d], [w, stem_d], [w, stem_d + bar], [0, stem_d + bar], [0, stem_d], [a, stem_d]],
        dtype=np.float64,
    )


def _u_shape(w: float, d: float, arm: float, base: float) -> np.ndarray:
    return np.array(
        [[0, 0], [w, 0], [w, d], [w - arm, d], [w - arm, base], [arm, base], [arm, d], [0, d]], dtype=np.float64
    )


_SHAPES = (
    ("box 3×3", _box(3.0, 3.0)),
    ("box 4×3.2", _box(4.0, 3.2)),
    ("box 6×5", _box(6.0, 5.0)),
    ("box 8×7", _box(8.0, 7.0)),
    ("box 10×8", _box(10.0, 8.0)),
    ("box 12×9", _box(12.0, 9.0)),
    ("L 6×5", _l_shape(6.0, 5.0, 3.0, 2.5)),
    ("L 9×8", _l_shape(9.0, 8.0, 4.0, 3.5)),
    ("L 12×10", _l_shape(12.0, 10.0, 5.0, 4.0)),
    ("T 8×6", _t_shape(8.0, 3.0, 3.0, 3.0)),
    ("T 12×9", _t_shape(12.0, 4.0, 4.0, 5.0)),
    ("U 7×6", _u_shape(7.0, 6.0, 2.5, 2.5)),
    ("U 11×9", _u_shape(11.0, 9.0, 3.5, 3.5)),
    ("corridor 8×1.6", _box(8.0, 1.6)),
    ("corridor 12×2", _box(12.0, 2.0)),
    ("L corridor 10×9", _l_shape(10.0, 9.0, 2.0, 2.0)),
)


def _rooms(seed: int = 24) -> list[tuple[str, np.ndarray, float]]:
    """(name, floor polygon around a camera at the origin, layout height), canonical units = metres.

    The camera is drawn (seeded) inside the part of the room at least 0.4 m from every wall.
    """
    rng = np.random.default_rng(seed)
    rooms = []
    for name, polygon in _SHAPES:
        core = shapely.Polygon(polygon).buffer(-min(0.4, 0.3 * _narrowest(polygon)))
        x0, y0, x1, y1 = core.bounds
        while True:
            camera = rng.uniform((x0, y0), (x1, y1))
            if core.contains(shapely.Point(camera)):
                break
        rooms.append((name, polygon - camera, float(rng.uniform(2.5, 3.2))))
    return rooms


def _narrowest(polygon: np.ndarray) -> float:
    return float(np.ptp(polygon, axis=0).min())


ROOMS = _rooms()
"""The fixed room set (seeded)."""


def _thread_report() -> str:
    env = {name: os.environ.get(name, "unset") for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    env_text = " ".join(f"{k}={v}" for k, v in env.items())
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"threads: cv2.getNumThreads()={cv2.getNumThreads()} {env_text}; loadavg {load}"


def _time(
    run: Callable[[np.ndarray, LayoutOptions], Any], logits: np.ndarray, options: LayoutOptions, runs: int
) -> tuple[dict[str, float], np.ndarray]:
    """Median ms per stage of ``run(logits, options)`` (``density_to_layout`` or ``reference_layout``)
    over ``runs`` runs after a warm-up, and the floor polygon."""
    layout = run(logits, options)
    samples: dict[str, list[float]] = {stage: [] for stage in STAGES}
    for _ in range(runs):
        layout = run(logits, options)
        for stage in STAGES:
            samples[stage].append(layout.timings_ms[stage])
    return {stage: float(np.median(v)) for stage, v in samples.items()}, layout.floor_polygon


def bench_size(height: int, runs: int, per_room: bool, seeds: int) -> None:
    options = LayoutOptions()
    primary_only = options.replace(secondary=False)
    rows: dict[str, list[dict[str, float]]] = {"engine": [], "primary": [], "reference": []}
    ious: dict[str, list[float]] = {"engine": [], "reference": []}
    started = time.perf_counter()
    for name, polygon, layout_height in ROOMS:
        logits = density_logits_from_layout(polygon, layout_height, height, 2 * height)
        timing, floor = _time(density_to_layout, logits, options, runs)
        rows["engine"].append(timing)
        ious["engine"].append(iou_2d(floor, polygon))
        rows["primary"].append(_time(density_to_layout, logits, primary_only, runs)[0])
        timing, floor = _time(reference_layout, logits, options, runs)
        rows["reference"].append(timing)
        ious["reference"].append(iou_2d(floor, polygon))
        if per_room:
            e, p, r = (rows[k][-1]["total"] for k in ("engine", "primary", "reference"))
            print(
                f"  {name:<16} engine {e:6.1f} ms (secondary {rows['engine'][-1]['secondary']:5.1f}, merge "
                f"{rows['engine'][-1]['merge']:5.1f})  primary {p:5.1f}  reference {r:6.1f} "
                f"(secondary {rows['reference'][-1]['secondary']:5.1f}, merge {rows['reference'][-1]['merge']:5.1f})"
                f"  IoU {ious['engine'][-1]:.4f} / ref {ious['reference'][-1]:.4f}"
            )
    print(
        f"{height}×{2 * height}: {len(ROOMS)} rooms, per room the median of {runs} runs; "
        f"median / max over the rooms, ms ({time.perf_counter() - started:.0f} s)"
    )
    print("  " + "engine".ljust(10) + "".join(f"{s:>16}" for s in STAGES))
    for engine in ("engine", "primary", "reference"):
        cells = "".join(
            f"{np.median([r[s] for r in rows[engine]]):7.1f} /{max(r[s] for r in rows[engine]):6.1f}" for s in STAGES
        )
        print(f"  {engine:<10}{cells}")
    total = {k: np.array([r["total"] for r in v]) for k, v in rows.items()}
    to_primary = total["engine"] / total["primary"]
    to_reference = total["engine"] / total["reference"]
    print(
        f"  ratio engine/primary   median {np.median(to_primary):.2f}  max {to_primary.max():.2f};  "
        f"engine/reference median {np.median(to_reference):.2f}  max {to_reference.max():.2f} "
        f"(reference/engine median {np.median(1 / to_reference):.2f}×)"
    )
    delta = np.abs(np.array(ious["engine"]) - np.array(ious["reference"]))
    print(
        f"  IoU vs truth: engine median {np.median(ious['engine']):.4f} min {min(ious['engine']):.4f}; "
        f"reference median {np.median(ious['reference']):.4f} min {min(ious['reference']):.4f}; "
        f"max |ΔIoU| {delta.max():.4f} ({ROOMS[int(delta.argmax())][0]})"
    )
    _seed_spread(height, ious, seeds)


def _seed_spread(height: int, ious: dict[str, list[float]], seeds: int) -> None:
    """Print the reference engine's median and minimum IoU over the rooms for camera seeds
    0…seeds−1, and whether the engine's are no lower than that spread's lowest − ``IOU_TOLERANCE``.

    The secondary cameras are random draws (seeded): an engine that draws them differently,
    even from the same region, moves the IoU as much as another seed does. "IoU unchanged" is
    therefore judged against what the seed alone changes in the reference."""
    medians, minima = [np.median(ious["reference"])], [min(ious["reference"])]
    for seed in range(1, seeds):
        options = LayoutOptions(seed=seed)
        maps = [(density_logits_from_layout(p, h, height, 2 * height), p) for _, p, h in ROOMS]
        values = [iou_2d(reference_layout(logits, options).floor_polygon, p) for logits, p in maps]
        medians.append(float(np.median(values)))
        minima.append(min(values))
    engine_median, engine_min = float(np.median(ious["engine"])), min(ious["engine"])
    unchanged = engine_median >= min(medians) - IOU_TOLERANCE and engine_min >= min(minima) - IOU_TOLERANCE
    print(
        f"  reference over camera seeds 0–{seeds - 1}: median IoU {min(medians):.4f}–{max(medians):.4f}, "
        f"min {min(minima):.4f}–{max(minima):.4f}; engine (seed 0) {engine_median:.4f} / {engine_min:.4f}: "
        f"{'not below' if unchanged else 'BELOW'} that spread − {IOU_TOLERANCE}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs per room and engine")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512], help="logit map heights H (W = 2H)")
    parser.add_argument("--seeds", type=int, default=4, help="camera seeds of the reference's IoU spread")
    parser.add_argument("--per-room", action="store_true", help="print every room's totals")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="stage timer: wall or process CPU")
    args = parser.parse_args()
    if args.clock == "cpu":
        layout_module.time = types.SimpleNamespace(perf_counter=time.process_time)
    print(f"clock: {args.clock}")
    print(cpu_description())
    print(_thread_report())
    print(
        f"default options: {LayoutOptions().n_secondary} secondary cameras × {LayoutOptions().secondary_rays} rays × "
        f"{DEFAULT_SECONDARY_SAMPLES} samples, far 16, MST merge, walls"
    )
    sizes = ", ".join(f"{np.ptp(p, axis=0).max():.1f}" for _, p, _ in ROOMS)
    print(f"rooms ({len(ROOMS)}), largest extent m: {sizes}")
    for height in args.sizes:
        bench_size(height, max(args.runs, 1), args.per_room, max(args.seeds, 1))


if __name__ == "__main__":
    main()
