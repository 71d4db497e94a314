"""One end-to-end run: ``seg2reg serve`` under a real uvicorn on 127.0.0.1, driven by httpx."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from seg2reg.service.outputs.document import LayoutResponse

STARTUP_TIMEOUT_S = 60.0


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _wait_until_healthy(url: str, server: "subprocess.Popen[bytes]") -> httpx.Response:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while time.monotonic() < deadline:
        if server.poll() is not None:
            _, stderr = server.communicate()
            pytest.fail(f"server exited with {server.returncode}: {stderr.decode()}")
        try:
            return httpx.get(f"{url}/healthz", timeout=2.0)
        except httpx.TransportError:
            time.sleep(0.2)
    pytest.fail(f"no answer from {url}/healthz within {STARTUP_TIMEOUT_S} s")


@pytest.mark.slow
def test_serve_answers_a_multipart_upload(oracle_model_path: Path, panorama_png: bytes) -> None:
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    command = [
        sys.executable, "-c", "from seg2reg.cli.main import main; main()", "serve",
        "--host", "127.0.0.1", "--port", str(port), "--model", str(oracle_model_path),
        "--threads", "1", "--log-level", "warning",
    ]  # fmt: skip
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    server = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        health = _wait_until_healthy(url, server)
        assert health.status_code == 200 and health.json()["status"] == "ok"
        files = {"image": ("pano.png", panorama_png, "image/png")}
        response = httpx.post(f"{url}/layout", files=files, data={"camera_height": "1.5"}, timeout=30.0)
        assert response.status_code == 200, response.text
        document = LayoutResponse.model_validate(response.json())
        assert document.camera_height == 1.5 and document.num_corners >= 3
        missing = httpx.post(f"{url}/layout", data={"camera_height": "1.5"}, timeout=30.0)
        assert missing.status_code == 422 and missing.json()["error"]["code"] == "invalid_request"
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(timeout=10)
        server.stderr.close()  # type: ignore[union-attr]


@pytest.mark.slow
def test_a_server_killed_mid_upload_leaves_no_file_behind(oracle_model_path: Path, tmp_path: Path) -> None:
    """Uploads above 1 MB spill to temporary files: a server killed with SIGKILL while one streams in
    must leave nothing new in its temporary directory (the files are unlinked as soon as they open).
    What was there before the request (onnxruntime writes a ``.ses`` file when imported) is not the
    request's."""
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    command = [
        sys.executable, "-c", "from seg2reg.cli.main import main; main()", "serve",
        "--host", "127.0.0.1", "--port", str(port), "--model", str(oracle_model_path), "--log-level", "warning",
    ]  # fmt: skip
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    server = subprocess.Popen(
        command, env={**env, "TMPDIR": str(scratch)}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        _wait_until_healthy(url, server)
        before = sorted(scratch.iterdir())
        boundary = "seg2regkill"
        head = (
            f'--{boundary}\r\nContent-Disposition: form-data; name="image"; filename="p.png"\r\n'
            "Content-Type: image/png\r\n\r\n"
        ).encode()
        declared = len(head) + 8 * 1024 * 1024
        with socket.create_connection(("127.0.0.1", port), timeout=10) as connection:
            connection.sendall(
                f"POST /layout HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: {declared}\r\n"
                f"Content-Type: multipart/form-data; boundary={boundary}\r\n\r\n".encode()
                + head
            )
            for _ in range(4):  # 4 MiB in: past the 1 MB spill threshold, far from the end
                connection.sendall(bytes(1024 * 1024))
            time.sleep(0.5)
            server.kill()
            server.wait(timeout=10)
        assert sorted(scratch.iterdir()) == before
    finally:
        if server.poll() is None:
            server.kill()
            server.wait(timeout=10)
        server.stderr.close()  # type: ignore[union-attr]
