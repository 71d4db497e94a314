"""Inputs and comparisons shared by the batch tests: distinct panoramas the oracle model reads fast,
and a job run while one of its workers is killed."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import pyarrow as pa

from seg2reg.service.batch import BatchConfig, BatchReport, read_results, run_batch
from seg2reg.service.batch.rows import VOLATILE_COLUMNS
from seg2reg.service.batch.store import PartStore
from tests.service.oracle_model import encode_image

FAST = {"align": "off"}
"""Options that keep the oracle model's predictions short (no line detection on the test images)."""


def smooth_panorama(seed: int, height: int = 256) -> np.ndarray:
    """(height, 2·height, 3) uint8: smooth colour blobs, a different image per seed."""
    coarse = np.random.default_rng(seed).integers(0, 256, (8, 16, 3), dtype=np.uint8)
    return cv2.resize(coarse, (2 * height, height), interpolation=cv2.INTER_CUBIC)


def write_panoramas(folder: Path, count: int, start: int = 0) -> list[Path]:
    """``count`` PNG panoramas ``room-<seed>.png`` in ``folder`` (half of them in ``folder/deeper``)."""
    paths = []
    for seed in range(start, start + count):
        path = folder / ("deeper" if seed % 2 else "") / f"room-{seed:03d}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(encode_image(smooth_panorama(seed)))
        paths.append(path)
    return paths


def stable_rows(table: pa.Table) -> list[dict[str, Any]]:
    """The table's rows without what differs between two runs (timings, worker), sorted by input."""
    rows = []
    for row in table.drop_columns(list(VOLATILE_COLUMNS)).to_pylist():
        if row["layout_json"] is not None:
            document = json.loads(row["layout_json"])
            document.pop("timing_ms")
            row["layout_json"] = document
        rows.append(row)
    return sorted(rows, key=lambda row: (row["input"], row["input_id"]))


def process_ids() -> list[int]:
    """Every process id on this machine (from /proc)."""
    return [int(entry) for entry in os.listdir("/proc") if entry.isdigit()]


def command_line(pid: int) -> bytes:
    """The process's command line, NUL-separated (its title for a Ray actor); empty once it is gone."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as stream:
            return stream.read()
    except OSError:
        return b""


def children_of(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for child in process_ids():
        try:
            with open(f"/proc/{child}/stat") as stream:
                fields = stream.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(child)
    return found


def run_killing_one(
    config: BatchConfig, engine: Any, workers: Callable[[], list[int]], timeout_s: float
) -> tuple[BatchReport, list[int]]:
    """``run_batch(config, engine)`` while a watcher SIGKILLs the first of ``workers()`` once a part
    file of ``config.out`` is committed (mid-job: the rest still computing); the report and the
    process ids killed (none if no worker showed within ``timeout_s``)."""
    killed: list[int] = []

    def kill_one() -> None:
        deadline = time.monotonic() + timeout_s
        while not killed and time.monotonic() < deadline:
            found = workers()
            if PartStore(config.out).parts() and found:
                os.kill(found[0], signal.SIGKILL)
                killed.append(found[0])
            time.sleep(0.05)

    watcher = threading.Thread(target=kill_one)
    watcher.start()
    try:
        report = run_batch(config, engine)
    finally:
        watcher.join()
    return report, killed


def assert_each_input_once(out: Path, reference: Path, count: int) -> None:
    """The table under ``out`` has ``count`` rows, one per input, equal to those under ``reference``."""
    table = read_results(out)
    assert table.num_rows == count and len(set(table["input_id"].to_pylist())) == count
    assert stable_rows(table) == stable_rows(read_results(reference))
