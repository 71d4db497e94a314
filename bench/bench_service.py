"""Load and fault benchmark of the REST service: a real ``seg2reg serve`` on 127.0.0.1, driven by cheap
keep-alive ``http.client`` clients on the same cores as the server.

Every upload is distinct (``bench_uploads.distinct_copy``: a JPEG comment segment or a PNG
``tEXt`` chunk, the same pixels), since the service answers bytes it has seen from its result
cache; only the ``cached`` scenario sends the same bytes, and says so.

Scenarios (each bounded in requests and time; only the loopback address is contacted):

* ``baseline``: CPU-seconds of one in-process ``LayoutPredictor.predict`` of the image with one
  onnxruntime thread, hence the throughput ceiling ``cores ÷ CPU-seconds``;
* ``load``: ``--requests`` requests at concurrency ``--concurrency`` (default 8): throughput, its
  ratio to the ceiling, p50/p99 latency, status counts, peak server memory (the proportional set
  sizes of the server's process and its inference workers, summed; their CPU time too);
* ``overload``: the same at concurrency 64: how many were refused (503 with ``Retry-After``) and
  how fast, and the p99 of the accepted ones against the concurrency-1 p50. Twice: with clients
  that wait the ``Retry-After`` they were given before their next request, as HTTP clients
  should, and with greedy ones that retry at once (on 2 cores their own loop then competes with
  the server for the CPU);
* ``cached``: ``--requests`` identical uploads at concurrency 8 after one that fills the result
  cache: what a hit costs (every one answered without an inference);
* ``bomb``: 16 PNGs of 8192×4096 pixels (about 100 KB each) at concurrency 8: peak server memory
  against the memory budget;
* ``soak``: ``--soak`` requests at concurrency 8 from clients that wait a refusal's ``Retry-After``,
  once the bomb's refusals no longer keep the queue short: memory after warm-up and at the end.

    python bench/bench_service.py [--image examples/synthetic_room.jpg] [--model M.onnx] [--rounds 5]
        [--requests 200] [--soak 0] [--scenarios baseline load overload cached bomb soak]
        [--inference processes threads]

Prints the CPU model and flags, the thread settings and one line per scenario.
"""

from __future__ import annotations

import argparse
import http.client
import itertools
import os
import resource
import socket
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import httpx
import numpy as np
from bench_uploads import distinct_copy

from seg2reg.service.rest.settings import ServiceSettings

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"
_UPLOAD_NUMBERS = itertools.count()
"""Numbers of the distinct uploads, unique across every scenario of a run."""
OVERLOAD_WINDOW_S = ServiceSettings.model_fields["overload_window_s"].default
"""How long the server's queue stays short after a refusal (its default ``SEG2REG_OVERLOAD_WINDOW_S``)."""


def cpu_description() -> str:
    """The CPU model and its SIMD flags (AVX2, AVX-512, VNNI, AMX), from /proc/cpuinfo."""
    model, flags = "unknown CPU", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model == "unknown CPU":
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    shown = sorted(f for f in flags if f.startswith(("avx", "amx")) or "vnni" in f)
    return f"{model}, {os.cpu_count()} cores, flags {' '.join(shown) or 'none listed'}"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind((HOST, 0))
        return int(probe.getsockname()[1])


def _process_tree(pid: int) -> list[int]:
    """``pid`` and its descendants (the server and its inference workers), from /proc."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    tree = [pid]
    for member in tree:
        tree += [child for child, parent in parents.items() if parent == member]
    return tree


def _rss_mib(pids: list[int]) -> float:
    """Resident memory of the processes ``pids``, MiB: their proportional set sizes (Pss: a page
    shared by k of them, a library's code say, counts 1/k in each), so the sum is the memory the
    tree holds; for one process it is its RSS less the pages other processes share."""
    total = 0.0
    for member in pids:
        try:
            lines = Path(f"/proc/{member}/smaps_rollup").read_text().splitlines()
        except OSError:
            continue
        total += sum(int(line.split()[1]) / 1024 for line in lines if line.startswith("Pss:"))
    return total


class Server:
    """``seg2reg serve`` in a subprocess; ``peak_rss_mib`` is sampled every 50 ms (the process tree
    is read from /proc once a second: scanning it every sample would take CPU from the server)."""

    def __init__(self, model: Path | None, env: dict[str, str]) -> None:
        self.port = _free_port()
        self.url = f"http://{HOST}:{self.port}"
        command = [
            sys.executable,
            "-m",
            "seg2reg.cli",
            "serve",
            "--host",
            HOST,
            "--port",
            str(self.port),
            "--log-level",
            "warning",
        ] + (["--model", str(model)] if model else [])
        clean = {k: v for k, v in os.environ.items() if not k.startswith("SEG2REG_")}
        self.process = subprocess.Popen(
            command, env={**clean, **env}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        self.peak_rss_mib = 0.0
        self._sampling = True
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        else:
            self.close()
            raise RuntimeError("the server did not become ready within 90 s")
        threading.Thread(target=self._sample, daemon=True).start()

    def _sample(self) -> None:
        for sample in itertools.count():
            if not self._sampling or self.process.poll() is not None:
                return
            if sample % 20 == 0:
                tree = _process_tree(self.process.pid)
            self.peak_rss_mib = max(self.peak_rss_mib, _rss_mib(tree))
            time.sleep(0.05)

    def cpu_seconds(self) -> float:
        """User + system CPU time the server and its workers have used so far, seconds."""
        ticks = 0
        for member in _process_tree(self.process.pid):
            try:
                fields = Path(f"/proc/{member}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            ticks += int(fields[11]) + int(fields[12])
        return ticks / os.sysconf("SC_CLK_TCK")

    def rss_mib(self) -> float:
        return _rss_mib(_process_tree(self.process.pid))

    def close(self) -> None:
        self._sampling = False
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()


def multipart_body(image: bytes, boundary: str = "seg2reg-bench-boundary") -> tuple[bytes, str]:
    """The ``POST /layout`` body of ``image`` and its content type, encoded once for all requests."""
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="image"; filename="pano"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    return head + image + f"\r\n--{boundary}--\r\n".encode(), f"multipart/form-data; boundary={boundary}"


def fire(
    url: str,
    image: bytes,
    requests: int,
    concurrency: int,
    timeout_s: float = 120.0,
    polite: bool = False,
    distinct: bool = True,
) -> dict:
    """``requests`` POSTs at ``concurrency``: wall time, latencies (s) and statuses. A ``polite``
    client sleeps the ``Retry-After`` of a 503 before its next request. Each upload is a
    ``distinct_copy`` of ``image`` unless not ``distinct`` (then every one is the same bytes).

    The clients are kept cheap, because on a small machine they share the CPU with the server:
    one keep-alive ``http.client`` connection per thread and the bodies encoded before the run."""
    numbers = [next(_UPLOAD_NUMBERS) for _ in range(requests)]
    bodies = [multipart_body(distinct_copy(image, n) if distinct else image)[0] for n in numbers]
    content_type = multipart_body(b"")[1]
    host, port = url.removeprefix("http://").split(":")
    results: list[tuple[int, float]] = []
    lock = threading.Lock()
    local = threading.local()

    def one(index: int) -> None:
        if getattr(local, "connection", None) is None:
            local.connection = http.client.HTTPConnection(host, int(port), timeout=timeout_s)
        start = time.perf_counter()
        retry_after = 0.0
        try:
            local.connection.request("POST", "/layout", bodies[index], {"Content-Type": content_type})
            response = local.connection.getresponse()
            response.read()
            status = response.status
            if status == 503:
                retry_after = float(response.getheader("Retry-After", "0"))
            if response.getheader("Connection", "").lower() == "close":
                local.connection.close()
                local.connection = None
        except (OSError, http.client.HTTPException):
            status = 0
            local.connection.close()
            local.connection = None
        with lock:
            results.append((status, time.perf_counter() - start))
        if polite:
            time.sleep(retry_after)

    start = time.perf_counter()
    with ThreadPoolExecutor(concurrency) as pool:
        list(pool.map(one, range(requests)))
    wall = time.perf_counter() - start
    statuses: dict[int, int] = {}
    for status, _ in results:
        statuses[status] = statuses.get(status, 0) + 1
    return {"wall": wall, "results": results, "statuses": dict(sorted(statuses.items()))}


def _percentiles(latencies: list[float]) -> str:
    if not latencies:
        return "no latencies"
    p50, p99 = np.percentile(latencies, 50) * 1e3, np.percentile(latencies, 99) * 1e3
    return f"p50 {p50:.0f} ms, p99 {p99:.0f} ms (p99/p50 {p99 / p50:.2f})"


def overload(url: str, image: bytes, requests: int) -> None:
    """Print the overload scenario for polite and greedy clients at concurrency 64."""
    single = fire(url, image, 20, 1)
    p50_single = np.percentile([t for s, t in single["results"] if s == 200], 50)
    for polite in (True, False):
        run = fire(url, image, requests, 64, polite=polite)
        accepted = [t for s, t in run["results"] if s == 200]
        refused = [t for s, t in run["results"] if s == 503]
        refused_ms = f"{np.median(refused) * 1e3:.0f}" if refused else "-"
        p99_ratio = np.percentile(accepted, 99) / p50_single if accepted else float("nan")
        print(
            f"overload, concurrency 64, {requests} requests, {'polite' if polite else 'greedy'} clients: "
            f"statuses {run['statuses']}; refused in {refused_ms} ms (median); accepted {_percentiles(accepted)}, "
            f"p99 = {p99_ratio:.1f} × the concurrency-1 p50 ({p50_single * 1e3:.0f} ms)"
        )


class Baseline:
    """One in-process ``LayoutPredictor`` with one onnxruntime thread, and OpenCV and BLAS on one
    thread as in the server: ``cpu_s()`` is the median CPU-seconds of one prediction of the image."""

    def __init__(self, image: bytes, model: Path | None) -> None:
        from seg2reg.service.runtime.blas import limit_blas_threads
        from seg2reg.service.runtime.predictor import LayoutPredictor

        cv2.setNumThreads(1)
        limit_blas_threads()
        self.image = image
        self.predictor = LayoutPredictor(model, intra_op_threads=1)
        self.predictor.predict(image)

    def cpu_s(self, runs: int) -> float:
        cpu = []
        for _ in range(runs):
            before = resource.getrusage(resource.RUSAGE_SELF)
            self.predictor.predict(self.image)
            after = resource.getrusage(resource.RUSAGE_SELF)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        return statistics.median(cpu)


def load(url: str, image: bytes, requests: int, rounds: int, reference: Baseline | None) -> None:
    """Print the concurrency-8 scenario: ``requests`` requests in ``rounds`` rounds, each after a
    baseline measurement when there is one (the efficiency of a round is its throughput over the
    ceiling ``cores ÷ CPU-seconds`` measured just before it, so that a virtual machine whose speed
    drifts from minute to minute still compares like with like)."""
    cores = os.cpu_count() or 1
    latencies, statuses, efficiencies, served, wall = [], {}, [], 0, 0.0
    for _ in range(rounds):
        ceiling = cores / reference.cpu_s(8) if reference else None
        run = fire(url, image, requests // rounds, 8)
        ok = [t for s, t in run["results"] if s == 200]
        latencies += ok
        served, wall = served + len(ok), wall + run["wall"]
        for status, count in run["statuses"].items():
            statuses[status] = statuses.get(status, 0) + count
        if ceiling:
            efficiencies.append(len(ok) / run["wall"] / ceiling)
    share = ""
    if efficiencies:
        rounds_text = ", ".join(f"{e:.0%}" for e in efficiencies)
        share = f" = {statistics.median(efficiencies):.0%} of the ceiling (median of rounds {rounds_text})"
    print(
        f"load, concurrency 8, {served} requests: {served / wall:.1f} req/s{share}; "
        f"{_percentiles(latencies)}; statuses {dict(sorted(statuses.items()))}"
    )


def cached(url: str, image: bytes, requests: int) -> None:
    """Print the cached scenario: one upload fills the result cache, then ``requests`` of the same
    bytes at concurrency 8 are answered from it."""
    fire(url, image, 1, 1, distinct=False)
    run = fire(url, image, requests, 8, distinct=False)
    ok = [t for s, t in run["results"] if s == 200]
    print(
        f"cached (the same bytes every time: result-cache hits, no inference), concurrency 8, {requests} "
        f"requests: {len(ok) / run['wall']:.1f} req/s; {_percentiles(ok)}; statuses {run['statuses']}"
    )


def bomb_png() -> bytes:
    """An 8192×4096 PNG of smooth noise-free gradients: about 100 KB, 96 MiB decoded."""
    rows = np.linspace(0, 255, 4096, dtype=np.float32)[:, None, None]
    image = np.broadcast_to(rows, (4096, 8192, 3)).astype(np.uint8)
    return cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", type=Path, default=ROOT / "examples" / "synthetic_room.jpg")
    parser.add_argument("--model", type=Path, default=None, help="default: the bundled model")
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the load scenario, each after a baseline")
    parser.add_argument("--soak", type=int, default=0, help="requests of the soak scenario (0: skip it)")
    parser.add_argument("--scenarios", nargs="+", default=["baseline", "load", "overload", "cached", "bomb", "soak"])
    parser.add_argument(
        "--inference", nargs="+", choices=["processes", "threads"], default=["processes"],
        help="SEG2REG_INFERENCE of the server; several: each in turn, against the same baseline",
    )  # fmt: skip
    args = parser.parse_args()
    image = args.image.read_bytes()
    print(f"CPU: {cpu_description()}; load average {os.getloadavg()[0]:.2f}")
    print("server: seg2reg serve with default settings (one inference per core, one onnxruntime thread each)")
    reference = Baseline(image, args.model) if "baseline" in args.scenarios else None
    if reference:
        cpu_s = reference.cpu_s(15)
        print(
            f"baseline: {cpu_s * 1e3:.0f} ms CPU per in-process prediction (1 thread): "
            f"ceiling {(os.cpu_count() or 1) / cpu_s:.1f} req/s"
        )
    for inference in args.inference:
        print(f"server: SEG2REG_INFERENCE={inference}")
        _scenarios(args, image, reference, Server(args.model, {"SEG2REG_INFERENCE": inference}))


def _scenarios(args: argparse.Namespace, image: bytes, reference: Baseline | None, server: Server) -> None:
    """Every scenario of ``args.scenarios`` but the baseline, against ``server`` (closed at the end)."""
    try:
        if "load" in args.scenarios:
            single = fire(server.url, image, 20, 1)
            print(f"concurrency 1: {_percentiles([t for s, t in single['results'] if s == 200])}")
            cpu_before = server.cpu_seconds()
            load(server.url, image, args.requests, args.rounds, reference)
            print(
                f"  server CPU {(server.cpu_seconds() - cpu_before) / args.requests * 1e3:.0f} ms per request; "
                f"peak memory (Pss) {server.peak_rss_mib:.0f} MiB"
            )
        if "overload" in args.scenarios:
            overload(server.url, image, max(args.requests, 256))
        if "cached" in args.scenarios:
            cached(server.url, image, args.requests)
        if "bomb" in args.scenarios:
            before = server.rss_mib()
            run = fire(server.url, bomb_png(), 16, 8)
            print(
                f"bomb, 16 × 8192×4096 PNG at concurrency 8: statuses {run['statuses']}; memory (Pss) {before:.0f} MiB "
                f"before, peak {server.peak_rss_mib:.0f} MiB (memory budget 256 MiB)"
            )
        if "soak" in args.scenarios and args.soak:
            time.sleep(OVERLOAD_WINDOW_S + 1)  # the bomb's refusals keep the queue short this long
            fire(server.url, image, 200, 8, polite=True)
            warm = server.rss_mib()
            run = fire(server.url, image, args.soak, 8, polite=True)
            print(
                f"soak, {args.soak} requests at concurrency 8: statuses {run['statuses']}; memory (Pss) after warm-up "
                f"{warm:.0f} MiB, at the end {server.rss_mib():.0f} MiB (growth {server.rss_mib() - warm:+.0f} MiB)"
            )
    finally:
        server.close()


if __name__ == "__main__":
    main()
