"""Plots: GET /v1/predictions/{id}/plot.svg and .png for each method and for compare."""

from __future__ import annotations

import copy
import struct
import xml.etree.ElementTree as ET
from typing import Any

import httpx
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from app.render.csv_format import DisplayUnits
from app.render.plots import MAX_PLOT_BUCKETS, render_plot

pytestmark = pytest.mark.anyio

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _seed(**changes: Any) -> dict[str, Any]:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request.update(changes)
    return request


async def _id(api: httpx.AsyncClient, request: dict[str, Any]) -> str:
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 200, response.text
    key: str = response.json()["id"]
    return key


def _svg_paths(svg: bytes) -> ET.Element:
    root = ET.fromstring(svg)
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    return root


@pytest.mark.parametrize(
    "changes",
    [
        {"method": "analytic"},
        {"method": "numerical"},
        {"method": "picard"},
        {"method": "analytic", "compare": True},
        {"method": "auto", "output": {"t_end_s": 1000.0, "step_s": 0.25}},  # 4001 points
    ],
    ids=["analytic", "numerical", "picard", "compare", "many-points"],
)
async def test_svg_and_png_for_each_method(api: httpx.AsyncClient, changes: dict[str, Any]) -> None:
    key = await _id(api, _seed(**changes))
    params = {"angle_unit": "arcsec", "rate_unit": "deg/h"}
    svg = await api.get(f"/v1/predictions/{key}/plot.svg", params=params)
    assert svg.status_code == 200 and svg.headers["content-type"] == "image/svg+xml"
    root = _svg_paths(svg.content)
    assert len(root.findall(".//{http://www.w3.org/2000/svg}path")) > 50
    # Self-contained: nothing linked (fonts drawn as paths; the http names are XML namespaces).
    for link in (b'href="http', b"url(http", b"@import", b"<image", b"@font-face"):
        assert link not in svg.content
    png = await api.get(f"/v1/predictions/{key}/plot.png", params=params)
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content.startswith(PNG_SIGNATURE)
    width, height = struct.unpack(">II", png.content[16:24])
    assert (width, height) == (900, 750)


async def test_compare_overlays_a_reference(api: httpx.AsyncClient) -> None:
    key = await _id(api, _seed(compare=True))
    reference = await _id(api, _seed(method="numerical"))
    alone = await api.get(f"/v1/predictions/{key}/plot.svg")
    overlaid = await api.get(f"/v1/predictions/{key}/plot.svg", params={"reference": reference})
    assert overlaid.status_code == 200
    count = lambda r: len(_svg_paths(r.content).findall(".//{http://www.w3.org/2000/svg}path"))  # noqa: E731
    assert count(overlaid) > count(alone)  # seven more curves (dashed) and their legend
    missing = await api.get(f"/v1/predictions/{key}/plot.png", params={"reference": "0" * 64})
    assert missing.status_code == 404


async def test_units_change_the_plot_and_bad_units_are_422(api: httpx.AsyncClient) -> None:
    key = await _id(api, _seed())
    si = await api.get(f"/v1/predictions/{key}/plot.svg")
    arcsec = await api.get(f"/v1/predictions/{key}/plot.svg", params={"angle_unit": "arcsec"})
    assert si.content != arcsec.content
    again = await api.get(f"/v1/predictions/{key}/plot.svg")
    assert again.content == si.content  # deterministic bytes
    bad = await api.get(f"/v1/predictions/{key}/plot.png", params={"rate_unit": "rpm"})
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"] == ["query", "rate_unit"]
    unknown = await api.get(f"/v1/predictions/{'0' * 64}/plot.svg")
    assert unknown.status_code == 404


async def test_documents_with_parts_left_out_still_plot(api: httpx.AsyncClient) -> None:
    request = _seed()
    request["output"] = {**request["output"], "include": ["nu_rad_s"]}
    key = await _id(api, request)
    png = await api.get(f"/v1/predictions/{key}/plot.png")
    assert png.status_code == 200 and png.content.startswith(PNG_SIGNATURE)


def test_long_series_are_reduced_keeping_extremes() -> None:
    import orjson

    n = 50_001
    t = [i * 0.1 for i in range(n)]
    spike = [0.0] * n
    spike[12_345] = 7.0  # one sample: it must survive the reduction
    series = {"x": spike, "y": spike, "z": spike}
    doc = {
        "id": "f" * 64,
        "method": "picard",
        "t_s": t,
        "nu_rad_s": spike,
        "omega_platform_rad_s": series,
        "drift_angle_rad": series,
        "intervals": [],
    }
    svg = render_plot(orjson.dumps(doc), DisplayUnits(), "svg")
    assert len(svg) < 4 * MAX_PLOT_BUCKETS * 3 * 3 * 40  # bounded, not 50k points a curve
    import numpy as np

    from app.render.plots import _reduce  # the reduction itself keeps the spike

    tt, yy = _reduce(np.asarray(t), np.asarray(spike))
    assert tt.size <= 2 * MAX_PLOT_BUCKETS and yy.max() == 7.0
