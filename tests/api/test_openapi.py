"""The OpenAPI 3.1 document: valid, clean names, stable operationIds, examples, errors, units."""

from __future__ import annotations

from typing import Any, get_args

import httpx
import pytest
from openapi_spec_validator import validate

from api_schemas import PredictionRequest

pytestmark = pytest.mark.anyio


@pytest.fixture
async def document(api: httpx.AsyncClient) -> dict[str, Any]:
    response = await api.get("/openapi.json")
    assert response.status_code == 200
    doc: dict[str, Any] = response.json()
    return doc


async def test_document_is_valid_openapi_3_1(document: dict[str, Any]) -> None:
    assert document["openapi"].startswith("3.1")
    validate(document)


async def test_operation_ids_and_paths(document: dict[str, Any]) -> None:
    ops = {
        (path, method): op["operationId"]
        for path, item in document["paths"].items()
        for method, op in item.items()
    }
    assert ops == {
        ("/v1/predictions", "post"): "predict_drift",
        ("/v1/predictions/{id}", "get"): "get_prediction",
        ("/v1/predictions/{id}/plot.svg", "get"): "plot_prediction_svg",
        ("/v1/predictions/{id}/plot.png", "get"): "plot_prediction_png",
        ("/v1/histories", "post"): "upload_history",
        ("/v1/histories/{id}", "get"): "get_history",
        ("/v1/identifications", "post"): "identify_drift",
        ("/v1/identifications/{id}", "get"): "get_identification",
        ("/v1/test-plans", "post"): "plan_test",
        ("/v1/jobs", "post"): "submit_job",
        ("/v1/jobs/{id}", "get"): "get_job",
        ("/v1/jobs/{id}", "delete"): "cancel_job",
        ("/v1/jobs/{id}/events", "get"): "job_events",
        ("/v1/jobs/{id}/result", "get"): "get_job_result",
        ("/healthz", "get"): "healthz",
        ("/readyz", "get"): "readyz",
    }


async def test_schema_names_are_clean_and_every_ref_resolves(document: dict[str, Any]) -> None:
    names = set(document["components"]["schemas"])
    assert {"PredictionRequest", "Prediction", "Problem", "Interval", "Comparison"} <= names
    for name in names:
        assert not name.startswith("Body_") and not name.endswith(("-Input", "-Output")), name
        assert "HTTPValidationError" not in name and name != "ValidationError"

    def refs(node: Any) -> list[str]:
        if isinstance(node, dict):
            found = [node["$ref"]] if "$ref" in node else []
            return found + [r for v in node.values() for r in refs(v)]
        if isinstance(node, list):
            return [r for v in node for r in refs(v)]
        return []

    for ref in refs(document):
        assert ref.startswith("#/components/schemas/") and ref.rsplit("/", 1)[1] in names, ref


async def test_request_body_is_declared_with_the_worked_example(
    api: httpx.AsyncClient, document: dict[str, Any]
) -> None:
    body = document["paths"]["/v1/predictions"]["post"]["requestBody"]
    assert body["required"] is True
    media = body["content"]["application/json"]
    assert media["schema"] == {"$ref": "#/components/schemas/PredictionRequest"}
    example = media["examples"]["seed_scenario"]["value"]
    assert example["method"] == "analytic"
    assert example["site"] == {"latitude_deg": 47.23, "height_m": 0.0}
    PredictionRequest.model_validate(example)
    response = await api.post("/v1/predictions", json=example)
    assert response.status_code == 200


async def test_error_responses_are_declared_as_problems(document: dict[str, Any]) -> None:
    post = document["paths"]["/v1/predictions"]["post"]["responses"]
    get = document["paths"]["/v1/predictions/{id}"]["get"]["responses"]
    problem = {"$ref": "#/components/schemas/Problem"}
    for responses, codes in ((post, ("413", "422")), (get, ("404",))):
        for code in codes:
            assert responses[code]["content"]["application/problem+json"]["schema"] == problem
    assert "304" in get
    assert post["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Prediction"
    }
    assert {"ETag", "X-Cache"} <= set(post["200"]["headers"])


async def test_every_request_field_is_described(document: dict[str, Any]) -> None:
    schemas = document["components"]["schemas"]
    request_models = [
        "PredictionRequest",
        "Site",
        "Attitude",
        "Drift",
        "DriftTerm",
        "AccelerationHistory",
        "OutputGrid",
    ]
    for model in request_models:
        assert schemas[model].get("description"), model
        forms = schemas[model].get("oneOf", [schemas[model]])  # Attitude: angles or quaternion
        properties = {name: prop for form in forms for name, prop in form["properties"].items()}
        for name, prop in properties.items():
            if "$ref" in prop or any("$ref" in s for s in prop.get("anyOf", [])):
                continue  # described by the referenced schema
            assert prop.get("description"), f"{model}.{name}"


async def test_conventions_are_stated(document: dict[str, Any]) -> None:
    text = document["info"]["description"]
    for phrase in (
        "North-East-Down",
        "NED at t = 0",
        "[w, x, y, z]",
        "Hamilton",
        "(0, 0, -g)",
        "9.80665",
        "7.292115e-5",
        "Rz(yaw) Ry(pitch) Rx(roll)",
    ):
        assert phrase in text, phrase
    angles, quaternion_form = document["components"]["schemas"]["Attitude"]["oneOf"]
    assert set(angles["properties"]) >= {"yaw_deg", "pitch_deg", "roll_deg"}
    assert quaternion_form["required"] == ["quaternion"]
    assert not angles["additionalProperties"] and not quaternion_form["additionalProperties"]
    quaternion = quaternion_form["properties"]["quaternion"]
    assert "platform coordinates to NED" in quaternion["description"]


async def test_docs_page(api: httpx.AsyncClient) -> None:
    response = await api.get("/docs")
    assert response.status_code == 200 and "openapi.json" in response.text


async def test_method_field_offers_exactly_the_core_method_table(document: dict[str, Any]) -> None:
    """One list of methods: ``core.METHODS``; the model's Literal and the document's enum match."""
    import core

    annotation = PredictionRequest.model_fields["method"].annotation
    assert set(get_args(annotation)) == set(core.METHODS)
    schema = document["components"]["schemas"]["PredictionRequest"]["properties"]["method"]
    assert set(schema["enum"]) == set(core.METHODS)


async def test_representation_field_offers_exactly_the_core_laws(document: dict[str, Any]) -> None:
    from core.methods.analytic.propagation import REPRESENTATIONS

    annotation = PredictionRequest.model_fields["representation"].annotation
    assert set(get_args(annotation)) == set(REPRESENTATIONS)
    schema = document["components"]["schemas"]["PredictionRequest"]["properties"]["representation"]
    assert set(schema["enum"]) == set(REPRESENTATIONS)
