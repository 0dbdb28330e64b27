"""The OpenAPI 3.1 document: FastAPI's paths plus the schemas of the raw-body routes.

``predict_drift`` reads its body itself (to stream it under a size limit and parse it off the
event loop), so FastAPI does not see ``PredictionRequest``; its schemas are added here, with
``Problem``, under ``components/schemas`` and the same clean names as the response models. The
other raw-body routes add theirs with ``extend_openapi``; ``documented_problem`` is the OpenAPI
response of an error (a ``Problem``) in every route's ``responses``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

from api_schemas import PROBLEM_MEDIA_TYPE, PredictionRequest, Problem
from app.http.security import ApiKeys, Area

__all__ = ["build_openapi", "extend_openapi", "documented_problem", "API_DESCRIPTION"]

API_DESCRIPTION = """\
Drift prediction of a three-axis gyrostabilized platform standing on the Earth, by the closed-form
interval propagation of the paper (method `analytic`), by Chebyshev-Picard iteration of the full
model (method `picard`: exact to about 1e-12 and the fastest beyond short static cases), or by
adaptive numerical integration of the full model (method `numerical`, the reference). The default,
`auto`, takes the analytic method where it needs few intervals and picard elsewhere; a response's
`method` names the one that ran. Identification of the drift coefficients from bench readings
(`identify_drift`) and test planning (`plan_test`) use the same model.

**Frames.** `NED`: North-East-Down at the site, fixed on the Earth. Inertial: NED at t = 0.
Platform: axes X, Y, Z; the initial attitude `C_np(0)` maps platform coordinates to NED, given as
yaw/pitch/roll (intrinsic z-y'-x'', `C_np = Rz(yaw) Ry(pitch) Rx(roll)`) or a Hamilton unit
quaternion `[w, x, y, z]` (scalar first) rotating platform to NED.

**Signs.** Right-handed rotations. Specific force is what an accelerometer reads: at rest
`(0, 0, -g)` in NED. The Earth rate in NED is `W = Omega_E (cos lat, 0, -sin lat)`. The drift rate
`omega` is the platform's angular velocity relative to inertial space; `drift_angle_rad` is the
rotation vector of `C_ip(0)^T C_ip(t)`.

**Units.** Every number carries its unit in its name (`_s`, `_deg`, `_rad`, `_rad_s`, `_m_s2`,
`_m`) or in its description. Drift coefficients are in `rate_unit` (rad/s or deg/h) per
`acceleration_unit` (m/s^2 or g, g = 9.80665 m/s^2) to the term's total order; they are converted
to SI once, at the edge. Results are SI.

**Defaults.** height 0 m; attitude aligned with NED; at rest; gravity: WGS-84 normal gravity;
Earth rate 7.292115e-5 rad/s; method `auto`, tolerance 1e-2, representation `liouville`.

**Caching.** A prediction's `id` is the SHA-256 of the validated request in canonical SI form
(with the model version); equal requests written differently share it. Responses carry `ETag` and
`X-Cache: hit|miss`; `GET /v1/predictions/{id}` honours `If-None-Match`.

**Authentication.** When the service is configured with API keys, every `/v1` call needs one, as
`X-API-Key: <key>` or `Authorization: Bearer <key>`; otherwise 401. Without keys configured, the
operations declare no security requirement (the schemes stay in `components`), so a generated
client's plain, unauthenticated client calls them.

**Errors** are problem details (RFC 9457, `application/problem+json`).
"""


def documented_problem(description: str) -> dict[str, Any]:
    """An error response of an operation, for its ``responses``: a ``Problem`` document."""
    schema = {"$ref": "#/components/schemas/Problem"}
    return {"description": description, "content": {PROBLEM_MEDIA_TYPE: {"schema": schema}}}


def _model_schemas(models: Sequence[type[BaseModel]]) -> dict[str, Any]:
    """The validation schemas of ``models`` and of every model they use, by name."""
    _, top = models_json_schema(
        [(m, "validation") for m in models], ref_template="#/components/schemas/{model}"
    )
    defs: dict[str, Any] = top.get("$defs", {})
    return defs


def extend_openapi(app: FastAPI, models: Sequence[type[BaseModel]]) -> None:
    """Add to the app's OpenAPI document the schemas of ``models``, request bodies that a route
    reads itself (FastAPI does not see them), and of the models they use; a name already in
    ``components/schemas`` keeps its schema."""
    previous: Callable[[], dict[str, Any]] = app.openapi
    schemas_of_models: dict[str, Any] = {}

    def document() -> dict[str, Any]:
        doc = previous()
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        if not schemas_of_models:
            schemas_of_models.update(_model_schemas(models))
        for name, schema in schemas_of_models.items():
            schemas.setdefault(name, schema)
        return doc

    app.openapi = document  # type: ignore[method-assign]


def _area(path: str) -> Area:
    return "v1" if path.startswith("/v1/") else "health"


def _drop_open_security(document: dict[str, Any], keys: ApiKeys) -> None:
    """Operations that this configuration leaves open declare no security requirement at all.

    (Listing the empty requirement ``{}`` beside the schemes would be correct too, but client
    generators such as openapi-python-client then type every such call for an authenticated
    client, which has to be given a token even where none is wanted.) The schemes stay declared
    in ``components``.
    """
    for path, item in document.get("paths", {}).items():
        for operation in item.values():
            if operation.get("security") and not keys.guards(_area(path)):
                del operation["security"]


def _without_null_defaults(node: Any) -> Any:
    """A schema without its ``"default": null`` entries, which FastAPI's own generation leaves
    out and pydantic's keeps: the same model either way."""
    if isinstance(node, dict):
        return {
            k: _without_null_defaults(v)
            for k, v in node.items()
            if not (k == "default" and v is None)
        }
    if isinstance(node, list):
        return [_without_null_defaults(v) for v in node]
    return node


def build_openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is not None:
        return app.openapi_schema
    document = get_openapi(
        title=app.title,
        version=app.version,
        openapi_version=app.openapi_version,
        summary=app.summary,
        description=app.description,
        routes=app.routes,
        tags=app.openapi_tags,
        separate_input_output_schemas=app.separate_input_output_schemas,
    )
    _drop_open_security(document, app.state.api_keys)
    schemas = document.setdefault("components", {}).setdefault("schemas", {})
    for name, schema in _model_schemas([PredictionRequest, Problem]).items():
        if name in schemas and _without_null_defaults(schemas[name]) != _without_null_defaults(
            schema
        ):
            raise RuntimeError(f"two different OpenAPI schemas are named {name!r}")
        schemas[name] = schema
    app.openapi_schema = document
    return document
