"""The service on a free loopback port, for the bench scripts (one copy of the start-up)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start(port: int, env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
    """``python -m app`` on 127.0.0.1:``port`` with ``env`` on top of this environment (logs at
    warning); returns once ``/readyz`` answers 200."""
    full = (
        os.environ | {"GYRODRIFT_PORT": str(port), "GYRODRIFT_LOG_LEVEL": "warning"} | (env or {})
    )
    process = subprocess.Popen(
        [sys.executable, "-m", "app"], cwd=REPO, env=full, start_new_session=True
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the service exited with {process.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return process
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    stop(process)
    raise RuntimeError("the service did not become ready")


def stop(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM, then SIGKILL to the process group (the server and its workers)."""
    process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=5)
