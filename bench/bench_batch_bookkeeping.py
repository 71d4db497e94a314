"""What ``seg2reg batch`` itself costs at archive scale: finding, planning, committing, resuming and
reading back ``--inputs`` panoramas (default 100,000), with the layouts replayed, not computed.

The inputs are hard links of a copy of one demo panorama in a tree of folders of 100 (distinct
paths, so distinct inputs; a new copy every ``LINKS_PER_COPY`` links, below ext4's link limit). One
input is computed for real (``work.process_tasks`` with the bundled model); the ``replay`` engine
then answers every task with that row under the task's own identity, so that what is timed is the
job's own work, not the network's:

1. ``discover``: ``discover_inputs`` on the tree (recursive);
2. ``first run``: ``run_batch`` into an empty OUT (the model's hash, the plan, a commit every 256
   rows, the final compaction);
3. ``resume``: the same ``run_batch`` again: every input judged done from OUT's index and its file's
   stamp, none computed;
4. ``read back``: ``read_results(OUT)``, the whole table, a row per input.

Each phase's wall time, microseconds per input, and the process's peak RSS are printed with the
CPU; the per-input compute time (``bench/bench_batch.py``) is about 0.2 CPU-seconds, so a phase
costing microseconds per input is what a job of that size pays on top.

    python bench/bench_batch_bookkeeping.py [--inputs 100000]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_service import cpu_description  # noqa: E402

from seg2reg.service.batch import BatchConfig, read_results, run_batch  # noqa: E402
from seg2reg.service.batch.inputs import discover_inputs  # noqa: E402
from seg2reg.service.batch.work import BatchTask, process_tasks  # noqa: E402
from seg2reg.service.runtime.predictor import LayoutPredictor  # noqa: E402

DEMO = Path(os.environ.get("SEG2REG_DATA", "../shared/data")) / "demo_panos" / "no_gt" / "dulanet_fig_001.jpg"
PER_FOLDER = 100
LINKS_PER_COPY = 50_000
IDENTITY = ("input", "input_id", "options_key", "options")
"""The columns a row takes from its task's context; the rest is the replayed layout's."""


class ReplayEngine:
    """Answers each task with one real row, under the task's identity (module docstring)."""

    name = "replay"

    def __init__(self) -> None:
        self.predictor = LayoutPredictor(intra_op_threads=1)
        self.template: dict[str, Any] | None = None

    def run(self, tasks: list[BatchTask]) -> Iterator[dict[str, Any]]:
        for task in tasks:
            if self.template is None:
                self.template = process_tasks(self.predictor, [task])[0]
            context = dataclasses.asdict(task.context)
            yield {**self.template, **{name: context[name] for name in IDENTITY}}


def make_tree(root: Path, count: int) -> None:
    """``count`` hard links of copies of the demo panorama, ``PER_FOLDER`` to a folder."""
    copies = root.parent / "copies"
    copies.mkdir()
    for index in range(count):
        source = copies / f"copy-{index // LINKS_PER_COPY}.jpg"
        if index % LINKS_PER_COPY == 0:
            shutil.copy2(DEMO, source)
        folder = root / f"home-{index // PER_FOLDER:05d}"
        if index % PER_FOLDER == 0:
            folder.mkdir(parents=True)
        os.link(source, folder / f"pano-{index % PER_FOLDER:03d}.jpg")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--inputs", type=int, default=100_000)
    args = parser.parse_args()
    print(cpu_description())
    with tempfile.TemporaryDirectory(prefix="seg2reg-bookkeeping-") as work:
        tree, out = Path(work) / "archive", Path(work) / "out"
        start = time.perf_counter()
        make_tree(tree, args.inputs)
        print(f"{args.inputs} inputs (hard links) made in {time.perf_counter() - start:.1f} s")
        config = BatchConfig(str(tree), out)
        phases: list[tuple[str, float, str]] = []
        start = time.perf_counter()
        found = discover_inputs(str(tree))
        phases.append(("discover", time.perf_counter() - start, f"{len(found)} inputs"))
        for phase in ("first run", "resume"):
            start = time.perf_counter()
            report = run_batch(config, ReplayEngine())
            seconds = time.perf_counter() - start
            phases.append((phase, seconds, f"{report.computed} computed, {report.skipped} already done"))
        start = time.perf_counter()
        table = read_results(out)
        phases.append(("read back", time.perf_counter() - start, f"{table.num_rows} rows"))
        parts = len(list(out.glob("part-*.parquet")))
        for name, seconds, what in phases:
            print(f"{name:10s} {seconds:8.2f} s  {1e6 * seconds / args.inputs:7.1f} µs/input  ({what})")
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{parts} part files; peak RSS {peak:.0f} MiB")


if __name__ == "__main__":
    main()
