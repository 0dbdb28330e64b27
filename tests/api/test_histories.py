"""CSV in: POST /v1/histories, then a prediction naming acceleration.history_id answers exactly
what the same samples sent inline answer (same id, same bytes)."""

from __future__ import annotations

import copy
from typing import Any

import httpx
import numpy as np
import pytest

from api_schemas import SEED_SCENARIO_REQUEST

pytestmark = pytest.mark.anyio

TEXT_CSV = {"Content-Type": "text/csv"}
# A bench-like history over the seed horizon (1000 s): at rest, then tilted and shaken a little.
T = np.linspace(0.0, 1000.0, 201)
A_N = 0.002 * np.sin(T / 37.0)
A_E = -0.0015 * np.cos(T / 53.0)
A_D = -1.0 + 1e-4 * np.sin(T / 11.0)


def _csv(header: str, t: np.ndarray, *columns: np.ndarray) -> str:
    lines = [header] + [
        ",".join(repr(float(v)) for v in row) for row in zip(t, *columns, strict=True)
    ]
    return "\n".join(lines) + "\n"


def _request(acceleration: dict[str, Any], **changes: Any) -> dict[str, Any]:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["acceleration"] = acceleration
    request.update(changes)
    return request


async def _upload(api: httpx.AsyncClient, text: str, **params: str) -> dict[str, Any]:
    response = await api.post("/v1/histories", content=text, headers=TEXT_CSV, params=params)
    assert response.status_code == 201, response.text
    body: dict[str, Any] = response.json()
    assert response.headers["location"] == f"/v1/histories/{body['id']}"
    return body


@pytest.mark.parametrize("interpolation", ["linear", "cubic", "previous"])
async def test_history_id_equals_the_same_samples_inline(
    api: httpx.AsyncClient, interpolation: str
) -> None:
    stored = await _upload(api, _csv("t_s,a_n_g,a_e_g,a_d_g", T, A_N, A_E, A_D))
    assert stored["samples"] == 201 and stored["unit"] == "g"
    assert stored["t_start_s"] == 0.0 and stored["t_end_s"] == 1000.0
    by_id = await api.post(
        "/v1/predictions",
        json=_request({"history_id": stored["id"], "interpolation": interpolation}),
    )
    assert by_id.status_code == 200, by_id.text
    inline = await api.post(
        "/v1/predictions",
        json=_request(
            {
                "t_s": T.tolist(),
                "a_n": A_N.tolist(),
                "a_e": A_E.tolist(),
                "a_d": A_D.tolist(),
                "unit": "g",
                "interpolation": interpolation,
            }
        ),
    )
    assert inline.status_code == 200
    assert inline.headers["x-cache"] == "hit"  # the very same key
    assert by_id.json()["id"] == inline.json()["id"]
    assert by_id.content == inline.content


async def test_unit_by_query_parameter_or_header_names(api: httpx.AsyncClient) -> None:
    si = (A_N * 9.80665, A_E * 9.80665, A_D * 9.80665)
    by_param = await _upload(api, _csv("t_s,a_n,a_e,a_d", T, *si), unit="m/s^2")
    by_name = await _upload(api, _csv("t_s,a_n_m_s2,a_e_m_s2,a_d_m_s2", T, *si))
    default = await _upload(api, _csv("t_s,a_n,a_e,a_d", T, *si))
    assert by_param["id"] == by_name["id"] == default["id"] and by_name["unit"] == "m/s^2"
    in_g = await _upload(api, _csv("t_s,a_n,a_e,a_d", T, A_N, A_E, A_D), unit="g")
    assert in_g["unit"] == "g" and in_g["id"] != default["id"]
    # Columns in another order, blank lines, comments, spaces and exponents are fine.
    shuffled = "# bench run 7\nA_D_G, t_s ,a_n_g,a_e_g\n\n" + "".join(
        f" {d!r},{t!r}, {n:.17e} ,{e!r}\n"
        for t, n, e, d in zip(T.tolist(), A_N.tolist(), A_E.tolist(), A_D.tolist(), strict=True)
    )
    assert (await _upload(api, shuffled))["id"] == in_g["id"]
    described = await api.get(f"/v1/histories/{in_g['id']}")
    assert described.status_code == 200 and described.json() == in_g


@pytest.mark.parametrize(
    ("text", "loc", "phrase"),
    [
        ("t,a_n,a_e,a_d\n0,0,0,-1\n1,0,0,-1\n", ["body", 1], "header"),
        ("t_s,a_n,a_e\n0,0,0\n1,0,0\n", ["body", 1], "3 columns"),
        (
            "t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,abc,0,-9.8\n2,0,0,-9.8\n",
            ["body", 3, "a_n"],
            "line 3, column a_n: 'abc' is not a number",
        ),
        ("t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,0,0,nan\n", ["body", 3, "a_d"], "not a finite"),
        ("t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,0,0\n", ["body", 3], "3 cells"),
        (
            "t_s,a_n,a_e,a_d\n0,0,0,-9.8\n2,0,0,-9.8\n\n2,0,0,-9.8\n",
            ["body", 5, "t_s"],
            "strictly increasing",
        ),
        (
            "t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,2e4,0,-9.8\n",
            ["body", 3, "a_n"],
            "line 3, column a_n: the N component is 20000 m/s^2 (2039.43 g)",
        ),
        (
            "t_s,a_n_g,a_e_g,a_d_g\n0,0,0,-1\n1,0,-1100,-1\n",
            ["body", 3, "a_e"],
            "(-1100 g) at t = 1 s, beyond +-10000 m/s^2 (1019.7 g)",
        ),
        ("t_s,a_n_g,a_e,a_d_g\n0,0,0,-1\n1,0,0,-1\n", ["body", 1], "same unit"),
        ("t_s,a_n,a_e,a_d\n0,0,0,-9.8\n", ["body"], "at least 2"),
        ("", ["body"], "no header"),
    ],
)
async def test_bad_csv_names_line_and_column(
    api: httpx.AsyncClient, text: str, loc: list[Any], phrase: str
) -> None:
    response = await api.post("/v1/histories", content=text, headers=TEXT_CSV)
    assert response.status_code == 422, response.text
    error = response.json()["errors"][0]
    assert error["loc"] == loc and phrase in error["msg"], error


async def test_unit_conflict_wrong_media_type_and_bad_unit(api: httpx.AsyncClient) -> None:
    text = _csv("t_s,a_n_g,a_e_g,a_d_g", T, A_N, A_E, A_D)
    conflict = await api.post(
        "/v1/histories", content=text, headers=TEXT_CSV, params={"unit": "m/s^2"}
    )
    assert conflict.status_code == 422 and "the unit parameter says" in conflict.text
    bad_unit = await api.post(
        "/v1/histories", content=text, headers=TEXT_CSV, params={"unit": "gal"}
    )
    assert bad_unit.status_code == 422 and bad_unit.json()["errors"][0]["loc"] == ["query", "unit"]
    as_json = await api.post(
        "/v1/histories", content=text, headers={"Content-Type": "application/json"}
    )
    assert as_json.status_code == 415
    not_utf8 = await api.post(
        "/v1/histories", content=b"t_s,a_n,a_e,a_d\n\xff\xfe\n", headers=TEXT_CSV
    )
    assert not_utf8.status_code == 422 and not_utf8.json()["errors"][0]["loc"] == ["body", 2]


async def test_bounded_like_bodies(small_api: httpx.AsyncClient) -> None:
    t = np.arange(51, dtype=np.float64)
    z = np.zeros(51)
    too_many = await small_api.post(
        "/v1/histories", content=_csv("t_s,a_n,a_e,a_d", t, z, z, z - 9.8), headers=TEXT_CSV
    )
    assert too_many.status_code == 422 and "at most 50" in too_many.text
    huge = "t_s,a_n,a_e,a_d\n" + "0,0,0,0\n" * 10_000  # 80 kB > 64 KiB
    too_large = await small_api.post("/v1/histories", content=huge, headers=TEXT_CSV)
    assert too_large.status_code == 413


async def test_unknown_or_malformed_history_id_is_422_at_the_field(
    api: httpx.AsyncClient,
) -> None:
    for history_id in ["0" * 64, "not-an-id"]:
        response = await api.post("/v1/predictions", json=_request({"history_id": history_id}))
        assert response.status_code == 422, response.text
        assert response.json()["errors"][0]["loc"] == ["body", "acceleration", "history_id"]
    missing = await api.get(f"/v1/histories/{'0' * 64}")
    assert missing.status_code == 404
    stored = await _upload(api, _csv("t_s,a_n_g,a_e_g,a_d_g", T, A_N, A_E, A_D))
    # Samples or a unit beside the id are refused, not merged.
    mixed = await api.post(
        "/v1/predictions", json=_request({"history_id": stored["id"], "unit": "m/s^2"})
    )
    assert mixed.status_code == 422
    assert mixed.json()["errors"][0]["loc"] == ["body", "acceleration", "unit"]


async def test_history_must_still_cover_the_horizon(api: httpx.AsyncClient) -> None:
    short = await _upload(api, _csv("t_s,a_n_g,a_e_g,a_d_g", T[:50], A_N[:50], A_E[:50], A_D[:50]))
    response = await api.post("/v1/predictions", json=_request({"history_id": short["id"]}))
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "acceleration", "t_s"]


async def test_digit_separators_and_other_charsets_are_refused(api: httpx.AsyncClient) -> None:
    good = "t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,0,0,-9.8\n"
    typo = good.replace("1,0,0,-9.8", "1,1_000,0,-9.8")
    response = await api.post(
        "/v1/histories", content=typo.encode(), headers={"content-type": "text/csv"}
    )
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"][-1] == "a_n"
    utf16 = await api.post(
        "/v1/histories",
        content=good.encode("utf-16"),
        headers={"content-type": "text/csv; charset=utf-16"},
    )
    assert utf16.status_code == 415
