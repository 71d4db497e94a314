"""The work of one input, wherever it runs (a local worker process or a Ray actor).

``process_tasks(predictor, tasks)`` returns one row per task (``rows``), never raising for an
input: a bad image, an unreadable file or a failed write is that input's error row. While the
predictor computes one input, a thread reads, hashes and decodes the next (the decoder and the
network release Python's lock), so a worker's core does not wait for the disk or the network
store. The image is decoded as ``LayoutPredictor.predict`` decodes a path (the same pixels, so
the same layout); its ``timing_ms.decode`` is that decode's time.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Optional, Union

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.batch.inputs import content_sha256, read_source, source_stamp
from seg2reg.service.batch.rows import RowContext, error_row, layout_row
from seg2reg.service.core.errors import ImageTooLargeError, Seg2RegError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.outputs import OUTPUT_FORMATS, OutputSource
from seg2reg.service.outputs.document import LayoutResponse, ModelInfo
from seg2reg.service.runtime.image_io import ImageLimits, read_image
from seg2reg.service.runtime.predictor import LayoutPredictor

WRITE_SUFFIXES = {kind: OUTPUT_FORMATS[kind].suffix for kind in ("json", "overlay", "plan", "mesh")}
"""``--write`` kinds, formats of the registry, and the suffix of each file (``<name><suffix>`` under ``OUT/_files``)."""

UNREADABLE = "unreadable_input"
WRITE_FAILED = "write_failed"
INTERNAL = "internal_error"


@dataclass(frozen=True)
class WorkerSetup:
    """How a worker loads its predictor: the model, its threads and the image limits."""

    model_path: Optional[str]
    threads: int = 1
    limits: ImageLimits = ImageLimits()

    def load(self) -> LayoutPredictor:
        return LayoutPredictor(
            self.model_path,
            intra_op_threads=self.threads,
            aspect_tolerance=self.limits.aspect_tolerance,
            max_pixels=self.limits.max_pixels,
            max_bytes=self.limits.max_bytes,
        )


@dataclass(frozen=True)
class BatchTask:
    """One input to compute: its row's identity, its options, and the files to write.

    Attributes:
        files_dir: the absolute ``OUT/_files`` folder; ``name`` the input's file name there.
    """

    context: RowContext
    options: LayoutOptions
    name: str
    writes: tuple[str, ...]
    files_dir: str


@dataclass(frozen=True)
class _Loaded:
    data: bytes
    rgb: NDArray[np.uint8]
    decode_ms: float
    source: dict[str, Any]


@dataclass(frozen=True)
class _Failed:
    code: str
    message: str
    source: dict[str, Any]


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _load(task: BatchTask, limits: ImageLimits, min_height: int) -> Union[_Loaded, _Failed]:
    uri = task.context.input
    stamp = source_stamp(uri)
    try:
        data = read_source(uri, limits.max_bytes)
    except OSError as exc:
        return _Failed(UNREADABLE, f"{uri}: {exc.strerror or exc}", {"source_stamp": stamp})
    except Seg2RegError as exc:
        return _Failed(exc.code, exc.message, {"source_stamp": stamp})
    source = {"content_sha256": content_sha256(data), "size_bytes": len(data), "source_stamp": stamp}
    if len(data) > limits.max_bytes:
        too_large = ImageTooLargeError(f"{uri}: file is larger than the limit of {limits.max_bytes} bytes")
        return _Failed(too_large.code, too_large.message, source)
    start = time.perf_counter()
    try:
        rgb = read_image(data, limits, min_height=min_height)
    except Seg2RegError as exc:
        return _Failed(exc.code, f"{uri}: {exc.message.removeprefix('image: ')}", source)
    return _Loaded(data, rgb, 1e3 * (time.perf_counter() - start), source)


def process_tasks(predictor: LayoutPredictor, tasks: list[BatchTask]) -> list[dict[str, Any]]:
    """One row per task, in order; the next input is read and decoded while one is computed."""
    rows: list[dict[str, Any]] = []
    worker = worker_name()
    min_height = predictor.metadata.input_height
    with ThreadPoolExecutor(1, thread_name_prefix="seg2reg-batch-read") as reader:
        pending: Optional[Future] = reader.submit(_load, tasks[0], predictor.limits, min_height) if tasks else None
        for index, task in enumerate(tasks):
            loaded = pending.result()  # type: ignore[union-attr]
            if index + 1 < len(tasks):
                pending = reader.submit(_load, tasks[index + 1], predictor.limits, min_height)
            rows.append(_row(predictor, task, loaded, worker))
    return rows


def _row(predictor: LayoutPredictor, task: BatchTask, loaded: Union[_Loaded, _Failed], worker: str) -> dict[str, Any]:
    context = dataclasses.replace(task.context, source=loaded.source)
    if isinstance(loaded, _Failed):
        return error_row(context, loaded.code, loaded.message, worker)
    try:
        layout = predictor.predict(loaded.rgb, task.options)
    except Seg2RegError as exc:
        return error_row(context, exc.code, f"{task.context.input}: {exc.message}", worker)
    except Exception as exc:  # noqa: BLE001 - one input's failure is its row, never the job's
        return error_row(context, INTERNAL, f"{task.context.input}: {type(exc).__name__}: {exc}", worker)
    layout = _with_decode_time(layout, loaded.decode_ms)
    document = LayoutResponse.from_layout(
        layout, ModelInfo.from_metadata(predictor.metadata), include_primary=task.options.include_primary
    )
    try:
        files = _write_files(predictor, task, layout, loaded.data)
    except (OSError, Seg2RegError) as exc:
        message = exc.message if isinstance(exc, Seg2RegError) else (exc.strerror or str(exc))
        return error_row(context, WRITE_FAILED, f"{task.context.input}: cannot write its files: {message}", worker)
    return layout_row(context, document.model_dump(mode="json"), files, worker)


def _with_decode_time(layout: Layout, decode_ms: float) -> Layout:
    """The layout's timings with ``decode`` the decode that ran before ``predict`` (and in ``total``)."""
    timings = dict(layout.timings_ms)
    timings["total"] = timings.get("total", 0.0) - timings.get("decode", 0.0) + decode_ms
    timings["decode"] = decode_ms
    ordered = {"decode": decode_ms, **{stage: ms for stage, ms in timings.items() if stage != "decode"}}
    return dataclasses.replace(layout, timings_ms=MappingProxyType(ordered))


def _write_files(predictor: LayoutPredictor, task: BatchTask, layout: Layout, data: bytes) -> list[str]:
    """Write the task's ``--write`` files atomically, by the output formats' own writers (the bytes
    ``seg2reg predict`` writes); their paths relative to OUT."""
    if not task.writes:
        return []
    formats = [OUTPUT_FORMATS[kind] for kind in task.writes]
    pixels = read_image(data, predictor.limits) if any(output.needs_panorama for output in formats) else None
    model = ModelInfo.from_metadata(predictor.metadata)
    source = OutputSource(pixels, None, Path(task.context.input).name, model, task.options.include_primary)
    written = []
    for output in formats:
        relative = f"{task.name}{output.suffix}"
        write_atomically(Path(task.files_dir) / relative, output.render(layout, source))
        written.append(f"{Path(task.files_dir).name}/{relative}")
    return written
