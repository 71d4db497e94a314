"""Latency and throughput of ``seg2reg serve`` at concurrency 1, 8 and 64, with a light and an httpx client.

The load generator runs on the same cores as the server, so what it spends is taken from the
server: issue 35 saw the accepted p99 at concurrency 64 go from 2.7× to about 20× the
concurrency-1 p50 with nothing changed but the client. This bench drives the same server with

* ``light``: one keep-alive ``http.client`` connection per thread, the multipart bodies encoded
  before the run;
* ``httpx``: one ``httpx.AsyncClient`` on an asyncio loop, ``concurrency`` tasks, each request
  built with ``files=`` as an application would;

and prints, per client and concurrency, the statuses, the accepted requests' p50 and p99, their
throughput, the p99 over the same client's concurrency-1 p50, and the generator's own CPU time
(``resource.getrusage`` of this process, all its threads) next to the server tree's, both also as
a share of the cores. Every request sends its own bytes (``distinct_uploads``): the service answers
a repeated upload from its result cache without an inference. Clients wait the ``Retry-After`` of
a 503 before their next request (``--greedy``: they retry at once).

    python bench/bench_concurrency.py [--image examples/synthetic_room.jpg] [--clients light httpx]
        [--concurrency 1 8 64] [--requests 20 80 2048] [--inference-workers 2] [--greedy]
"""

from __future__ import annotations

import argparse
import asyncio
import http.client
import os
import resource
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

import httpx
import numpy as np
from bench_service import Server, cpu_description, multipart_body

ROOT = Path(__file__).resolve().parents[1]
HEADER = (
    "| client | c | statuses | accepted p50 ms | p99 ms | accepted req/s | p99 / c1 p50 | client CPU (share) "
    "| server CPU (share) |"
)


def _cpu_self() -> float:
    """User + system CPU seconds of this process (every thread) so far."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def distinct_uploads(image: bytes, count: int) -> list[bytes]:
    """``count`` copies of the JPEG ``image``, each with its own comment segment after the start
    marker: the same pixels, distinct bytes, so that the service's result cache (keyed by the
    upload's SHA-256) answers none of them and every request runs an inference."""
    if image[:2] != b"\xff\xd8":
        raise SystemExit("--image must be a JPEG (its copies are made distinct by a comment segment)")
    copies = []
    for number in range(count):
        text = f"seg2reg bench upload {number} {time.time_ns()}".encode()
        copies.append(image[:2] + b"\xff\xfe" + (len(text) + 2).to_bytes(2, "big") + text + image[2:])
    return copies


def _record(results: list[tuple[int, float]], wall: float) -> dict:
    statuses: dict[int, int] = {}
    for status, _ in results:
        statuses[status] = statuses.get(status, 0) + 1
    return {"wall": wall, "results": results, "statuses": dict(sorted(statuses.items()))}


def fire_light(url: str, uploads: list[bytes], concurrency: int, polite: bool = True) -> dict:
    """One POST per upload from ``concurrency`` threads, each with one keep-alive ``http.client``
    connection, the multipart bodies encoded before the run: wall time, (status, latency) pairs,
    status counts."""
    bodies = [multipart_body(upload) for upload in uploads]
    host, port = url.removeprefix("http://").split(":")
    results: list[tuple[int, float]] = []
    local = threading.local()

    def one(index: int) -> None:
        if getattr(local, "connection", None) is None:
            local.connection = http.client.HTTPConnection(host, int(port), timeout=120.0)
        body, content_type = bodies[index]
        start, status, retry_after = time.perf_counter(), 0, 0.0
        try:
            local.connection.request("POST", "/layout", body, {"Content-Type": content_type})
            response = local.connection.getresponse()
            response.read()
            status = response.status
            retry_after = float(response.getheader("Retry-After", "0")) if status == 503 else 0.0
            if response.getheader("Connection", "").lower() == "close":
                local.connection.close()
                local.connection = None
        except (OSError, http.client.HTTPException):
            local.connection.close()
            local.connection = None
        results.append((status, time.perf_counter() - start))
        if polite and retry_after:
            time.sleep(retry_after)

    start = time.perf_counter()
    with ThreadPoolExecutor(concurrency) as pool:
        list(pool.map(one, range(len(uploads))))
    return _record(results, time.perf_counter() - start)


def fire_httpx(url: str, uploads: list[bytes], concurrency: int, polite: bool = True) -> dict:
    """One POST per upload from ``concurrency`` tasks sharing one ``httpx.AsyncClient``, each
    request built with ``files=``: the record of ``fire_light``."""

    async def run() -> dict:
        results: list[tuple[int, float]] = []
        tickets = iter(uploads)
        limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
        async with httpx.AsyncClient(base_url=url, timeout=120.0, limits=limits) as client:

            async def worker() -> None:
                for upload in tickets:
                    start, status, retry_after = time.perf_counter(), 0, 0.0
                    try:
                        response = await client.post("/layout", files={"image": ("pano.jpg", upload)})
                        status = response.status_code
                        retry_after = float(response.headers.get("Retry-After", "0")) if status == 503 else 0.0
                    except httpx.HTTPError:
                        pass
                    results.append((status, time.perf_counter() - start))
                    if polite and retry_after:
                        await asyncio.sleep(retry_after)

            start = time.perf_counter()
            await asyncio.gather(*(worker() for _ in range(concurrency)))
            return _record(results, time.perf_counter() - start)

    return asyncio.run(run())


CLIENTS: dict[str, Callable[..., dict]] = {"light": fire_light, "httpx": fire_httpx}


def measure(server: Server, client: str, image: bytes, requests: int, concurrency: int, polite: bool) -> dict:
    """One run: the generator's and the server's CPU seconds around it, and its accepted latencies."""
    uploads = distinct_uploads(image, requests)
    client_before, server_before = _cpu_self(), server.cpu_seconds()
    run = CLIENTS[client](server.url, uploads, concurrency, polite)
    run["client_cpu"] = _cpu_self() - client_before
    run["server_cpu"] = server.cpu_seconds() - server_before
    run["accepted"] = [latency for status, latency in run["results"] if status == 200]
    return run


def _row(client: str, concurrency: int, run: dict, single_p50: float, cores: int) -> str:
    accepted = run["accepted"]
    p50, p99 = (np.percentile(accepted, q) * 1e3 for q in (50, 99)) if accepted else (float("nan"),) * 2
    statuses = ", ".join(f"{count}× {status}" for status, count in run["statuses"].items())
    share = 100.0 / (run["wall"] * cores)
    return (
        f"| {client} | {concurrency} | {statuses} | {p50:.0f} | {p99:.0f} | {len(accepted) / run['wall']:.2f} | "
        f"{p99 / single_p50:.2f} | {run['client_cpu']:.2f} s ({run['client_cpu'] * share:.0f} %) | "
        f"{run['server_cpu']:.1f} s ({run['server_cpu'] * share:.0f} %) |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", type=Path, default=ROOT / "examples" / "synthetic_room.jpg")
    parser.add_argument("--model", type=Path, default=None, help="default: the bundled model")
    parser.add_argument("--clients", nargs="+", choices=sorted(CLIENTS), default=["light", "httpx"])
    parser.add_argument("--concurrency", nargs="+", type=int, default=[1, 8, 64])
    parser.add_argument("--requests", nargs="+", type=int, default=[20, 80, 2048], help="one per concurrency")
    parser.add_argument("--inference-workers", type=int, default=2, help="SEG2REG_MAX_CONCURRENT of the server")
    parser.add_argument("--greedy", action="store_true", help="retry a 503 at once instead of after Retry-After")
    args = parser.parse_args()
    if len(args.requests) != len(args.concurrency) or 1 not in args.concurrency:
        parser.error("--requests needs one count per --concurrency, and --concurrency must include 1")
    image, cores = args.image.read_bytes(), os.cpu_count() or 1
    print(f"CPU: {cpu_description()}; load average {os.getloadavg()[0]:.2f}")
    print(
        f"server: seg2reg serve, 1 uvicorn process, SEG2REG_MAX_CONCURRENT={args.inference_workers} inference "
        f"workers; the load generator is this one process on the same {cores} cores (shared with other jobs)"
    )
    server = Server(args.model, {"SEG2REG_MAX_CONCURRENT": str(args.inference_workers)})
    server._sampling = False  # its memory sampler would spend the generator's CPU
    try:
        fire_light(server.url, distinct_uploads(image, 8), 2)  # warm-up: every inference worker has run
        print(HEADER)
        print("|---|---:|---|---:|---:|---:|---:|---|---|")
        for client in args.clients:
            runs = {
                c: measure(server, client, image, n, c, not args.greedy)
                for c, n in zip(args.concurrency, args.requests)
            }
            single_p50 = float(np.percentile(runs[1]["accepted"], 50) * 1e3)
            for concurrency, run in runs.items():
                print(_row(client, concurrency, run, single_p50, cores), flush=True)
    finally:
        server.close()


if __name__ == "__main__":
    main()
