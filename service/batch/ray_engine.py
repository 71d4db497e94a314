"""``--engine ray``: Ray Data's ``map_batches`` over an actor pool, one model per actor.

The tasks become a Ray dataset (one pickled ``BatchTask`` a row); ``map_batches`` hands ``chunk``
of them at a time to a pool of ``workers`` actors (``_BatchActor``: one CPU each, the model loaded
once in its constructor), which run the same ``work.process_tasks`` as the local engine and return
each row as JSON. The driver streams the rows back (``iter_rows``) and commits them as the local
engine's are, so both engines write the same table.

Ray runs an embedded local cluster by default (``ray.init`` with this machine's CPUs); with
``address`` it joins an existing one (``"auto"``: the cluster ``ray start`` runs here;
``"ray://head:10001"``: Ray Client to a remote head, e.g. KubeRay's head service). On a cluster
the workers need seg2reg installed (or a ``runtime_env``) and must see the inputs and, for
``--write``, OUT at the same paths (a shared filesystem, or inputs as fsspec URIs).

An actor that dies (killed, out of memory) is restarted by Ray and the batch it was computing is
retried (Ray Data's defaults for an actor pool: restarts and task retries without limit), so every
input still gets exactly one row. A bad image is an error row like any other; only an input that
kills the process computing it every time (a native crash) would be retried for ever here: the
local engine isolates such an input and gives it a ``worker_crashed`` row.
"""

from __future__ import annotations

import json
import logging
import pickle
import socket
from typing import Any, Iterator, Optional

import numpy as np

from seg2reg.service.batch.work import BatchTask, WorkerSetup, process_tasks
from seg2reg.service.core.errors import InvalidParameterError, MissingDependencyError

RAY_HINT = "pip install 'seg2reg[ray]'"
RAY_CLIENT_HINT = "pip install 'ray[client]' (a ray:// address is Ray Client's; `ray start` addresses need no more)"
CONNECT_TIMEOUT_S = 5.0
"""How long ``--address`` may take to accept a connection before the job says it cannot reach it."""


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """``InvalidParameterError`` when ``address`` (``host:port`` or ``ray://host:port``) takes no TCP
    connection within ``timeout_s``: Ray itself retries for ever. ``auto`` and ``local`` are Ray's own."""
    if address in ("auto", "local"):
        return
    target = address.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise InvalidParameterError(f"--address {address}: give host:port, ray://host:port or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InvalidParameterError(
            f"cannot reach the Ray cluster at {address} within {timeout_s:g} s: {reason}"
        ) from exc


def _import_ray() -> Any:
    try:
        import ray
        import ray.data  # noqa: F401 - Ray Data is the ray[data] extra
    except ModuleNotFoundError as exc:
        raise MissingDependencyError(f"--engine ray needs Ray Data (missing module {exc.name!r}): {RAY_HINT}") from exc
    return ray


class _BatchActor:
    """One actor of the pool: loads the model once, computes batches of pickled tasks."""

    def __init__(self, setup: WorkerSetup) -> None:
        import cv2

        from seg2reg.service.runtime.blas import limit_blas_threads

        cv2.setNumThreads(setup.threads)
        limit_blas_threads()
        self.predictor = setup.load()

    def __call__(self, batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        tasks = [pickle.loads(bytes(blob)) for blob in batch["task"]]
        rows = process_tasks(self.predictor, tasks)
        return {"row": np.array([json.dumps(row) for row in rows], dtype=object)}


class RayEngine:
    """Computes tasks on Ray Data.

    Args:
        setup: how each actor loads its predictor.
        workers: actors (default: the cluster's CPUs, at most one per task).
        chunk: tasks per batch handed to an actor.
        address: the cluster to join; None starts a local one.
    """

    name = "ray"

    def __init__(
        self, setup: WorkerSetup, workers: Optional[int] = None, chunk: int = 4, address: Optional[str] = None
    ) -> None:
        self.ray = _import_ray()
        self.setup = setup
        self.workers = workers
        self.chunk = max(1, chunk)
        self.address = address

    def _start(self) -> None:
        if self.ray.is_initialized():
            return
        logging.getLogger("ray.data").setLevel(logging.WARNING)
        settings: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        settings["logging_level"] = logging.WARNING
        if self.address is None and self.workers is not None:
            settings["num_cpus"] = self.workers
        if self.address is not None:
            check_reachable(self.address)
        try:
            self.ray.init(address=self.address, **settings)
        except ValueError as exc:  # Ray Client (ray://) without its package says so in a ValueError
            if "ray[client]" not in str(exc):
                raise
            raise MissingDependencyError(f"--address {self.address} needs Ray Client: {RAY_CLIENT_HINT}") from exc
        except ConnectionError as exc:  # "auto" with no cluster started here
            raise InvalidParameterError(f"cannot join the Ray cluster at {self.address}: {exc}") from exc

    def _pool_size(self, count: int) -> int:
        cpus = int(self.ray.cluster_resources().get("CPU", 1))
        return max(1, min(self.workers or cpus, -(-count // self.chunk)))

    def run(self, tasks: list[BatchTask]) -> Iterator[dict[str, Any]]:
        """Yield one row per task, as Ray returns them."""
        if not tasks:
            return
        self._start()
        context = self.ray.data.DataContext.get_current()
        context.enable_progress_bars = False
        context.preserve_order = False
        blocks = -(-len(tasks) // self.chunk)
        dataset = self.ray.data.from_items([{"task": pickle.dumps(task)} for task in tasks], override_num_blocks=blocks)
        computed = dataset.map_batches(
            _BatchActor,
            fn_constructor_args=(self.setup,),
            batch_size=self.chunk,
            batch_format="numpy",
            compute=self.ray.data.ActorPoolStrategy(size=self._pool_size(len(tasks))),
            num_cpus=1,
        )
        for record in computed.iter_rows():
            yield json.loads(record["row"])
