"""The inference worker processes (``seg2reg.service.rest.workers``): the same answers as the predictor
in the parent, errors as their own classes, killed workers replaced, and the app routed to them."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from seg2reg.service.core.errors import InvalidImageError, WorkerCrashedError
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.health import ModelHealth
from seg2reg.service.rest.negotiation import OUTPUT_FORMATS
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.rest.workers import PARENT_CHECK_S, WorkerConfig, WorkerPool
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.service.oracle_model import encode_image, random_panorama

JSON, PLAN = OUTPUT_FORMATS["json"], OUTPUT_FORMATS["plan"]


def _children() -> set[int]:
    """Process ids whose parent is this process, but for multiprocessing's resource tracker."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            command = (entry / "cmdline").read_bytes()
        except (OSError, IndexError):
            continue
        if ppid == os.getpid() and b"resource_tracker" not in command:
            found.add(int(entry.name))
    return found


@pytest.fixture(scope="module")
def pool(oracle_model_path: Path) -> Iterator[WorkerPool]:
    config = WorkerConfig(
        oracle_model_path, intra_op_threads=1, aspect_tolerance=0.02, max_pixels=10**7, max_bytes=10**7
    )
    workers = WorkerPool(config, size=1)
    health = ModelHealth(ready_after_failures=1)
    health.warmed_up()
    workers.warm_up(health)
    assert health.ready
    yield workers
    workers.close()


def test_a_layout_pickles_with_its_timings_read_only(oracle_model_path: Path, panorama_png: bytes) -> None:
    layout = LayoutPredictor(oracle_model_path, intra_op_threads=1).predict(panorama_png)
    copy = pickle.loads(pickle.dumps(layout))
    np.testing.assert_array_equal(copy.floor_polygon, layout.floor_polygon)
    assert copy.layout_height == layout.layout_height and dict(copy.timings_ms) == dict(layout.timings_ms)
    assert not copy.floor_polygon.flags.writeable
    with pytest.raises(TypeError):
        copy.timings_ms["total"] = 0.0  # type: ignore[index]


def test_a_worker_answers_as_the_predictor_here(pool: WorkerPool, oracle_model_path: Path, panorama_png: bytes) -> None:
    options = LayoutOptions(camera_height_m=1.4)
    here = LayoutPredictor(oracle_model_path, intra_op_threads=1).predict(panorama_png, options)
    layout, body = pool.answer(panorama_png, options, JSON)
    assert body is None
    np.testing.assert_allclose(layout.floor_polygon, here.floor_polygon, atol=1e-9)
    assert layout.layout_height == pytest.approx(here.layout_height, abs=1e-9)
    layout, body = pool.answer(panorama_png, options, PLAN)
    assert body is not None and b"<svg" in body[:400]


def test_a_workers_error_comes_back_as_its_own_class(pool: WorkerPool) -> None:
    with pytest.raises(InvalidImageError, match="unsupported image format"):
        pool.answer(b"not an image", LayoutOptions(), JSON)


def test_a_worker_killed_during_a_request_fails_it_and_is_replaced(pool: WorkerPool) -> None:
    large = encode_image(random_panorama(512))  # 100 ms or more in the worker: the kill lands inside
    pool.answer(large, LayoutOptions(), JSON)  # the worker is up
    (worker,) = _children()
    killer = threading.Timer(0.02, os.kill, (worker, signal.SIGKILL))
    killer.start()
    with pytest.raises(WorkerCrashedError):
        pool.answer(large, LayoutOptions(), JSON)
    killer.join()
    layout, _ = pool.answer(large, LayoutOptions(), JSON)
    assert layout.n_vertices >= 3 and len(_children() - {worker}) == 1


def test_the_app_runs_requests_in_its_workers(oracle_model_path: Path, panorama_png: bytes) -> None:
    settings = ServiceSettings(
        model_path=oracle_model_path, intra_op_threads=1, max_concurrent=2, inference="processes"
    )
    before = _children()
    with TestClient(create_app(settings)) as client:
        assert client.get("/readyz").status_code == 200
        workers = _children() - before
        assert len(workers) == 2
        response = client.post("/layout", files={"image": ("p.png", panorama_png, "image/png")})
        assert response.status_code == 200, response.text
        for pid in workers:  # while idle: the next requests run on their successors
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.2)
        for seed in (1, 2):  # other images: a kept result of the first would run no worker
            other = encode_image(random_panorama(64, seed))
            again = client.post("/layout", files={"image": ("p.png", other, "image/png")})
            assert again.status_code == 200 and again.json()["area_m2"] == response.json()["area_m2"]
        assert len(_children() - before - workers) == 2
    assert not (_children() - before), "the workers outlive the app"


_ORPHAN_SCRIPT = """
import sys
from pathlib import Path
from seg2reg.service.rest.workers import PARENT_CHECK_S, WorkerConfig, WorkerPool
from seg2reg.service.rest.health import ModelHealth
if __name__ == "__main__":
    config = WorkerConfig(Path(sys.argv[1]), 1, 0.02, 10**7, 10**7)
    pool = WorkerPool(config, size=1)
    pool.warm_up(ModelHealth(1))
    print(*pool._workers[0]._processes, flush=True)
    import os; os._exit(0)  # as if killed: the pool is never closed
"""


def test_workers_exit_when_their_parent_dies_without_closing_them(oracle_model_path: Path, tmp_path: Path) -> None:
    script = tmp_path / "orphan.py"
    script.write_text(_ORPHAN_SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(oracle_model_path)], capture_output=True, timeout=120)
    worker = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10 * PARENT_CHECK_S
    while Path(f"/proc/{worker}").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not Path(f"/proc/{worker}").exists(), "an orphaned worker kept running"
