"""Synthetic generator throughput: median s/image on one core, images/s with 1 and 2 workers.

Usage: python bench/bench_synth.py [--size 512x1024] [--n 24] [--repeats 3] [--config SYNTH.yaml]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

from seg2reg.data.synth import generate_sample
from seg2reg.data.synth.batch import parse_size, write_dataset
from seg2reg.data.synth.config import SynthConfig, load_synth_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="512x1024")
    parser.add_argument("--n", type=int, default=24, help="images per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--config", help="generator settings (SynthConfig fields), as for seg2reg synth --config")
    args = parser.parse_args()
    config = load_synth_config(args.config) if args.config else SynthConfig()
    height, width = parse_size(args.size)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)
    generate_sample(10_000, height, width, config)
    per_image, cpu_per_image = [], []
    for seed in range(args.n * args.repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        generate_sample(seed, height, width, config)
        per_image.append(time.perf_counter() - start)
        cpu_per_image.append(time.process_time() - cpu_start)
    print(
        f"settings {args.config or 'defaults'}, size {height}x{width}, cv2 threads {cv2.getNumThreads()}, "
        f"cpus {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.1f} (other processes slow the wall-clock numbers)"
    )
    print(
        f"generate_sample (1 core, in memory): median {statistics.median(per_image):.3f} s/image wall, "
        f"{statistics.median(cpu_per_image):.3f} s/image CPU, "
        f"p90 wall {sorted(per_image)[int(0.9 * len(per_image))]:.3f} s, "
        f"over {len(per_image)} images"
    )
    for workers in (1, 2):
        rates = []
        for repeat in range(args.repeats):
            seeds = range(repeat * args.n, (repeat + 1) * args.n)
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                write_dataset(out, seeds, height, width, config, workers=workers)
                rates.append(args.n / (time.perf_counter() - start))
        print(
            f"write_dataset, {workers} worker(s), JPEG to disk: median {statistics.median(rates):.2f} images/s "
            f"(runs: {', '.join(f'{r:.2f}' for r in rates)})"
        )


if __name__ == "__main__":
    main()
