"""``--engine ray`` on a local Ray cluster: the local engine's rows, and an actor killed mid-job."""

from __future__ import annotations

import signal
import socket
import time
from pathlib import Path
from typing import Iterator

import pytest

pytest.importorskip("pyarrow")
ray = pytest.importorskip("ray", reason="the ray extra is not installed")
pytest.importorskip("ray.data")

from seg2reg.service.batch import BatchConfig, LocalEngine, WorkerSetup, read_results, run_batch
from seg2reg.service.batch.ray_engine import RayEngine, check_reachable
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.options import LayoutOptions
from tests.service.batch_helpers import (
    FAST,
    assert_each_input_once,
    command_line,
    process_ids,
    run_killing_one,
    stable_rows,
    write_panoramas,
)

pytestmark = pytest.mark.slow
COUNT = 12


@pytest.fixture(scope="module")
def local_cluster() -> Iterator[None]:
    """A Ray cluster on this machine for the module's tests (2 CPUs); the signal handlers ``ray.init``
    installs in this process are put back after it, for the tests that follow."""
    handlers = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    for number, handler in handlers.items():
        signal.signal(number, handler)


def _config(source: Path, out: Path, model: Path) -> BatchConfig:
    return BatchConfig(str(source), out, LayoutOptions(**FAST), WorkerSetup(str(model)), commit_every=2)


def _actor_processes() -> list[int]:
    """Ray Data's map actors on this machine (their process title names the actor class)."""
    return [pid for pid in process_ids() if command_line(pid).startswith(b"ray::MapWorker")]


def test_ray_writes_the_rows_the_local_engine_writes(
    tmp_path: Path, oracle_model_path: Path, local_cluster: None
) -> None:
    write_panoramas(tmp_path / "in", 6)
    (tmp_path / "in" / "broken.png").write_bytes(b"not an image")
    local = _config(tmp_path / "in", tmp_path / "local", oracle_model_path)
    on_ray = _config(tmp_path / "in", tmp_path / "ray", oracle_model_path)
    run_batch(local, LocalEngine(local.setup, workers=2))
    report = run_batch(on_ray, RayEngine(on_ray.setup, workers=2, chunk=2))
    assert (report.computed, report.failed) == (7, 1)
    rows = stable_rows(read_results(tmp_path / "ray"))
    assert len(rows) == 7 and rows == stable_rows(read_results(tmp_path / "local"))
    again = run_batch(on_ray, RayEngine(on_ray.setup, workers=2))
    assert (again.skipped, again.computed) == (7, 0)


def test_an_actor_killed_mid_job_leaves_each_input_once(
    tmp_path: Path, oracle_model_path: Path, local_cluster: None
) -> None:
    write_panoramas(tmp_path / "in", COUNT)
    reference = _config(tmp_path / "in", tmp_path / "reference", oracle_model_path)
    run_batch(reference, LocalEngine(reference.setup, workers=2))
    config = _config(tmp_path / "in", tmp_path / "out", oracle_model_path)
    report, killed = run_killing_one(config, RayEngine(config.setup, workers=2, chunk=2), _actor_processes, 300)
    assert killed, "no actor was killed"
    assert (report.computed, report.failed) == (COUNT, 0)
    # which actors wrote the rows depends on where the kill lands (the survivor may finish them all)
    assert_each_input_once(tmp_path / "out", tmp_path / "reference", COUNT)


def test_an_address_that_answers_nothing_is_refused_within_the_timeout() -> None:
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        open_port = listening.getsockname()[1]
        check_reachable(f"127.0.0.1:{open_port}", timeout_s=1.0)  # a listener: Ray may try it
        check_reachable(f"ray://127.0.0.1:{open_port}", timeout_s=1.0)
    start = time.monotonic()
    with pytest.raises(
        InvalidParameterError, match=f"cannot reach the Ray cluster at 127.0.0.1:{open_port} within 1 s"
    ):
        check_reachable(f"127.0.0.1:{open_port}", timeout_s=1.0)  # closed now: Ray would retry for ever
    assert time.monotonic() - start < 5
    for malformed in ("127.0.0.1", "host:port", ":6379"):
        with pytest.raises(InvalidParameterError, match="give host:port"):
            check_reachable(malformed)
    check_reachable("auto")  # Ray's own: it finds the cluster `ray start` runs here
