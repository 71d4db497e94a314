"""Peak RSS of ``seg2reg serve``'s whole process tree under the hostile corpus (issue 35's target).

For each file of ``tests/assets/hostile/`` it sends ``--uploads`` (32) uploads, ``--concurrency``
(8) at a time, to a fresh-started ``seg2reg serve`` (bundled model, default settings: inference
processes), samples the summed ``VmRSS`` of the server and its children every 20 ms, and prints
the answers and the peak against the bound: (the idle tree after warm-up, i.e. model and sessions,
+ ``SEG2REG_MEMORY_BUDGET_BYTES``) + 10 %.

    python bench/bench_hostile_corpus.py [--uploads 32] [--concurrency 8]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uploads", type=int, default=32)
    parser.add_argument("--concurrency", type=int, default=8)
    args = parser.parse_args()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = _start(port)
    try:
        time.sleep(1.0)
        idle = _tree_rss(server.pid)
        peak, stop = [idle], threading.Event()

        def sample() -> None:
            while not stop.is_set():
                peak[0] = max(peak[0], _tree_rss(server.pid))
                time.sleep(0.02)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        results = {}
        with httpx.Client(timeout=120) as client, ThreadPoolExecutor(args.concurrency) as pool:
            for path in sorted(CORPUS.iterdir()):
                data = path.read_bytes()

                def post(_: int, name: str = path.name, body: bytes = data) -> str:
                    response = client.post(f"http://127.0.0.1:{port}/layout", files={"image": (name, body)})
                    code = response.json().get("error", {}).get("code", "") if response.status_code != 200 else ""
                    return f"{response.status_code} {code}".strip()

                answers = dict(collections.Counter(pool.map(post, range(args.uploads))))
                results[path.name] = {**answers, "peak_so_far_mib": round(peak[0] / 2**20)}
        stop.set()
        sampler.join()
    finally:
        server.terminate()
        server.wait(timeout=60)
    bound = (idle + BUDGET_BYTES) * 1.1
    print(json.dumps(results, indent=1))
    mib = 1024 * 1024
    print(
        f"idle tree {idle / mib:.0f} MiB, peak {peak[0] / mib:.0f} MiB, "
        f"bound (idle + {BUDGET_BYTES // mib} MiB budget) + 10 % = {bound / mib:.0f} MiB: "
        f"{'within' if peak[0] <= bound else 'OVER'}"
    )


if __name__ == "__main__":
    main()
