"""Optional API keys: with ``api_keys`` set, protected routes need one of them.

A key is sent as ``X-API-Key: <key>`` or ``Authorization: Bearer <key>``. Every configured key is
compared, each in constant time, so the time taken tells nothing about which key nearly matched.
Both ways are declared in the OpenAPI document, so generated clients can send them.
"""

from __future__ import annotations

import hmac
from collections.abc import Awaitable, Callable
from typing import Annotated, Literal

from fastapi import Security
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from pydantic import SecretStr
from starlette.requests import Request

from app.http.errors import ProblemException

__all__ = ["ApiKeys", "require_api_key", "Area"]

Area = Literal["v1", "health", "metrics"]

_api_key_header = APIKeyHeader(
    name="X-API-Key",
    scheme_name="ApiKey",
    description="An API key of the service (when it is configured with keys).",
    auto_error=False,
)
_bearer = HTTPBearer(
    scheme_name="Bearer",
    description="The same API key, as a bearer token.",
    auto_error=False,
)


class ApiKeys:
    """The configured keys and which areas they guard."""

    def __init__(
        self,
        keys: list[SecretStr],
        *,
        protect_health: bool = False,
        protect_metrics: bool = False,
    ) -> None:
        self._keys = [k.get_secret_value().encode() for k in keys]
        self._areas: set[Area] = set()
        if self._keys:
            self._areas.add("v1")
            if protect_health:
                self._areas.add("health")
            if protect_metrics:
                self._areas.add("metrics")

    def guards(self, area: Area) -> bool:
        return area in self._areas

    def accepts(self, candidate: str | None) -> bool:
        if not candidate:
            return False
        given = candidate.encode()
        accepted = False
        for key in self._keys:
            accepted |= hmac.compare_digest(given, key)
        return accepted


def _unauthorized(detail: str) -> ProblemException:
    return ProblemException(
        401,
        "Unauthorized",
        detail,
        problem="unauthorized",
        headers={"WWW-Authenticate": 'Bearer realm="gyrodrift"'},
    )


def require_api_key(area: Area) -> Callable[..., Awaitable[None]]:
    """A dependency refusing requests to ``area`` without a valid key, when keys guard it."""

    async def check(
        request: Request,
        api_key: Annotated[str | None, Security(_api_key_header)],
        bearer: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer)],
    ) -> None:
        keys: ApiKeys = request.app.state.api_keys
        if not keys.guards(area):
            return
        if api_key is None and bearer is None:
            raise _unauthorized("an API key is required: send X-API-Key or Authorization: Bearer")
        if keys.accepts(api_key) or keys.accepts(bearer.credentials if bearer else None):
            return
        raise _unauthorized("the API key is not valid")

    return check
