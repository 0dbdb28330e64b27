"""Settings come from GYRODRIFT_* variables; the probes answer."""

from __future__ import annotations

import httpx
import pytest
from pydantic import ValidationError

from api_schemas import Limits
from app.settings import Settings


def test_settings_read_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, value in {
        "GYRODRIFT_HOST": "0.0.0.0",
        "GYRODRIFT_PORT": "9001",
        "GYRODRIFT_WORKERS": "3",
        "GYRODRIFT_LOG_LEVEL": "warning",
        "GYRODRIFT_MAX_BODY_BYTES": "2048",
        "GYRODRIFT_MAX_SAMPLES": "10",
        "GYRODRIFT_MAX_OUTPUT_POINTS": "20",
        "GYRODRIFT_MAX_POLYNOMIAL_ORDER": "2",
        "GYRODRIFT_MAX_TERMS": "4",
        "GYRODRIFT_CACHE_BYTES": "1000",
    }.items():
        monkeypatch.setenv(name, value)
    s = Settings()
    assert (s.host, s.port, s.workers, s.log_level) == ("0.0.0.0", 9001, 3, "warning")
    assert s.max_body_bytes == 2048 and s.cache_bytes == 1000
    assert s.limits() == Limits(
        max_samples=10, max_output_points=20, max_polynomial_order=2, max_terms=4
    )


def test_defaults() -> None:
    s = Settings()
    assert (s.host, s.port) == ("127.0.0.1", 8000)
    assert s.max_polynomial_order == 6
    assert s.max_output_points == 1_000_000 and s.max_samples == 1_000_000


def test_bad_settings_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GYRODRIFT_PORT", "-1")
    with pytest.raises(ValidationError):
        Settings()


@pytest.mark.anyio
async def test_probes(api: httpx.AsyncClient) -> None:
    live = await api.get("/healthz")
    assert live.status_code == 200 and live.json() == {"status": "ok"}
    ready = await api.get("/readyz")
    assert ready.status_code == 200
    assert ready.json() == {"status": "ok", "checks": {"workers": "ok"}}  # no Redis configured
