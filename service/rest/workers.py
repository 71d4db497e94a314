"""Inference in worker processes: one ``LayoutPredictor`` per process, no shared interpreter lock.

The layout engine is NumPy, OpenCV and GEOS, whose calls release Python's global interpreter
lock, but the Python between them does not: two inferences on threads of one process wait for
each other there. On 2 cores that cost the service 6–16 % of its throughput against the
in-process ceiling (``bench/bench_service.py``). With ``SEG2REG_INFERENCE=processes`` (the
default) each of the ``concurrency`` inferences runs in a process of its own, started with
``spawn`` (a fork of a process that already runs threads may inherit held locks), which loads the
model once and answers requests one at a time.

``WorkerPool.answer`` is called from the service's inference threads (``admission``), which
bound how many run at once to the number of workers, so a free worker is always there; the
thread then waits, without the lock, while its worker computes. The upload's bytes go to the
worker, and the ``Layout`` and the rendered body (overlay, plan, mesh) come back pickled. The
worker's own errors (bad image, no layout) come back as the same exceptions. A worker that dies
(killed, out of memory) during a request fails that request with ``WorkerCrashedError`` (HTTP
500, counted against readiness); one found dead while idle is replaced and the request runs on
its successor. A replacement loads the model on its first request.

Each worker starts with ``OPENCV_IO_MAX_IMAGE_PIXELS`` at the service's pixel cap
(``image_io.opencv_pixel_limit_env``): OpenCV, which reads it once at import, then refuses to
decode any image above the cap before allocating it, whatever the header parse said.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import queue
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2

from seg2reg.service.core.errors import WorkerCrashedError
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.outputs import OutputFormat
from seg2reg.service.rest.health import NOT_LOADED, WARM_UP_FAILED, ModelHealth, warm_up
from seg2reg.service.rest.negotiation import render_output
from seg2reg.service.runtime.blas import limit_blas_threads
from seg2reg.service.runtime.image_formats import DEFAULT_FORMATS
from seg2reg.service.runtime.image_io import opencv_pixel_limit_env
from seg2reg.service.runtime.predictor import LayoutPredictor

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker process needs to load its predictor (``ServiceSettings`` stays in the parent).

    Attributes:
        model_path: the ONNX model, or None for the bundled one.
        intra_op_threads: onnxruntime and OpenCV threads of the worker.
        aspect_tolerance, max_pixels, max_bytes, image_formats: the image limits (``ImageLimits``).
    """

    model_path: Optional[Path]
    intra_op_threads: int
    aspect_tolerance: float
    max_pixels: int
    max_bytes: int
    image_formats: frozenset[str] = DEFAULT_FORMATS

    def load_predictor(self) -> LayoutPredictor:
        """The predictor these settings describe (the parent's own, or a worker's)."""
        return LayoutPredictor(
            self.model_path,
            intra_op_threads=self.intra_op_threads,
            aspect_tolerance=self.aspect_tolerance,
            max_pixels=self.max_pixels,
            max_bytes=self.max_bytes,
            image_formats=self.image_formats,
        )


_predictor: Optional[LayoutPredictor] = None
"""The worker process's own predictor, set by ``_start_worker`` (unused in the parent)."""


PARENT_CHECK_S = 1.0
"""How often a worker checks that the process that started it is alive, seconds."""


def _exit_with_parent(parent: int) -> None:
    """Exit this worker as soon as ``parent`` is gone (killed with SIGKILL, say, so it could not stop
    its workers): an orphan would hold its model's memory for ever."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


def _start_worker(config: WorkerConfig) -> None:
    """Initializer of a worker process: a watch on the parent, thread limits as the parent's, then
    the model."""
    global _predictor
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True).start()
    cv2.setNumThreads(config.intra_op_threads)
    limit_blas_threads()
    _predictor = config.load_predictor()


def _worker_predictor() -> LayoutPredictor:
    if _predictor is None:
        raise RuntimeError("not in an inference worker: _start_worker has not run in this process")
    return _predictor


def _warm_up_worker() -> bool:
    """In a worker: the warm-up inference of ``health.warm_up``; whether it passed."""
    health = ModelHealth(ready_after_failures=1)
    warm_up(_worker_predictor(), health)
    return health.ready


Answer = tuple[Layout, Optional[bytes]]
"""The layout of a request, and the body of its non-JSON output (None for JSON)."""


def compute_answer(
    predictor: LayoutPredictor,
    data: bytes,
    options: LayoutOptions,
    output: OutputFormat,
    filename: Optional[str] = None,
) -> Answer:
    """The work of one ``POST /layout``, wherever it runs: the layout of the upload ``data``, and the
    body of a non-JSON ``output`` (``filename``: the upload's, the plan's title)."""
    layout = predictor.predict(data, options)
    return layout, None if output.name == "json" else render_output(output, layout, data, predictor.limits, filename)


def _answer_in_worker(data: bytes, options: LayoutOptions, output: OutputFormat, filename: Optional[str]) -> Answer:
    """``compute_answer`` with this worker's predictor."""
    return compute_answer(_worker_predictor(), data, options, output, filename)


class WorkerPool:
    """``size`` worker processes, each a one-process executor with its own model.

    Args:
        config: how each worker loads its predictor.
        size: number of workers (the service's concurrency).
    """

    def __init__(self, config: WorkerConfig, size: int) -> None:
        self.config = config
        self._context = multiprocessing.get_context("spawn")
        self._free: queue.SimpleQueue[ProcessPoolExecutor] = queue.SimpleQueue()
        self._workers = [self._spawn() for _ in range(size)]
        for worker in self._workers:
            self._free.put(worker)

    def _spawn(self) -> ProcessPoolExecutor:
        os.environ.update(opencv_pixel_limit_env(self.config.max_pixels))  # inherited by the new process
        return ProcessPoolExecutor(1, mp_context=self._context, initializer=_start_worker, initargs=(self.config,))

    def warm_up(self, health: ModelHealth) -> None:
        """Start every worker and run its warm-up inference; ``health`` turns not ready if one fails."""
        futures = [worker.submit(_warm_up_worker) for worker in self._workers]
        for future in futures:
            try:
                passed = future.result()
            except BrokenProcessPool:
                logger.error("an inference worker died while loading its model")
                health.not_ready(NOT_LOADED)
                return
            if not passed:
                health.not_ready(WARM_UP_FAILED)
                return

    def answer(
        self, data: bytes, options: LayoutOptions, output: OutputFormat, filename: Optional[str] = None
    ) -> Answer:
        """The layout and rendered body of one request, computed by a free worker (blocks until done).

        Raises:
            WorkerCrashedError: the worker died during the request.
            Seg2RegError: the worker's own error for this request.
        """
        worker = self._free.get_nowait()  # the admission limiter leaves one free per running call
        try:
            try:
                future = worker.submit(_answer_in_worker, data, options, output, filename)
            except BrokenProcessPool:  # it died while idle: nothing of this request has run
                worker = self._replace(worker)
                future = worker.submit(_answer_in_worker, data, options, output, filename)
            try:
                return future.result()
            except BrokenProcessPool as exc:
                worker = self._replace(worker)
                raise WorkerCrashedError("the inference worker stopped during this request") from exc
        finally:
            self._free.put(worker)

    def _replace(self, dead: ProcessPoolExecutor) -> ProcessPoolExecutor:
        logger.error("an inference worker died; starting another")
        dead.shutdown(wait=False)
        fresh = self._spawn()
        self._workers[self._workers.index(dead)] = fresh
        return fresh

    def close(self) -> None:
        """Stop every worker (waits for running requests)."""
        for worker in self._workers:
            worker.shutdown(wait=True, cancel_futures=True)
