"""API keys (X-API-Key or Bearer, 401 problem otherwise), open or guarded probes, CORS."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest

from app.http.security import ApiKeys
from app.settings import Settings
from tests.api.conftest import make_api

pytestmark = pytest.mark.anyio

KEYS = ["first-key-0123456789", "second-key-abcdefghij"]


@pytest.fixture(scope="module")
async def keyed(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    """An app of this module's own, requiring the keys (no test here depends on its cache)."""
    async with make_api(api_keys=KEYS) as client:
        yield client


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"X-API-Key": "wrong"},
        {"X-API-Key": KEYS[0][:-1]},
        {"X-API-Key": KEYS[0] + "x"},
        {"Authorization": f"Bearer {KEYS[0]}x"},
        {"Authorization": f"Basic {KEYS[0]}"},
        {"X-API-Key": ""},
    ],
    ids=["none", "wrong", "prefix", "longer", "bearer-wrong", "basic", "empty"],
)
async def test_v1_without_a_valid_key_is_401(
    keyed: httpx.AsyncClient, seed_request: dict[str, Any], headers: dict[str, str]
) -> None:
    for response in (
        await keyed.post("/v1/predictions", json=seed_request, headers=headers),
        await keyed.get(f"/v1/predictions/{'0' * 64}", headers=headers),
    ):
        assert response.status_code == 401
        assert response.headers["content-type"] == "application/problem+json"
        assert response.headers["www-authenticate"].startswith("Bearer")
        problem = response.json()
        assert problem["type"] == "urn:gyrodrift:problem:unauthorized"
        assert "API key" in problem["detail"]
        assert KEYS[0] not in response.text and KEYS[1] not in response.text


async def test_either_key_either_way_is_accepted(
    keyed: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    by_header = await keyed.post(
        "/v1/predictions", json=seed_request, headers={"X-API-Key": KEYS[1]}
    )
    assert by_header.status_code == 200, by_header.text
    key = by_header.json()["id"]
    by_bearer = await keyed.get(
        f"/v1/predictions/{key}", headers={"Authorization": f"Bearer {KEYS[0]}"}
    )
    assert by_bearer.status_code == 200


async def test_probes_and_metrics_stay_open_by_default(keyed: httpx.AsyncClient) -> None:
    for path in ("/healthz", "/readyz", "/metrics"):
        assert (await keyed.get(path)).status_code == 200, path


async def test_probes_and_metrics_can_be_guarded() -> None:
    async with make_api(api_keys=KEYS, protect_health=True, protect_metrics=True) as client:
        for path in ("/healthz", "/readyz", "/metrics"):
            assert (await client.get(path)).status_code == 401, path
            ok = await client.get(path, headers={"X-API-Key": KEYS[0]})
            assert ok.status_code == 200, path


async def test_without_keys_nothing_is_asked(api: httpx.AsyncClient) -> None:
    assert (await api.get("/healthz")).status_code == 200
    assert (await api.get(f"/v1/predictions/{'0' * 64}")).status_code == 404


async def test_the_document_declares_both_schemes(keyed: httpx.AsyncClient) -> None:
    document = (await keyed.get("/openapi.json")).json()
    schemes = document["components"]["securitySchemes"]
    assert schemes["ApiKey"] == {
        "type": "apiKey",
        "in": "header",
        "name": "X-API-Key",
        "description": schemes["ApiKey"]["description"],
    }
    assert schemes["Bearer"]["scheme"] == "bearer"
    post = document["paths"]["/v1/predictions"]["post"]
    assert post["security"] == [{"ApiKey": []}, {"Bearer": []}]  # required here
    assert "401" in post["responses"]
    assert "security" not in document["paths"]["/healthz"]["get"]  # open here: no requirement


def test_every_key_is_compared() -> None:
    keys = ApiKeys([*(Settings(api_keys=KEYS).api_keys)])
    assert keys.accepts(KEYS[0]) and keys.accepts(KEYS[1])
    assert not keys.accepts(None) and not keys.accepts("") and not keys.accepts(KEYS[0].upper())
    assert keys.guards("v1") and not keys.guards("health") and not keys.guards("metrics")
    assert not ApiKeys([]).guards("v1")


def test_keys_and_origins_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GYRODRIFT_API_KEYS", " k1 , k2,")
    monkeypatch.setenv("GYRODRIFT_CORS_ORIGINS", '["https://lab.example"]')
    s = Settings()
    assert [k.get_secret_value() for k in s.api_keys] == ["k1", "k2"]
    assert s.cors_origins == ["https://lab.example"]
    assert "k1" not in repr(s) and "k1" not in str(s.model_dump())
    monkeypatch.setenv("GYRODRIFT_API_KEYS", '["j1", "j2"]')
    assert [k.get_secret_value() for k in Settings().api_keys] == ["j1", "j2"]


async def test_cors_is_off_unless_configured(api: httpx.AsyncClient) -> None:
    preflight = await api.options(
        "/v1/predictions",
        headers={"Origin": "https://lab.example", "Access-Control-Request-Method": "POST"},
    )
    assert "access-control-allow-origin" not in preflight.headers
    simple = await api.get("/healthz", headers={"Origin": "https://lab.example"})
    assert "access-control-allow-origin" not in simple.headers


async def test_cors_allows_the_configured_origins_only() -> None:
    async with make_api(cors_origins=["https://lab.example"], api_keys=KEYS) as client:
        preflight = await client.options(
            "/v1/predictions",
            headers={
                "Origin": "https://lab.example",
                "Access-Control-Request-Method": "POST",
                "Access-Control-Request-Headers": "content-type, x-api-key",
            },
        )
        assert preflight.status_code == 200  # answered without a key
        assert preflight.headers["access-control-allow-origin"] == "https://lab.example"
        assert "x-api-key" in preflight.headers["access-control-allow-headers"].lower()
        other = await client.options(
            "/v1/predictions",
            headers={
                "Origin": "https://elsewhere.example",
                "Access-Control-Request-Method": "POST",
            },
        )
        assert other.headers.get("access-control-allow-origin") != "https://elsewhere.example"
        cancel = await client.options(
            "/v1/jobs/" + "0" * 64,
            headers={"Origin": "https://lab.example", "Access-Control-Request-Method": "DELETE"},
        )
        assert cancel.status_code == 200  # a page on another origin can cancel its job
        simple = await client.get("/healthz", headers={"Origin": "https://lab.example"})
        assert simple.headers["access-control-allow-origin"] == "https://lab.example"
        assert "x-cache-layer" in simple.headers["access-control-expose-headers"].lower()
