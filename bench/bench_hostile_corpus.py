"""Peak RSS of ``seg2reg serve``'s whole process tree under the hostile corpus (issue 35's target).

For each file of ``tests/assets/hostile/`` it sends ``--uploads`` (32) uploads, ``--concurrency``
(8) at a time, each made distinct (``distinct_copy``) so that every one is decoded and inferred,
to a fresh-started ``seg2reg serve`` (bundled model, default settings: inference processes),
samples the summed ``VmRSS`` of the server and its children every 20 ms, and prints a table of
each file's answers and its own peak (the sampler restarts at each file) against the
bound: (the idle tree after warm-up, i.e. model and sessions, + ``SEG2REG_MEMORY_BUDGET_BYTES``)
+ 10 %.

    python bench/bench_hostile_corpus.py [--uploads 32] [--concurrency 8] [--files NAME ...]
"""

from __future__ import annotations

import argparse
import collections
import os
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
from bench_uploads import distinct_copy

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "assets" / "hostile"
BUDGET_BYTES = 256 * 1024 * 1024


def _tree_rss(root_pid: int) -> int:
    """Summed VmRSS (bytes) of ``root_pid`` and its descendants, from /proc."""
    children: dict[int, list[int]] = collections.defaultdict(list)
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            children[int(stat.rsplit(")", 1)[1].split()[1])].append(int(entry))
    total, stack = 0, [root_pid]
    while stack:
        pid = stack.pop()
        stack.extend(children.get(pid, []))
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) * 1024
        except OSError:
            pass
    return total


def _cpuinfo() -> list[str]:
    try:
        return Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return []


def _start(port: int) -> subprocess.Popen[bytes]:
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    command = [sys.executable, "-c", "from seg2reg.cli.main import main; main()", "serve", "--port", str(port)]
    server = subprocess.Popen([*command, "--log-level", "warning"], env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200:
                return server
        except httpx.TransportError:
            pass
        time.sleep(0.3)
    server.kill()
    raise SystemExit("the server did not become ready")


class _PeakSampler:
    """Samples the tree's RSS every 20 ms in a thread; ``restart`` begins a new peak."""

    def __init__(self, root_pid: int) -> None:
        self.root_pid, self.peak, self._stop = root_pid, _tree_rss(root_pid), threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, _tree_rss(self.root_pid))
            time.sleep(0.02)

    def restart(self) -> None:
        self.peak = _tree_rss(self.root_pid)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def _run_corpus(port: int, server_pid: int, args: argparse.Namespace) -> dict[str, dict[str, object]]:
    """Per file: the answers' status and code counts and the tree's peak RSS during its uploads."""
    sampler, results = _PeakSampler(server_pid), {}
    with httpx.Client(timeout=300) as client, ThreadPoolExecutor(args.concurrency) as pool:
        for path in sorted(CORPUS.iterdir()):
            if args.files and path.name not in args.files:
                continue
            data = path.read_bytes()

            def post(number: int, name: str = path.name, data: bytes = data) -> str:
                body = distinct_copy(data, number)
                response = client.post(f"http://127.0.0.1:{port}/layout", files={"image": (name, body)})
                code = response.json().get("error", {}).get("code", "") if response.status_code != 200 else ""
                return f"{response.status_code} {code}".strip()

            sampler.restart()
            started = time.monotonic()
            answers = dict(collections.Counter(pool.map(post, range(args.uploads))))
            results[path.name] = {"answers": answers, "peak": sampler.peak, "seconds": time.monotonic() - started}
    sampler.stop()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uploads", type=int, default=32)
    parser.add_argument("--concurrency", type=int, default=8)
    parser.add_argument("--files", nargs="+", default=None, help="names in the corpus (default: every file)")
    args = parser.parse_args()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = _start(port)
    try:
        time.sleep(1.0)
        idle = _tree_rss(server.pid)
        results = _run_corpus(port, server.pid, args)
    finally:
        server.terminate()
        server.wait(timeout=60)
    mib, bound = 2**20, (idle + BUDGET_BYTES) * 1.1
    cpu = next((line.split(":", 1)[1].strip() for line in _cpuinfo() if line.startswith("model name")), "unknown")
    print(f"CPU: {cpu}, {os.cpu_count()} logical CPUs (shared with other jobs)")
    print(f"idle tree {idle / mib:.0f} MiB; bound (idle + {BUDGET_BYTES // mib} MiB) + 10 % = {bound / mib:.0f} MiB")
    print("| file | answers | peak RSS MiB | bound MiB | verdict | seconds |\n|---|---|---:|---:|---|---:|")
    for name, found in results.items():
        answers = ", ".join(f"{count}× {answer}" for answer, count in sorted(found["answers"].items()))
        verdict = "within" if found["peak"] <= bound else "OVER"
        peak = found["peak"] / mib
        print(f"| {name} | {answers} | {peak:.0f} | {bound / mib:.0f} | {verdict} | {found['seconds']:.1f} |")
    worst = max(found["peak"] for found in results.values())
    print(f"peak over all files {worst / mib:.0f} MiB: {'within' if worst <= bound else 'OVER'} the bound")


if __name__ == "__main__":
    main()
