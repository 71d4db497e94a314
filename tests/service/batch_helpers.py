"""Inputs and comparisons shared by the batch tests: distinct panoramas the oracle model reads fast."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa

from seg2reg.service.batch.rows import VOLATILE_COLUMNS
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


def children_of(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stream:
                fields = stream.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(entry))
    return found
