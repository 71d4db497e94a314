"""Benchmark of Seg2Reg training throughput: images/s of full training steps.

A step is: normalise → DensityNet forward → L_pri + L_2nd + L_seg (32 secondary cameras ×
W rays × 1024 samples to far 16, the paper's settings) → backward → Adam step. Batches are
synthetic rooms (``seg2reg.data.synth``) prepared once, so the step time excludes data
loading; the NumPy target preparation per image (``prepare_targets``) is timed separately
("targets"). Prints the median and minimum over ``--runs`` steps after ``--warmup`` steps, the
per-phase medians, the process CPU time per step (on a busy shared VM it shows what the step
itself needs), and the thread settings.

``--precisions fp32 bf16`` times each backbone with the forward in float32 and under bfloat16
autocast (``precision: bf16`` in a training config; the losses stay float32).
``--memory-formats channels_last contiguous`` times the weights and images in NHWC (what the
trainer uses) against NCHW. ``--frozen-stages 0 3`` times the step with the backbone's leading
stages frozen (``finetune.frozen_stages``: no gradient into them, so no backward pass through them).

    python bench/bench_train.py [--backbones resnet18 resnet34] [--precisions fp32 bf16]
        [--memory-formats channels_last contiguous] [--frozen-stages 0 3] [--height 256] [--batch 2]
        [--runs 5] [--threads N]
"""

from __future__ import annotations

import argparse
import itertools
import os
import resource
import time

import numpy as np
import torch

from seg2reg.data.synth import generate_sample
from seg2reg.model import losses
from seg2reg.model.network import DensityNetConfig, build_network
from seg2reg.model.training.config import PRECISIONS
from seg2reg.model.training.data import TrainingItem, collate, prepare_targets
from seg2reg.model.training.finetune import freeze_stages
from seg2reg.model.training.trainer import forward_logits, to_training_layout

MEMORY_FORMATS = {"channels_last": torch.channels_last, "contiguous": torch.contiguous_format}


def _thread_report() -> str:
    env = " ".join(f"{k}={os.environ.get(k, 'unset')}" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"))
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"cpus={os.cpu_count()} torch.get_num_threads()={torch.get_num_threads()} {env} loadavg={load}"


def _batch(height: int, batch_size: int, n_cameras: int) -> tuple[object, float]:
    """A collated batch of synthetic rooms and the median ms of ``prepare_targets`` per image."""
    items, target_ms = [], []
    for seed in range(batch_size):
        sample = generate_sample(seed, height, 2 * height)
        start = time.perf_counter()
        targets = prepare_targets(sample, n_cameras, 2 * height, np.random.default_rng(seed))
        target_ms.append((time.perf_counter() - start) * 1e3)
        items.append(TrainingItem(sample, targets))
    return collate(items), float(np.median(target_ms))


def bench(
    backbone: str,
    precision: str,
    memory_format: str,
    height: int,
    batch_size: int,
    n_cameras: int,
    warmup: int,
    runs: int,
    frozen_stages: int = 0,
) -> dict[str, float]:
    """Median/min step seconds, per-phase medians (s), CPU s per step and images/s."""
    torch.manual_seed(0)
    layout = MEMORY_FORMATS[memory_format]
    network = build_network(DensityNetConfig(backbone=backbone, input_height=height, input_width=2 * height))
    network = to_training_layout(network, torch.device("cpu"), layout)
    freeze_stages(network.backbone, frozen_stages)
    optimizer = torch.optim.Adam([p for p in network.parameters() if p.requires_grad], lr=1e-4)
    batch, target_ms = _batch(height, batch_size, n_cameras)
    phases: dict[str, list[float]] = {"forward": [], "loss": [], "backward": [], "step": [], "cpu": []}
    for run in range(warmup + runs):
        cpu_start, t0 = time.process_time(), time.perf_counter()
        logits = forward_logits(network, network.normalize(batch.images), precision, layout)
        t1 = time.perf_counter()
        result = losses.seg2reg_losses(logits, batch.targets)
        t2 = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        result.total.backward()
        t3 = time.perf_counter()
        optimizer.step()
        t4 = time.perf_counter()
        if run >= warmup:
            for name, seconds in zip(("forward", "loss", "backward", "step"), (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                phases[name].append(seconds)
            phases["cpu"].append(time.process_time() - cpu_start)
    totals = np.sum([phases[n] for n in ("forward", "loss", "backward", "step")], axis=0)
    report = {name: float(np.median(values)) for name, values in phases.items()}
    report.update(median=float(np.median(totals)), min=float(np.min(totals)), targets_ms=target_ms)
    report["images_per_s"] = batch_size / report["median"]
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backbones", nargs="+", default=["resnet18", "resnet34"])
    parser.add_argument("--precisions", nargs="+", choices=PRECISIONS, default=["fp32"])
    parser.add_argument("--memory-formats", nargs="+", choices=list(MEMORY_FORMATS), default=["channels_last"])
    parser.add_argument("--height", type=int, default=256, help="input height H (width 2H)")
    parser.add_argument("--batch", type=int, default=2, help="images per step")
    parser.add_argument("--cameras", type=int, default=32, help="secondary cameras per image")
    parser.add_argument(
        "--frozen-stages", type=int, nargs="+", default=[0], help="finetune.frozen_stages values to time"
    )
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--runs", type=int, default=5, help="timed steps (median reported)")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    print(_thread_report())
    print(
        f"{args.height}×{2 * args.height}, batch {args.batch}, {args.cameras} secondary cameras × "
        f"{2 * args.height} rays × 1024 samples, far 16; {args.runs} timed steps after {args.warmup} warm-up"
    )
    print(
        f"{'backbone':<10} {'prec':<5} {'layout':<13} {'frozen':>6} {'img/s':>7} {'step s median (min)':>20} "
        f"{'fwd':>6} {'loss':>6} {'bwd':>6} "
        f"{'adam':>6} {'cpu s':>6} {'targets ms/img':>15}"
    )
    grid = itertools.product(args.backbones, args.precisions, args.memory_formats, args.frozen_stages)
    for backbone, precision, layout, frozen in grid:
        r = bench(backbone, precision, layout, args.height, args.batch, args.cameras, args.warmup, args.runs, frozen)
        print(
            f"{backbone:<10} {precision:<5} {layout:<13} {frozen:>6} {r['images_per_s']:>7.3f} "
            f"{r['median']:>12.2f} ({r['min']:.2f}) {r['forward']:>6.2f} "
            f"{r['loss']:>6.2f} {r['backward']:>6.2f} {r['step']:>6.2f} {r['cpu']:>6.2f} {r['targets_ms']:>15.1f}"
        )
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak_mib:.0f} MiB; loadavg after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
