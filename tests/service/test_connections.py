"""Issue 35, item 4: a header-read timeout and a cap on open connections, as settings, under
``seg2reg serve``'s real uvicorn (``service/rest/connections.py``), driven by raw sockets; the
body of a request refused from its headers drained within bounds; idle keep-alive; SIGTERM."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from seg2reg.service.rest.settings import ServiceSettings

HEADER_TIMEOUT_S = 1.0
MAX_CONNECTIONS = 4
SLACK_S = 0.75
"""How late past the setting the server may close (event-loop timer and scheduling on 2 busy cores)."""
API_KEY = "k3y"
BODY_TIMEOUT_S = 2.0
MAX_UPLOAD_BYTES = 1_000_000
MAX_BODY_BYTES = ServiceSettings(max_upload_bytes=MAX_UPLOAD_BYTES).max_body_bytes
UNAUTHORIZED_UPLOAD = (
    b"POST /layout HTTP/1.1\r\nHost: x\r\nX-API-Key: wrong\r\nContent-Type: multipart/form-data; boundary=b\r\n"
)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _start_server(model: Path, settings: dict[str, str]) -> tuple[subprocess.Popen, int]:
    """``seg2reg serve`` of ``model`` on a free port, inference on threads, with ``settings`` (``SEG2REG_*``)."""
    port = _free_port()
    env = {
        **{key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")},
        "SEG2REG_INFERENCE": "threads",
        **settings,
    }
    command = [sys.executable, "-c", "from seg2reg.cli.main import main; main()", "serve", "--model", str(model)]
    process = subprocess.Popen(
        [*command, "--port", str(port), "--threads", "1", "--log-level", "warning"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    return process, port


@pytest.fixture(scope="module")
def server(oracle_model_path: Path) -> Iterator[tuple[str, int]]:
    settings = {
        "SEG2REG_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
        "SEG2REG_MAX_CONNECTIONS": str(MAX_CONNECTIONS),
        "SEG2REG_KEEP_ALIVE_S": "30",
        "SEG2REG_API_KEY": API_KEY,
        "SEG2REG_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
        "SEG2REG_MAX_UPLOAD_BYTES": str(MAX_UPLOAD_BYTES),
    }
    process, port = _start_server(oracle_model_path, settings)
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


def _one_answer(sock: socket.socket, limit_s: float) -> bytes:
    """One whole response (headers and a ``content-length`` body) from a kept-alive connection."""
    sock.settimeout(limit_s)
    received = b""
    while b"\r\n\r\n" not in received:
        received += sock.recv(65536)
    head, _, body = received.partition(b"\r\n\r\n")
    lengths = [line.split(b":")[1] for line in head.split(b"\r\n") if line.lower().startswith(b"content-length")]
    length = int(lengths[0])
    while len(body) < length:
        body += sock.recv(65536)
    return head + b"\r\n\r\n" + body


def test_an_idle_kept_alive_connection_is_not_cut_off_by_the_header_timeout(server: tuple[str, int]) -> None:
    """Between requests the connection is keep-alive's (30 s here), not the 1 s header timeout's:
    an unsolicited 408 there is read by a pooled client as the answer to its next request."""
    request = b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
    with socket.create_connection(server) as sock:
        sock.sendall(request)
        assert _one_answer(sock, 5).startswith(b"HTTP/1.1 200")
        sock.settimeout(HEADER_TIMEOUT_S + SLACK_S + 0.5)
        with pytest.raises((TimeoutError, socket.timeout)):
            sock.recv(65536)  # nothing comes while the connection is idle
        sock.sendall(request)
        assert _one_answer(sock, 5).startswith(b"HTTP/1.1 200")


def test_a_body_streamed_on_after_its_refusal_is_cut_off_at_the_largest_body(server: tuple[str, int]) -> None:
    """A 401 from the headers, then an endless body: the server drains at most the largest body it
    accepts and closes, with one answer. It used to read whatever came (17–25 GB in 10 s, 7.6
    CPU-seconds) and then write a second answer, a 408, from the header timer."""
    sent = [0]

    def stream(sock: socket.socket) -> None:
        chunk = b"z" * 65536
        try:
            while sent[0] < 100 * MAX_BODY_BYTES:
                sock.sendall(chunk)
                sent[0] += len(chunk)
        except OSError:
            pass

    with socket.create_connection(server) as sock:
        sock.sendall(UNAUTHORIZED_UPLOAD + b"Content-Length: 50000000000\r\n\r\n")
        writer = threading.Thread(target=stream, args=(sock,))
        writer.start()
        answer, took = _answer_and_close(sock, BODY_TIMEOUT_S + 5)
        writer.join(timeout=10)
    assert took < BODY_TIMEOUT_S and answer.count(b"HTTP/1.1 ") == 1, (took, answer[:300])
    assert _error_code(answer) == (401, "unauthorized")
    assert sent[0] < MAX_BODY_BYTES + 16 * 2**20  # the largest body and the sockets' buffers


def test_a_refused_upload_that_ends_its_body_reads_its_answer_and_keeps_its_connection(
    server: tuple[str, int],
) -> None:
    """Closing at once would reset the connection under a client still sending its body, which then
    never reads its 401 (an httpx upload refused with 503 got ReadError)."""
    body = b"x" * (MAX_UPLOAD_BYTES // 2)
    with socket.create_connection(server) as sock:
        sock.sendall(UNAUTHORIZED_UPLOAD + b"Content-Length: %d\r\n\r\n" % len(body) + body[:1000])
        time.sleep(0.3)
        sock.sendall(body[1000:])
        assert _error_code(_one_answer(sock, 5)) == (401, "unauthorized")
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        assert _one_answer(sock, 5).startswith(b"HTTP/1.1 200")


def test_a_refused_upload_that_stalls_is_closed_at_the_body_timeout_with_one_answer(server: tuple[str, int]) -> None:
    with socket.create_connection(server) as sock:
        sock.sendall(UNAUTHORIZED_UPLOAD + b"Content-Length: 5000\r\n\r\nabc")
        answer, took = _answer_and_close(sock, BODY_TIMEOUT_S + 5)
    assert BODY_TIMEOUT_S - 0.05 <= took <= BODY_TIMEOUT_S + SLACK_S and answer.count(b"HTTP/1.1 ") == 1
    assert _error_code(answer) == (401, "unauthorized")


def test_sigterm_waits_for_a_stalled_upload_no_longer_than_the_shutdown_timeout(oracle_model_path: Path) -> None:
    """uvicorn waited out the 30 s body timeout of a stalled upload, past Kubernetes' 30 s grace
    period; ``SEG2REG_SHUTDOWN_TIMEOUT_S`` bounds the wait (1 s here)."""
    process, port = _start_server(oracle_model_path, {"SEG2REG_SHUTDOWN_TIMEOUT_S": "1"})
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                stalled = socket.create_connection(("127.0.0.1", port))
                break
            except ConnectionRefusedError:
                assert process.poll() is None and time.monotonic() < deadline, "the server did not start"
                time.sleep(0.2)
        with stalled:
            stalled.sendall(b"POST /layout HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\nabc")
            time.sleep(0.3)
            start = time.monotonic()
            process.terminate()
            process.wait(timeout=15)
            assert time.monotonic() - start < 1 + 3 * SLACK_S + 1
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
