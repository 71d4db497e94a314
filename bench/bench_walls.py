"""Benchmark of the wall regularisation (``regularize_walls``) on the floor polygons of real images.

The bundled model (or ``--model``) predicts each image's merged floor polygon (default options,
``polygon="raw"``, as ``density_to_layout`` hands it to the walls step after its 5 cm
simplification); each polygon is then regularised ``--runs`` times after a warm-up, and the
median per polygon is kept. Prints the median / 90th percentile / maximum over the polygons, the
polygons' vertex counts and the corners found, with the CPU and thread settings. BLAS is held at
one thread, as the predictor holds it.

    python bench/bench_walls.py --images ../shared/data/demo_panos/no_gt [runs/synth_test] [--runs 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for the sibling modules below

from bench_predict import image_files  # noqa: E402
from bench_service import cpu_description  # noqa: E402

from seg2reg.service.core.geometry.equirect import metres_to_canonical  # noqa: E402
from seg2reg.service.core.geometry.walls import regularize_walls  # noqa: E402
from seg2reg.service.core.options import LayoutOptions  # noqa: E402
from seg2reg.service.runtime.blas import limit_blas_threads  # noqa: E402
from seg2reg.service.runtime.predictor import LayoutPredictor  # noqa: E402


def floor_polygons(predictor: LayoutPredictor, files: list[Path]) -> list[np.ndarray]:
    """Each image's raw floor polygon (K, 2), canonical units (the walls step's input)."""
    options = LayoutOptions(polygon="raw")
    return [
        metres_to_canonical(predictor.predict(path, options).floor_polygon, options.camera_height_m) for path in files
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=Path, nargs="+", required=True, help="panorama files or folders")
    parser.add_argument("--model", type=Path, default=None, help="an ONNX model instead of the bundled one")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per polygon (after a warm-up)")
    args = parser.parse_args()
    limit_blas_threads()
    files = image_files(args.images)
    predictor = LayoutPredictor(args.model) if args.model else LayoutPredictor()
    polygons = floor_polygons(predictor, files)
    times, corners = [], []
    for polygon in polygons:
        regularize_walls(polygon)
        samples = []
        for _ in range(max(args.runs, 1)):
            start = time.perf_counter()
            result = regularize_walls(polygon)
            samples.append((time.perf_counter() - start) * 1e3)
        times.append(float(np.median(samples)))
        corners.append(len(result.corners))
    vertices = [len(p) for p in polygons]
    print(cpu_description())
    print(f"model {predictor.metadata.name}; {len(files)} images; per polygon the median of {args.runs} runs")
    counts = f"vertices in: median {np.median(vertices):.0f}, max {max(vertices)}"
    print(f"{counts}; corners out: median {np.median(corners):.0f}")
    spread = f"median {np.median(times):.2f} / p90 {np.percentile(times, 90):.2f} / max {max(times):.2f}"
    print(f"regularize_walls ms: {spread}")


if __name__ == "__main__":
    main()
