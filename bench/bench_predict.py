"""Benchmark of ``LayoutPredictor.predict`` per stage: a real model on a panorama file, or an oracle.

With ``--model`` (or ``--bundled``) this is the end-to-end latency users get: the panorama
file ``--image`` (default: the shipped example) → read + decode + resize + onnxruntime +
layout engine + simplification.

Without it, the oracle model (``tests/service/oracle_model.py``, built with ``onnx``: install the
``test`` extra) returns the exact density logits of a known room, so the network stage is
a near-free constant and the numbers isolate decode, resize, onnxruntime overhead and the
layout engine. The input is a JPEG panorama of ``--image-height`` rows (decoded at reduced
scale when it is larger than the network input); the model input and logit map are
``--height`` × 2·height. Prints the median and minimum of each stage over ``--runs`` runs
after one warm-up, and the thread settings in effect.

    python bench/bench_predict.py [--height 512] [--image-height 1024] [--runs 9] [--threads 2]
    python bench/bench_predict.py --bundled [--image pano.jpg] [--runs 15]
    python bench/bench_predict.py --model M.onnx [--image pano.jpg]
    python bench/bench_predict.py --bundled --images DIR_OR_FILE... [--runs 5]

``--images`` times many panoramas (files, or folders of .jpg/.png) instead of one: each image's
median over ``--runs`` runs, then the median, 90th percentile and maximum of those over the
images, per stage: the budget margin over a range of rooms rather than one example.

**Anchor** (issue 24): the same run then times HorizonNet's published architecture (ResNet-50 +
height compression + 2-layer bi-LSTM, 512×1024 input, random weights; ``horizonnet_anchor.py``),
exported once to ONNX (cached in the temp folder) and run in onnxruntime with the same
``--threads``, and prints seg2reg's end-to-end median (``total``, secondary cameras on) as a
ratio to that network alone: HorizonNet ms / seg2reg ms, so > 1 means seg2reg is that many times
faster. When the model's input is not 512×1024, seg2reg at 512×1024 is also timed with the
oracle model (decode + resize + a near-free network + the layout engine on a 512×1024 map),
because no 512×1024 seg2reg model is bundled; the line says so. The anchor needs torch (for the
one export; ``--no-anchor`` skips it) and is skipped with a message when torch is absent.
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
sys.path.insert(1, str(Path(__file__).resolve().parent))  # for horizonnet_anchor

from seg2reg.service.core.options import TEST_TIME_VIEWS, LayoutOptions  # noqa: E402
from seg2reg.service.runtime.predictor import LayoutPredictor  # noqa: E402
from tests.service.oracle_model import encode_image, oracle_logits, oracle_metadata, write_oracle_model  # noqa: E402


def _panorama_jpeg(height: int) -> bytes:
    """A smooth (JPEG-friendly) random panorama, ``height`` × 2·height."""
    coarse = np.random.default_rng(0).integers(0, 256, (16, 32, 3), dtype=np.uint8)
    return encode_image(cv2.resize(coarse, (2 * height, height), interpolation=cv2.INTER_CUBIC), ".jpg")


EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "synthetic_room.jpg"


def _run(
    predictor: LayoutPredictor, image: "bytes | Path", options: LayoutOptions, runs: int
) -> dict[str, list[float]]:
    predictor.predict(image, options)
    samples: dict[str, list[float]] = {}
    for _ in range(runs):
        for stage, ms in predictor.predict(image, options).timings_ms.items():
            samples.setdefault(stage, []).append(ms)
    return samples


def image_files(paths: list[Path]) -> list[Path]:
    files: list[Path] = []
    for path in paths:
        files.extend(
            sorted(p for p in path.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
            if path.is_dir()
            else [path]
        )
    if not files:
        raise SystemExit("error: --images names no .jpg/.png panorama")
    return files


def _print_over_images(predictor: LayoutPredictor, files: list[Path], options: LayoutOptions, runs: int) -> None:
    """Per stage: median / p90 / max over the images of each image's median over ``runs``."""
    print(f"{len(files)} images; per image the median of {runs} runs, then median / p90 / max over the images (ms)")
    for secondary in (False, True):
        per_image: dict[str, list[float]] = {}
        for file in files:
            for stage, ms in _run(predictor, file, options.replace(secondary=secondary), runs).items():
                per_image.setdefault(stage, []).append(statistics.median(ms))
        cells = [
            f"{stage} {np.median(ms):.1f} / {np.percentile(ms, 90):.1f} / {max(ms):.1f}"
            for stage, ms in per_image.items()
        ]
        print(f"secondary={secondary!s:5}  " + "  ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=int, default=512, help="network input and logit rows")
    parser.add_argument("--image-height", type=int, default=1024, help="JPEG panorama rows")
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument("--model", type=Path, default=None, help="a real ONNX model instead of the oracle")
    parser.add_argument("--bundled", action="store_true", help="the bundled default model")
    parser.add_argument("--image", type=Path, default=EXAMPLE, help="panorama file for --model/--bundled")
    parser.add_argument(
        "--images",
        type=Path,
        nargs="+",
        default=None,
        help="several panoramas (files or folders) for --model/--bundled: spread over images",
    )
    parser.add_argument("--views", type=int, default=1, choices=TEST_TIME_VIEWS, help="test-time views per panorama")
    parser.add_argument("--no-anchor", action="store_true", help="skip the HorizonNet anchor")
    parser.add_argument("--anchor-runs", type=int, default=5, help="timed runs of the HorizonNet anchor")
    args = parser.parse_args()
    if args.images and args.model is None and not args.bundled:
        parser.error("--images needs --model or --bundled (the oracle model has one fixed room)")

    if args.model is not None or args.bundled:
        predictor = LayoutPredictor(args.model, intra_op_threads=args.threads)
        image: "bytes | Path" = args.image
        files = image_files(args.images) if args.images else None
        described = (
            f"{len(files)} images from {', '.join(map(str, args.images))}" if files else f"image {args.image.name}"
        )
    else:
        files = None
        metadata = oracle_metadata(input_height=args.height, input_width=2 * args.height)
        with tempfile.TemporaryDirectory() as scratch:
            model = write_oracle_model(Path(scratch) / "oracle.onnx", oracle_logits(args.height), metadata=metadata)
            predictor = LayoutPredictor(model, intra_op_threads=args.threads)
        image = _panorama_jpeg(args.image_height)
        described = f"image {args.image_height}×{2 * args.image_height} JPEG ({len(image)} B)"
    meta = predictor.metadata
    args._input_512 = (meta.input_height, meta.input_width) == (512, 1024)
    options = LayoutOptions(test_time_views=args.views)
    print(
        f"threads: onnxruntime intra-op {args.threads}, cv2 {cv2.getNumThreads()}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, cores {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"model {meta.name}, network {meta.input_height}×{meta.input_width}, {args.views} view(s); {described}")
    if files:
        _print_over_images(predictor, files, options, args.runs)
        return
    print(f"median (min) ms over {args.runs} runs")
    for secondary in (False, True):
        samples = _run(predictor, image, options.replace(secondary=secondary), args.runs)
        cells = [f"{stage} {statistics.median(ms):.1f} ({min(ms):.1f})" for stage, ms in samples.items()]
        print(f"secondary={secondary!s:5}  " + "  ".join(cells))
    if not args.no_anchor:
        total = statistics.median(samples["total"])
        _anchor(args, f"seg2reg {meta.input_height}×{meta.input_width} ({meta.name})", total, options)


def _seg2reg_at_512(args: argparse.Namespace, options: LayoutOptions) -> float:
    """Median end-to-end ms of the oracle predictor at 512×1024 (see the module docstring)."""
    metadata = oracle_metadata(input_height=512, input_width=1024)
    with tempfile.TemporaryDirectory() as scratch:
        model = write_oracle_model(Path(scratch) / "oracle.onnx", oracle_logits(512), metadata=metadata)
        predictor = LayoutPredictor(model, intra_op_threads=args.threads)
    samples = _run(predictor, _panorama_jpeg(1024), options, args.runs)
    return statistics.median(samples["total"])


def _anchor(args: argparse.Namespace, described: str, seg2reg_ms: float, options: LayoutOptions) -> None:
    """Time HorizonNet (ResNet-50 + bi-LSTM, 512×1024) and print seg2reg's ratios to it."""
    import horizonnet_anchor

    try:
        path = horizonnet_anchor.export()  # torch only for the one-time export
    except ImportError:
        print("anchor: skipped — torch is not installed (it exports HorizonNet to ONNX once) and no export is cached")
        return
    times = horizonnet_anchor.time_onnx(path, args.threads, max(args.anchor_runs, 1))
    anchor = statistics.median(times)
    print(
        f"anchor: HorizonNet ResNet-50 + bi-LSTM 512×1024, onnxruntime {args.threads} thread(s), random weights: "
        f"median {anchor:.0f} ms (min {min(times):.0f}) over {len(times)} runs"
    )
    ratio = anchor / seg2reg_ms
    print(f"  {described}, end to end, secondary on: {seg2reg_ms:.1f} ms → HorizonNet / seg2reg = {ratio:.1f}×")
    if getattr(args, "_input_512", False):
        return
    at_512 = _seg2reg_at_512(args, options)
    print(
        f"  no 512×1024 seg2reg model is bundled; measured instead: the oracle predictor at 512×1024 "
        f"(decode + resize + near-free network + engine on a 512×1024 map) {at_512:.1f} ms "
        f"→ HorizonNet / that = {anchor / at_512:.1f}× (a 512×1024 seg2reg network's own time would add to it)"
    )


if __name__ == "__main__":
    main()
