"""Benchmark of the density network: parameter counts and ONNX latency.

1. Parameters of every registered backbone and of the Seg2Reg head (D = 64) on it.
2. onnxruntime latency of exported models (uint8 input, in-graph normalisation, head
   stride 4) at 256×512 and 512×1024, fp32 and static int8 QDQ, median (min) ms of
   ``--runs`` runs after 2 warm-ups, with ``--threads`` intra-op threads.

Weights are random; BatchNorm statistics come from a few train-mode passes over
synthetic room panoramas so that activations have realistic ranges for int8
calibration (calibrated on 8 such rooms).

    python bench/bench_network.py [--backbones resnet18,resnet34] [--runs 7] [--threads 2] [--no-int8]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from seg2reg.data.synth import generate_sample
from seg2reg.model.backbones import list_backbones
from seg2reg.model.export import export_onnx
from seg2reg.model.head import count_parameters
from seg2reg.model.network import DensityNet, DensityNetConfig
from seg2reg.service.runtime.onnx_runtime import ort

SIZES = (256, 512)
CALIBRATION_IMAGES = 8


def parameter_table() -> None:
    print(f"{'backbone':>14} {'backbone params':>16} {'head params (D=64)':>19} {'channels':>22}")
    for name in list_backbones():
        network = DensityNet(DensityNetConfig(backbone=name, head_dim=64))
        channels = "/".join(str(c) for c in network.backbone.feature_info.channels())
        print(
            f"{name:>14} {count_parameters(network.backbone):>16,} {count_parameters(network.head):>19,} {channels:>22}"
        )


def _room_images(height: int, count: int, first_seed: int) -> list[np.ndarray]:
    return [generate_sample(first_seed + i, height, 2 * height).image for i in range(count)]


def _network_with_statistics(backbone: str, height: int) -> DensityNet:
    torch.manual_seed(0)
    network = DensityNet(DensityNetConfig(backbone=backbone, input_height=height, input_width=2 * height)).train()
    images = np.stack(_room_images(height, 4, 100)).astype(np.float32) / 255
    batch = (
        torch.from_numpy(images).permute(0, 3, 1, 2) - torch.tensor(network.config.mean).view(1, 3, 1, 1)
    ) / torch.tensor(network.config.std).view(1, 3, 1, 1)
    with torch.no_grad():
        for _ in range(3):
            network(batch)
    return network.eval()


def _latency(path: Path, image: np.ndarray, runs: int, threads: int) -> tuple[float, float]:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    feed = {"image": image[None]}
    for _ in range(2):
        session.run(None, feed)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        session.run(None, feed)
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times)), float(np.min(times))


def latency_table(backbones: list[str], runs: int, threads: int, int8: bool) -> None:
    print(f"\nONNX latency, onnxruntime {ort.__version__}, intra_op_threads={threads}, median (min) ms of {runs} runs")
    print(f"{'backbone':>14} {'input':>9} {'fp32':>16} {'int8 QDQ':>16} {'fp32/int8 MB':>13} {'int8 corr':>9}")
    print("  (int8 corr: min Pearson correlation with fp32 logits over rendered-room inputs)")
    for backbone in backbones:
        for height in SIZES:
            with tempfile.TemporaryDirectory() as scratch:
                scratch_dir = Path(scratch)
                calibration = scratch_dir / "calibration"
                calibration.mkdir()
                for index, image in enumerate(_room_images(height, CALIBRATION_IMAGES, 200)):
                    cv2.imwrite(str(calibration / f"{index}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
                report = export_onnx(
                    _network_with_statistics(backbone, height),
                    scratch_dir / "model.onnx",
                    int8_calibration_dir=calibration if int8 else None,
                )
                test_image = generate_sample(999, height, 2 * height).image
                fp32 = _latency(report.path, test_image, runs, threads)
                cells = [f"{fp32[0]:7.1f} ({fp32[1]:5.1f})"]
                sizes = f"{report.size_bytes / 1e6:.1f}"
                correlation = "-"
                if report.int8 is not None:
                    quantized = _latency(report.int8.path, test_image, runs, threads)
                    cells.append(f"{quantized[0]:7.1f} ({quantized[1]:5.1f})")
                    sizes += f"/{report.int8.size_bytes / 1e6:.1f}"
                    rooms = [c.correlation for c in report.int8.cases if c.name != "random"]
                    correlation = f"{min(rooms):.4f}"
                else:
                    cells.append("-")
                worst = max(case.max_abs_diff for case in report.parity)
                print(
                    f"{backbone:>14} {height:>4}×{2 * height:<4} {cells[0]:>16} {cells[1]:>16} {sizes:>13} "
                    f"{correlation:>9}"
                    f"   (torch/ORT max |Δ| {worst:.1e})"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backbones", default="resnet18,resnet34", help="comma-separated, for the latency table")
    parser.add_argument("--runs", type=int, default=7, help="timed runs per model (≥ 5)")
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument("--no-int8", action="store_true", help="skip the int8 models")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"cpus={os.cpu_count()} torch threads={torch.get_num_threads()}")
    parameter_table()
    latency_table(args.backbones.split(","), max(args.runs, 5), args.threads, not args.no_int8)


if __name__ == "__main__":
    main()
