"""Benchmark LayoutWarp: ms per 512×1024 RGB image (median of repeated runs).

Usage: python bench/bench_layoutwarp.py [--height 512] [--repeats 15] [--threads 2]

The transform combines every LayoutWarp effect (flip, rotation, PanoStretch, camera-height
adjustment and per-vertex perturbation) on a 12-corner non-convex room; the image is noise
so that no sampling shortcut applies.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np

from seg2reg.data.augment import transforms
from seg2reg.data.augment.layoutwarp import backward_maps, layout_warp

ROOM = np.array(
    [
        [-2.0, -1.5],
        [1.0, -1.5],
        [1.0, -2.5],
        [3.0, -2.5],
        [3.0, 1.0],
        [2.0, 1.0],
        [2.0, 2.0],
        [0.5, 2.0],
        [0.5, 3.0],
        [-1.5, 3.0],
        [-1.5, 1.0],
        [-2.0, 1.0],
    ]
)
LAYOUT_HEIGHT = 3.2


def _median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--threads", type=int, default=2, help="cv2.setNumThreads")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    height, width = args.height, 2 * args.height
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    transform = transforms.compose(
        transforms.flip(),
        transforms.rotation(0.37),
        transforms.pano_stretch(1.2, 0.85),
        transforms.camera_height_adjustment(1.1),
        transforms.vertex_perturbation(rng.uniform(0.9, 1.1, len(ROOM))),
    )
    full = _median_ms(lambda: layout_warp(image, ROOM, LAYOUT_HEIGHT, transform), args.repeats)
    maps = _median_ms(lambda: backward_maps(ROOM, LAYOUT_HEIGHT, transform, height, width), args.repeats)
    print(
        f"LayoutWarp {height}x{width} RGB, cv2 threads={cv2.getNumThreads()}, numpy single-threaded ops, "
        f"median of {args.repeats}: total {full:.1f} ms (backward maps {maps:.1f} ms, remap {full - maps:.1f} ms)"
    )


if __name__ == "__main__":
    main()
