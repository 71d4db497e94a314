"""``--engine local``: worker processes on this machine, one model each, no Ray.

Each worker is a one-process executor started with ``spawn`` (``seg2reg.service.rest.workers`` says
why), which loads the model once, runs one onnxruntime and one OpenCV thread, and computes the
chunks it is handed (``work.process_tasks``). One executor per worker, rather than one pool, so
that a worker's death is pinned on the chunk it was running: that chunk is retried input by
input on a fresh worker, and an input that kills its worker ``max_attempts`` times becomes its
own ``worker_crashed`` error row. The other workers go on. A worker exits when the job's process
is gone (killed with SIGKILL, say).

The pool size defaults to the CPUs this process may use (``cpus.available_cpus``: the affinity
mask and the container's CPU quota).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Iterator, Optional

import cv2

from seg2reg.service.batch.rows import error_row
from seg2reg.service.batch.work import BatchTask, WorkerSetup, process_tasks
from seg2reg.service.runtime.blas import limit_blas_threads
from seg2reg.service.runtime.cpus import available_cpus
from seg2reg.service.runtime.predictor import LayoutPredictor

WORKER_CRASHED = "worker_crashed"
MAX_ATTEMPTS = 3
"""Runs of an input whose worker died before it is recorded as ``worker_crashed``."""

PARENT_CHECK_S = 1.0

_predictor: Optional[LayoutPredictor] = None


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


def _start_worker(setup: WorkerSetup) -> None:
    """Executor initializer: a watch on the job's process, one thread per library, then the model."""
    global _predictor
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True).start()
    cv2.setNumThreads(setup.threads)
    limit_blas_threads()
    _predictor = setup.load()


def _run_chunk(tasks: list[BatchTask]) -> list[dict[str, Any]]:
    if _predictor is None:
        raise RuntimeError("not in a batch worker: _start_worker has not run in this process")
    return process_tasks(_predictor, tasks)


class LocalEngine:
    """Computes tasks on ``workers`` processes, ``chunk`` inputs at a time each.

    Args:
        setup: how each worker loads its predictor.
        workers: processes (default ``available_cpus()``).
        chunk: inputs handed to a worker at once (the next one is decoded while one computes).
        max_attempts: runs of an input whose worker died before its ``worker_crashed`` row.
    """

    name = "local"

    def __init__(
        self, setup: WorkerSetup, workers: Optional[int] = None, chunk: int = 4, max_attempts: int = MAX_ATTEMPTS
    ) -> None:
        self.setup = setup
        self.workers = workers or available_cpus()
        self.chunk = max(1, chunk)
        self.max_attempts = max(1, max_attempts)
        self._context = multiprocessing.get_context("spawn")

    def _spawn(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(1, mp_context=self._context, initializer=_start_worker, initargs=(self.setup,))

    def run(self, tasks: list[BatchTask]) -> Iterator[dict[str, Any]]:
        """Yield one row per task, as they finish (any order)."""
        size = max(1, min(self.chunk, -(-len(tasks) // self.workers)))  # every worker gets some
        queue: deque[tuple[list[BatchTask], int]] = deque(
            (tasks[start : start + size], 0) for start in range(0, len(tasks), size)
        )
        idle = [self._spawn() for _ in range(min(self.workers, len(queue)))]
        running: dict[Future, tuple[ProcessPoolExecutor, list[BatchTask], int]] = {}
        try:
            while queue or running:
                while queue and idle:
                    worker, (chunk, attempts) = idle.pop(), queue.popleft()
                    try:
                        future = worker.submit(_run_chunk, chunk)
                    except BrokenProcessPool:  # it died while idle: nothing of this chunk has run
                        worker.shutdown(wait=False, cancel_futures=True)
                        idle.append(self._spawn())
                        queue.appendleft((chunk, attempts))
                        continue
                    running[future] = (worker, chunk, attempts)
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    worker, chunk, attempts = running.pop(future)
                    try:
                        rows = future.result()
                    except BrokenProcessPool:
                        worker.shutdown(wait=False, cancel_futures=True)
                        idle.append(self._spawn())
                        yield from self._after_crash(chunk, attempts, queue)
                        continue
                    idle.append(worker)
                    yield from rows
        finally:
            for worker in idle + [entry[0] for entry in running.values()]:
                worker.shutdown(wait=False, cancel_futures=True)

    def _after_crash(
        self, chunk: list[BatchTask], attempts: int, queue: deque[tuple[list[BatchTask], int]]
    ) -> Iterator[dict[str, Any]]:
        """Retry a dead worker's chunk input by input (first in the queue); give up on an input alone."""
        if len(chunk) > 1:
            queue.extendleft((([task], attempts + 1) for task in reversed(chunk)))
            return
        if attempts + 1 < self.max_attempts:
            queue.appendleft((chunk, attempts + 1))
            return
        task = chunk[0]
        message = f"{task.context.input}: the worker process died {attempts + 1} times computing this input"
        yield error_row(task.context, WORKER_CRASHED, message)
