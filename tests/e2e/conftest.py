"""A real ``uvicorn`` serving the app on 127.0.0.1, started as a subprocess per test module."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Server:
    base_url: str
    port: int
    process: subprocess.Popen[bytes]


def start_server(
    env: dict[str, str], argv: list[str] | None = None, timeout_s: float = 60.0
) -> Server:
    """Start ``argv`` (default: uvicorn app.main:app on a free port); wait until it is ready."""
    port = int(env.get("GYRODRIFT_PORT", free_port()))
    command = argv or [
        sys.executable,
        "-m",
        "uvicorn",
        "app.main:app",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--log-level",
        "warning",
        "--timeout-graceful-shutdown",
        "2",
    ]
    quiet = {"GYRODRIFT_LOG_LEVEL": "warning"}  # the access log of every request: not wanted here
    full_env = os.environ | quiet | {"GYRODRIFT_PORT": str(port)} | env
    process = subprocess.Popen(command, cwd=REPO, env=full_env, start_new_session=True)
    base_url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"server exited with {process.returncode}")
        try:
            if httpx.get(f"{base_url}/readyz", timeout=1.0).status_code == 200:
                return Server(base_url, port, process)
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    stop_server(Server(base_url, port, process))
    raise RuntimeError("server did not become ready")


def stop_server(server: Server) -> None:
    """SIGTERM, then SIGKILL to the whole process group (uvicorn and its worker processes)."""
    if server.process.poll() is None:
        server.process.send_signal(signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            server.process.wait(timeout=15)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(server.process.pid, signal.SIGKILL)
    server.process.wait(timeout=5)


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    """Default settings except a small cache; one worker process."""
    s = start_server({"GYRODRIFT_COMPUTE_PROCESSES": "1"})
    yield s
    stop_server(s)


LIMITED_SETTINGS = {
    "GYRODRIFT_COMPUTE_PROCESSES": "1",
    "GYRODRIFT_MAX_BODY_BYTES": "65536",
    "GYRODRIFT_MAX_SAMPLES": "100",
    "GYRODRIFT_MAX_OUTPUT_POINTS": "500",
    "GYRODRIFT_MAX_HORIZON_S": "10000",
}
"""Small limits, so that the limit checks and the fuzzing stay cheap."""


@pytest.fixture(scope="module")
def limited_server() -> Iterator[Server]:
    s = start_server(LIMITED_SETTINGS)
    yield s
    stop_server(s)
