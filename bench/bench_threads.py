"""Where one prediction's time goes with 1 and 2 threads: wall and CPU time per stage.

For each thread count T (``--threads``, default 1 and 2) a fresh ``LayoutPredictor`` with
``intra_op_threads=T`` (onnxruntime's pool) and
``cv2.setNumThreads(T)`` (OpenCV's pool: decoding, resizing, LSD, remaps) times every panorama
(``--images``: files or folders; default the shipped example) ``--runs`` times after one warm-up.
Each stage is run on its own, between two readings of the wall clock and of the process's CPU
clock (all its threads):

* ``decode``: ``read_image`` of the file (reduced-scale JPEG decoding where it applies);
* ``align``: ``estimate_alignment`` (LSD line segments and the vote) plus the remap when the
  estimate says to level the image (with one BLAS thread, as the predictor runs it);
* ``network``: resize, normalise and the onnxruntime run (``predict_logits`` of the decoded
  array, alignment off);
* ``engine``: ``density_to_layout`` with the default options (32 secondary cameras, wall
  polygon; one BLAS thread), its ``secondary`` part (the rays, ``timings_ms``) printed beside it;
* ``predict``: the whole ``LayoutPredictor.predict`` of the file, as users call it.

Prints, per stage and T, the median wall ms, the median CPU ms, and CPU ÷ wall (about 1 for a
stage that runs on one core, up to T where T threads keep busy), then the speed-up of T = 2 over
T = 1 per stage (median of per-image ratios), with the CPU model and flags. Wall times need a
quiet machine; CPU times are steadier under load.

    python bench/bench_threads.py [--model M.onnx] [--images DIR...] [--runs 5] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Callable

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for bench_service and bench_predict

from bench_predict import image_files  # noqa: E402
from bench_service import cpu_description  # noqa: E402

from seg2reg.service.core.geometry.rectify import rectify_panorama  # noqa: E402
from seg2reg.service.core.geometry.upright import estimate_alignment  # noqa: E402
from seg2reg.service.core.layout import density_to_layout  # noqa: E402
from seg2reg.service.core.options import LayoutOptions  # noqa: E402
from seg2reg.service.runtime.blas import one_blas_thread  # noqa: E402
from seg2reg.service.runtime.image_io import read_image  # noqa: E402
from seg2reg.service.runtime.predictor import LayoutPredictor  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "synthetic_room.jpg"
STAGES = ("decode", "align", "network", "engine", "secondary", "predict")


def _clocked(function: Callable[[], object]) -> tuple[object, float, float]:
    """``function()``, its wall ms and its process CPU ms."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = function()
    return result, 1e3 * (time.perf_counter() - wall), 1e3 * (time.process_time() - cpu)


def _one_blas_thread_call(function: Callable[..., object], *args: object) -> object:
    with one_blas_thread():
        return function(*args)


def _one_run(predictor: LayoutPredictor, path: Path, options: LayoutOptions) -> dict[str, tuple[float, float]]:
    """(wall ms, CPU ms) of every stage of one prediction of ``path``."""
    rgb, *decode = _clocked(lambda: read_image(path, predictor.limits, min_height=predictor.input_size[0]))

    def align() -> object:
        with one_blas_thread():  # as the predictor runs it
            return _align()

    def _align() -> object:
        alignment = estimate_alignment(rgb if rgb.shape[1] == 2 * rgb.shape[0] else cv2.resize(rgb, (2 * 512, 512)))
        return rectify_panorama(rgb, alignment.rotation) if alignment.should_rectify else alignment

    _, *aligned = _clocked(align)
    unaligned = LayoutOptions(align="off")
    density, *network = _clocked(lambda: predictor.predict_logits(rgb, unaligned))
    layout, *engine = _clocked(lambda: _one_blas_thread_call(density_to_layout, density.logits, options))
    _, *whole = _clocked(lambda: predictor.predict(path, options))
    secondary = layout.timings_ms["secondary"]
    return {
        "decode": tuple(decode),
        "align": tuple(aligned),
        "network": tuple(network),
        "engine": tuple(engine),
        "secondary": (secondary, float("nan")),
        "predict": tuple(whole),
    }


def _medians(predictor: LayoutPredictor, path: Path, runs: int) -> dict[str, tuple[float, float]]:
    """Per stage, the median (wall ms, CPU ms) over ``runs`` runs after one warm-up."""
    options = LayoutOptions()
    _one_run(predictor, path, options)
    samples = [_one_run(predictor, path, options) for _ in range(runs)]
    return {
        stage: (
            statistics.median(s[stage][0] for s in samples),
            statistics.median(s[stage][1] for s in samples),
        )
        for stage in STAGES
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="ONNX model (default: the bundled one)")
    parser.add_argument("--images", type=Path, nargs="+", default=[EXAMPLE], help="panoramas or folders")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per image and thread count")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts to compare")
    args = parser.parse_args()
    files = image_files(args.images)
    print(f"CPU: {cpu_description()}; {len(files)} image(s), median of {args.runs} runs each")
    results: dict[int, list[dict[str, tuple[float, float]]]] = {}
    for threads in args.threads:
        cv2.setNumThreads(threads)
        predictor = LayoutPredictor(args.model, intra_op_threads=threads)
        results[threads] = [_medians(predictor, path, args.runs) for path in files]
    print(f"{'stage':<10}" + "".join(f" | T={t}: wall ms  CPU ms  CPU/wall" for t in args.threads))
    for stage in STAGES:
        row = f"{stage:<10}"
        for threads in args.threads:
            wall = statistics.median(r[stage][0] for r in results[threads])
            cpu = statistics.median(r[stage][1] for r in results[threads])
            row += f" | {wall:12.1f} {cpu:7.1f} {cpu / wall:9.2f}"
        print(row)
    if len(args.threads) >= 2:
        low, high = args.threads[0], args.threads[1]
        for stage in STAGES:
            ratios = [a[stage][0] / b[stage][0] for a, b in zip(results[low], results[high])]
            print(f"speed-up of T={high} over T={low}, {stage}: {statistics.median(ratios):.2f}×")


if __name__ == "__main__":
    main()
