"""Against a live uvicorn on loopback: limits over real sockets, the event loop under load."""

from __future__ import annotations

import copy
import json
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from tests.e2e.conftest import Server, free_port, start_server, stop_server


def _raw_exchange(port: int, head: bytes, chunks: list[bytes], timeout_s: float = 10.0) -> bytes:
    """Send a request head, then chunks until the server answers; return what it sent back."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as sock:
        sock.sendall(head)
        sock.setblocking(False)
        for chunk in chunks:
            try:
                if sock.recv(1, socket.MSG_PEEK):
                    break  # the server answered before the body ended
            except BlockingIOError:
                pass
            sock.setblocking(True)
            try:
                sock.sendall(chunk)
            except (BrokenPipeError, ConnectionResetError):
                break
            sock.setblocking(False)
        sock.setblocking(True)
        sock.settimeout(timeout_s)
        received = b""
        try:
            while b"\r\n\r\n" not in received or not received.rstrip().endswith(b"}"):
                data = sock.recv(65536)
                if not data:
                    break
                received += data
        except (TimeoutError, ConnectionResetError):
            pass
        return received


def test_declared_content_length_over_limit_is_413_before_the_body(limited_server: Server) -> None:
    head = (
        b"POST /v1/predictions HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        b"Content-Type: application/json\r\nContent-Length: 1000000000\r\n\r\n"
    )
    answer = _raw_exchange(limited_server.port, head, chunks=[])  # not one byte of body sent
    status_line, _, rest = answer.partition(b"\r\n")
    assert status_line.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"application/problem+json" in rest.lower()
    assert b"body-too-large" in rest


def test_streamed_chunked_body_over_limit_is_413(limited_server: Server) -> None:
    head = (
        b"POST /v1/predictions HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
    )
    piece = b" " * 8192
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    answer = _raw_exchange(limited_server.port, head, chunks=[chunk] * 64)  # 512 KiB > 64 KiB
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"body-too-large" in answer


def test_chunked_body_over_limit_with_httpx(limited_server: Server) -> None:
    def body() -> Any:
        for _ in range(10):
            yield b" " * 8192  # 80 KiB, chunked

    with httpx.Client(base_url=limited_server.base_url, timeout=10) as client:
        try:
            response = client.post("/v1/predictions", content=body())
        except httpx.TransportError as exc:  # the server may close while we still send
            pytest.fail(f"connection failed instead of a 413: {exc!r}")
    assert response.status_code == 413
    assert response.headers["content-type"] == "application/problem+json"


def test_limits_and_a_valid_request_over_http(limited_server: Server) -> None:
    with httpx.Client(base_url=limited_server.base_url, timeout=30) as client:
        many = copy.deepcopy(SEED_SCENARIO_REQUEST)
        many["output"] = {"t_end_s": 1000.0, "step_s": 1.0}
        response = client.post("/v1/predictions", json=many)
        assert response.status_code == 422
        assert response.json()["errors"][0]["loc"] == ["body", "output", "step_s"]
        ok = client.post("/v1/predictions", json=SEED_SCENARIO_REQUEST)
        assert ok.status_code == 200, ok.text
        assert ok.headers["x-cache"] == "miss"
        again = client.post("/v1/predictions", json=SEED_SCENARIO_REQUEST)
        assert again.headers["x-cache"] == "hit"
        key = ok.json()["id"]
        assert client.get(f"/v1/predictions/{key}").content == ok.content
        assert (
            client.get(f"/v1/predictions/{key}", headers={"If-None-Match": f'"{key}"'}).status_code
            == 304
        )


def _big_history_request(samples: int) -> bytes:
    """A 1e6-sample history over [0, 1000] s, output only over the first 0.01 s."""
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    t = np.linspace(0.0, 1000.0, samples)
    rng = np.random.default_rng(1)
    request["acceleration"] = {
        "t_s": t,
        "a_n": rng.normal(0.0, 1e-3, samples),
        "a_e": rng.normal(0.0, 1e-3, samples),
        "a_d": -9.80821448581026 + rng.normal(0.0, 1e-3, samples),
        "interpolation": "linear",
    }
    request["output"] = {"t_end_s": 0.01, "step_s": 0.001}
    return orjson.dumps(request, option=orjson.OPT_SERIALIZE_NUMPY)


_POST_FILE = """
import sys, time, httpx
body = open(sys.argv[2], "rb").read()
started = time.perf_counter()
response = httpx.post(sys.argv[1], content=body, timeout=240,
                      headers={"content-type": "application/json"})
print(response.status_code, round(time.perf_counter() - started, 3), response.text[:300])
"""


def test_healthz_stays_fast_while_a_million_sample_request_runs(
    server: Server, tmp_path: Path
) -> None:
    body_file = tmp_path / "big.json"
    body_file.write_bytes(_big_history_request(1_000_000))
    assert body_file.stat().st_size > 50_000_000
    # The big request comes from another process, so that only the server is measured.
    sender = subprocess.Popen(
        [sys.executable, "-c", _POST_FILE, f"{server.base_url}/v1/predictions", str(body_file)],
        stdout=subprocess.PIPE,
        text=True,
    )
    latencies: list[float] = []
    with httpx.Client(base_url=server.base_url, timeout=5) as probe:
        probe.get("/healthz")  # connection up before timing
        while sender.poll() is None:
            started = time.perf_counter()
            assert probe.get("/healthz").status_code == 200
            latencies.append(time.perf_counter() - started)
            time.sleep(0.02)
    answer = sender.communicate(timeout=5)[0]
    assert answer.startswith("200 "), answer
    assert len(latencies) >= 10, (latencies, answer)
    print(
        f"healthz: {len(latencies)} probes, max {max(latencies) * 1e3:.1f} ms, "
        f"median {statistics.median(latencies) * 1e3:.1f} ms; big request {answer.split()[1]} s"
    )
    assert max(latencies) < 0.1, (max(latencies), statistics.median(latencies), answer)


def test_python_dash_m_app_serves_with_settings_from_the_environment() -> None:
    port = free_port()
    server = start_server(
        {
            "GYRODRIFT_PORT": str(port),
            "GYRODRIFT_COMPUTE_PROCESSES": "0",
            "GYRODRIFT_LOG_LEVEL": "warning",
        },
        argv=[sys.executable, "-m", "app"],
    )
    try:
        assert server.port == port
        response = httpx.get(f"{server.base_url}/openapi.json", timeout=5)
        assert (
            json.loads(response.content)["paths"]["/v1/predictions"]["post"]["operationId"]
            == "predict_drift"
        )
    finally:
        stop_server(server)
