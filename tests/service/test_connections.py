"""Issue 35, item 4: a header-read timeout and a cap on open connections, as settings, under
``seg2reg serve``'s real uvicorn (``service/rest/connections.py``), driven by raw sockets."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

HEADER_TIMEOUT_S = 1.0
MAX_CONNECTIONS = 4
SLACK_S = 0.75
"""How late past the setting the server may close (event-loop timer and scheduling on 2 busy cores)."""


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def server(oracle_model_path: Path) -> Iterator[tuple[str, int]]:
    port = _free_port()
    env = {
        **{key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")},
        "SEG2REG_INFERENCE": "threads",
        "SEG2REG_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
        "SEG2REG_MAX_CONNECTIONS": str(MAX_CONNECTIONS),
        "SEG2REG_KEEP_ALIVE_S": "30",
    }
    command = [
        sys.executable,
        "-c",
        "from seg2reg.cli.main import main; main()",
        "serve",
        "--model",
        str(oracle_model_path),
    ]
    process = subprocess.Popen(
        [*command, "--port", str(port), "--threads", "1", "--log-level", "warning"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            assert process.poll() is None, process.stderr.read().decode() if process.stderr else ""
            try:
                httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2.0)
                break
            except httpx.TransportError:
                assert time.monotonic() < deadline, "the server did not start"
                time.sleep(0.2)
        time.sleep(0.3)  # the probe's connection closed
        yield "127.0.0.1", port
    finally:
        process.terminate()
        process.wait(timeout=30)


def _answer_and_close(sock: socket.socket, limit_s: float) -> tuple[bytes, float]:
    """Everything the server sends until it closes, and the seconds that took (``limit_s`` at most)."""
    start = time.monotonic()
    sock.settimeout(limit_s)
    received = b""
    try:
        while chunk := sock.recv(65536):
            received += chunk
    except (TimeoutError, socket.timeout):
        return received, limit_s
    except ConnectionResetError:
        pass
    return received, time.monotonic() - start


def _error_code(answer: bytes) -> tuple[int, str]:
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split()[1]), json.loads(body)["error"]["code"]


@pytest.mark.parametrize("sent", [b"", b"GET /hea", b"POST /layout HTTP/1.1\r\nHost: x\r\nContent-Ty"])
def test_a_request_whose_headers_never_finish_is_closed_within_the_setting(
    server: tuple[str, int], sent: bytes
) -> None:
    with socket.create_connection(server) as sock:
        sock.sendall(sent)
        answer, took = _answer_and_close(sock, HEADER_TIMEOUT_S + 5)
    assert HEADER_TIMEOUT_S - 0.05 <= took <= HEADER_TIMEOUT_S + SLACK_S, took
    assert _error_code(answer) == (408, "request_timeout")


def test_headers_sent_slowly_but_in_time_are_answered(server: tuple[str, int]) -> None:
    with socket.create_connection(server) as sock:
        for part in (b"GET /hea", b"lthz HTTP/1.1\r\n", b"Host: x\r\nConnection: close\r\n\r\n"):
            sock.sendall(part)
            time.sleep(HEADER_TIMEOUT_S / 4)
        answer, _ = _answer_and_close(sock, 5)
    assert answer.startswith(b"HTTP/1.1 200")


def test_connections_beyond_the_cap_are_refused_at_once(server: tuple[str, int]) -> None:
    held = [socket.create_connection(server) for _ in range(MAX_CONNECTIONS)]
    try:
        time.sleep(0.1)
        with socket.create_connection(server) as extra:
            answer, took = _answer_and_close(extra, 2)
        assert took < 0.5 and _error_code(answer) == (503, "overloaded")
        assert b"retry-after: 1" in answer.lower()
    finally:
        for sock in held:
            sock.close()
    time.sleep(0.2)
    assert httpx.get(f"http://{server[0]}:{server[1]}/healthz", timeout=5).status_code == 200
