"""A real server's lifecycle: SIGTERM while a request runs; metrics summed over two workers."""

from __future__ import annotations

import copy
import signal
import sys
import threading
import time

import httpx
from prometheus_client.parser import text_string_to_metric_families

from api_schemas import SEED_SCENARIO_REQUEST
from tests.e2e.conftest import free_port, start_server, stop_server


def _in_flight(base_url: str) -> float:
    text = httpx.get(f"{base_url}/metrics", timeout=5).text
    for family in text_string_to_metric_families(text):
        if family.name == "gyrodrift_http_requests_in_flight":
            return sum(s.value for s in family.samples)
    return 0.0


def test_sigterm_lets_the_running_request_finish_then_exits_0() -> None:
    port = free_port()
    server = start_server(
        {
            "GYRODRIFT_PORT": str(port),
            "GYRODRIFT_COMPUTE_PROCESSES": "1",
            "GYRODRIFT_GRACEFUL_SHUTDOWN_S": "30",
        },
        argv=[sys.executable, "-m", "app"],
    )
    try:
        slow = copy.deepcopy(SEED_SCENARIO_REQUEST)
        slow["method"] = "numerical"
        slow["output"] = {"t_s": [0.0, 5.0e6]}  # about 2 s of integration
        answers: list[httpx.Response | BaseException] = []

        def post() -> None:
            try:
                answers.append(
                    httpx.post(f"{server.base_url}/v1/predictions", json=slow, timeout=60)
                )
            except BaseException as exc:  # reported by the assertion below
                answers.append(exc)

        sender = threading.Thread(target=post)
        sender.start()
        deadline = time.monotonic() + 10
        in_flight = 0.0
        while (in_flight := _in_flight(server.base_url)) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)  # 2: the slow request and this probe
        assert in_flight >= 2, "the slow request was not in flight before the signal"
        assert not answers, answers  # and not answered yet
        signalled = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        sender.join(timeout=60)
        assert answers and isinstance(answers[0], httpx.Response), answers
        response = answers[0]
        assert response.status_code == 200, response.text[:300]
        assert len(response.json()["t_s"]) == 2
        code = server.process.wait(timeout=20)
        exited_s = time.monotonic() - signalled
        assert code == 0
        assert exited_s < 20, exited_s
        print(f"SIGTERM: request answered 200, process exited 0 {exited_s:.2f} s after the signal")
    finally:
        stop_server(server)


def test_metrics_add_up_over_two_workers() -> None:
    port = free_port()
    server = start_server(
        {
            "GYRODRIFT_PORT": str(port),
            "GYRODRIFT_WORKERS": "2",
            "GYRODRIFT_COMPUTE_PROCESSES": "0",
        },
        argv=[sys.executable, "-m", "app"],
    )
    try:
        n = 30
        for k in range(n):  # a connection each, so that both workers take some
            response = httpx.get(f"{server.base_url}/healthz", headers={"X-Request-ID": f"m{k}"})
            assert response.status_code == 200
        # Whichever worker answers /metrics (a connection each), it reports both workers' counts.
        for _ in range(6):
            text = httpx.get(f"{server.base_url}/metrics", timeout=5).text
            counted = {
                s.labels.get("route"): s.value
                for family in text_string_to_metric_families(text)
                if family.name == "gyrodrift_http_requests"
                for s in family.samples
                if s.name == "gyrodrift_http_requests_total" and s.labels.get("status") == "200"
            }
            assert counted.get("/healthz") == n, counted
    finally:
        stop_server(server)
