"""CSV out: Accept: text/csv on POST /v1/predictions and GET /v1/predictions/{id}, display units,
the same ETag for both representations, and output.include."""

from __future__ import annotations

import copy
import csv
import io
import math
from typing import Any

import httpx
import numpy as np
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from app.render.csv_format import ANGLE_FACTORS, RATE_FACTORS

pytestmark = pytest.mark.anyio

CSV = {"Accept": "text/csv"}
SERIES = [
    ("nu", "nu_rad_s", None, "rate"),
    *[(f"omega_platform_{a}", "omega_platform_rad_s", a, "rate") for a in "xyz"],
    *[(f"omega_inertial_{a}", "omega_inertial_rad_s", a, "rate") for a in "xyz"],
    ("rotation_angle", "rotation_angle_rad", None, "angle"),
    *[(f"drift_angle_{a}", "drift_angle_rad", a, "angle") for a in "xyz"],
]
RATE_SUFFIX = {"rad/s": "rad_s", "deg/h": "deg_h"}


def _seed(**changes: Any) -> dict[str, Any]:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request.update(changes)
    return request


def _table(text: str) -> tuple[list[str], list[list[str]]]:
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], rows[1:]


def _json_column(doc: dict[str, Any], name: str, axis: str | None) -> np.ndarray:
    value = doc[name] if axis is None else doc[name][axis]
    return np.asarray(value, dtype=np.float64)


def test_unit_factors_against_independent_values() -> None:
    # 1 rad = 206264.806247096355... arcsec; 1 rad/s = 206264.806... deg/h (3600 s/h, 1/3600 deg)
    assert math.isclose(ANGLE_FACTORS["arcsec"], 206264.80624709636, rel_tol=1e-15)
    assert math.isclose(ANGLE_FACTORS["arcmin"], 3437.7467707849396, rel_tol=1e-15)
    assert math.isclose(ANGLE_FACTORS["deg"], 57.29577951308232, rel_tol=1e-15)
    assert math.isclose(RATE_FACTORS["deg/h"], 206264.80624709636, rel_tol=1e-15)
    assert ANGLE_FACTORS["rad"] == RATE_FACTORS["rad/s"] == 1.0


@pytest.mark.parametrize(
    ("angle_unit", "rate_unit"),
    [("rad", "rad/s"), ("arcsec", "deg/h"), ("deg", "rad/s"), ("arcmin", "deg/h")],
)
async def test_csv_equals_json_to_the_last_bit(
    api: httpx.AsyncClient, angle_unit: str, rate_unit: str
) -> None:
    request = _seed()
    doc = (await api.post("/v1/predictions", json=request)).json()
    response = await api.post(
        "/v1/predictions",
        json=request,
        params={"angle_unit": angle_unit, "rate_unit": rate_unit},
        headers=CSV,
    )
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("text/csv")
    header, rows = _table(response.text)
    a = angle_unit
    r = RATE_SUFFIX[rate_unit]
    expected_names = ["t_s"] + [f"{col}_{r if kind == 'rate' else a}" for col, _, _, kind in SERIES]
    assert header == expected_names
    assert len(rows) == len(doc["t_s"]) == 101
    cells = np.array([[float(c) for c in row] for row in rows])
    assert np.array_equal(cells[:, 0], np.asarray(doc["t_s"]))
    for j, (_, name, axis, kind) in enumerate(SERIES, start=1):
        factor = RATE_FACTORS[rate_unit] if kind == "rate" else ANGLE_FACTORS[angle_unit]
        expected = _json_column(doc, name, axis) * factor
        # Bit for bit: the same float64 product, written as its shortest round-trip decimal.
        assert np.array_equal(cells[:, j], expected), header[j]
        assert cells[:, j].tobytes() == expected.tobytes()


async def test_same_etag_vary_accept_and_get_by_id(api: httpx.AsyncClient) -> None:
    request = _seed(method="picard")
    as_json = await api.post("/v1/predictions", json=request)
    as_csv = await api.post("/v1/predictions", json=request, headers=CSV)
    assert as_json.headers["etag"] == as_csv.headers["etag"]
    assert as_json.headers["vary"] == as_csv.headers["vary"] == "Accept"
    key = as_json.json()["id"]
    fetched = await api.get(f"/v1/predictions/{key}", headers=CSV, params={"angle_unit": "arcsec"})
    assert fetched.status_code == 200 and fetched.headers["etag"] == as_json.headers["etag"]
    assert fetched.headers["vary"] == "Accept"
    assert fetched.text.splitlines()[0].endswith("drift_angle_z_arcsec")
    assert (
        fetched.text
        == (
            await api.post(
                "/v1/predictions", json=request, params={"angle_unit": "arcsec"}, headers=CSV
            )
        ).text
    )
    not_modified = await api.get(
        f"/v1/predictions/{key}", headers={**CSV, "If-None-Match": as_json.headers["etag"]}
    )
    assert not_modified.status_code == 304 and not_modified.headers["vary"] == "Accept"


async def test_json_stays_si_whatever_the_unit_parameters(api: httpx.AsyncClient) -> None:
    request = _seed()
    plain = await api.post("/v1/predictions", json=request)
    with_units = await api.post(
        "/v1/predictions", json=request, params={"angle_unit": "arcsec", "rate_unit": "deg/h"}
    )
    assert with_units.headers["content-type"] == "application/json"
    assert with_units.content == plain.content


@pytest.mark.parametrize(
    ("accept", "csv_expected"),
    [
        ("*/*", False),
        ("application/json", False),
        ("text/csv", True),
        ("text/csv, */*;q=0.1", True),
        ("text/csv;q=0.5, application/json", False),
        ("application/json;q=0.2, text/csv", True),
    ],
)
async def test_accept_negotiation(api: httpx.AsyncClient, accept: str, csv_expected: bool) -> None:
    response = await api.post("/v1/predictions", json=_seed(), headers={"Accept": accept})
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv") is csv_expected


@pytest.mark.parametrize(
    ("param", "value"), [("angle_unit", "grad"), ("rate_unit", "deg/s"), ("angle_unit", "")]
)
async def test_bad_unit_parameter_is_422_at_the_query(
    api: httpx.AsyncClient, param: str, value: str
) -> None:
    response = await api.post("/v1/predictions", json=_seed(), params={param: value}, headers=CSV)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["query", param]
    key = (await api.post("/v1/predictions", json=_seed())).json()["id"]
    fetched = await api.get(f"/v1/predictions/{key}", params={param: value})
    assert fetched.status_code == 422
    assert fetched.json()["errors"][0]["loc"] == ["query", param]


async def test_output_include_leaves_parts_out(api: httpx.AsyncClient) -> None:
    full = (await api.post("/v1/predictions", json=_seed())).json()
    request = _seed()
    request["output"] = {**request["output"], "include": ["nu_rad_s", "drift_angle_rad"]}
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 200, response.text
    doc = response.json()
    assert doc["id"] != full["id"]  # part of the cache key
    for absent in (
        "omega_platform_rad_s",
        "omega_inertial_rad_s",
        "rotation_angle_rad",
        "intervals",
    ):
        assert absent not in doc
    assert doc["nu_rad_s"] == full["nu_rad_s"]
    assert doc["drift_angle_rad"] == full["drift_angle_rad"]
    assert len(response.content) < len((await api.post("/v1/predictions", json=_seed())).content)
    header, _ = _table((await api.post("/v1/predictions", json=request, headers=CSV)).text)
    assert header == [
        "t_s",
        "nu_rad_s",
        "drift_angle_x_rad",
        "drift_angle_y_rad",
        "drift_angle_z_rad",
    ]


async def test_output_include_everything_is_the_default(api: httpx.AsyncClient) -> None:
    full = await api.post("/v1/predictions", json=_seed())
    request = _seed()
    request["output"] = {
        **request["output"],
        "include": [
            "intervals",
            "nu_rad_s",
            "omega_platform_rad_s",
            "omega_inertial_rad_s",
            "rotation_angle_rad",
            "drift_angle_rad",
        ],
    }
    same = await api.post("/v1/predictions", json=request)
    assert same.json()["id"] == full.json()["id"] and same.content == full.content
    no_table = _seed()
    no_table["output"] = {
        **no_table["output"],
        "include": [
            "nu_rad_s",
            "omega_platform_rad_s",
            "omega_inertial_rad_s",
            "rotation_angle_rad",
            "drift_angle_rad",
        ],
    }
    doc = (await api.post("/v1/predictions", json=no_table)).json()
    assert "intervals" not in doc and doc["nu_rad_s"] == full.json()["nu_rad_s"]


async def test_output_include_unknown_part_is_422(api: httpx.AsyncClient) -> None:
    request = _seed()
    request["output"] = {**request["output"], "include": ["nu_deg_h"]}
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "output", "include", 0]
