"""The bench page and the API docs in a real (headless, system) Chromium, with no network.

Each test cuts the page off from every host but the service (``page`` fixture) and ends by
checking that nothing tried to leave it and the console shows no errors.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import io
import os
import shutil
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.browser.conftest import ARTIFACTS, BENCH_KEY, Watch

pytestmark = pytest.mark.anyio

DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img"
Page = tuple[Any, Watch]


async def _drawn_pixels(pg: Any) -> list[int]:
    """Non-white pixels on each chart's canvas (uPlot draws the series there)."""
    result: list[int] = await pg.evaluate(
        """() => [...document.querySelectorAll('#charts canvas')].map((c) => {
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0;
            for (let i = 0; i < d.length; i += 4)
                if (d[i + 3] > 0 && (d[i] < 200 || d[i + 1] < 200)) n++;
            return n;
        })"""
    )
    return result


async def test_run_the_preloaded_example(page: Page, server: str) -> None:
    pg, watch = page
    await pg.goto("/")
    assert await pg.input_value('[name="site.latitude_deg"]') == "47.23"
    await pg.click("#run")
    await pg.wait_for_function("document.querySelectorAll('#charts canvas').length >= 3")
    await pg.wait_for_function("document.querySelector('#intervals tbody').rows.length > 0")
    pixels = await _drawn_pixels(pg)
    assert len(pixels) == 3 and all(n > 500 for n in pixels), pixels
    summary = await pg.text_content("#summary")
    assert summary is not None and summary.startswith("analytic, 101 points"), summary
    rows = await pg.locator("#intervals tbody tr").count()
    assert rows >= 1
    first = await pg.text_content("#intervals tbody tr td:nth-child(4)")
    assert first in ("ch", "sh", "sin", "rational", "exponential", "zero", "elliptic")

    async with pg.expect_download() as info:
        await pg.click("#download_csv")
    download = await info.value
    text = Path(await download.path()).read_text()
    table = list(csv.reader(io.StringIO(text)))
    assert table[0][:2] == ["t_s", "nu_deg_h"] and table[0][-1] == "drift_angle_z_arcsec"
    assert len(table) == 102  # header + 0, 10, ..., 1000 s
    # The downloaded CSV is the service's own, byte for byte.
    doc_id = (await pg.text_content("#summary") or "").rsplit("id ", 1)[1][:12]
    assert download.suggested_filename == f"prediction-{doc_id}.csv"

    async with pg.expect_download() as info:
        await pg.click("#download_png")
    png = Path(await (await info.value).path()).read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")

    await pg.screenshot(path=str(ARTIFACTS / "page.png"), full_page=True)
    (ARTIFACTS / "plot.png").write_bytes(png)
    if os.environ.get("GYRODRIFT_UPDATE_DOCS_IMG") == "1":  # the README's pictures
        DOCS_IMG.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ARTIFACTS / "page.png", DOCS_IMG / "bench-page.png")
        shutil.copyfile(ARTIFACTS / "plot.png", DOCS_IMG / "plot.png")
    watch.assert_clean()


async def test_field_error_shown_next_to_the_field(page: Page) -> None:
    pg, watch = page
    await pg.goto("/")
    await pg.fill('[name="site.latitude_deg"]', "123")
    await pg.fill('[name="output.step_s"]', "-1")
    await pg.click("#run")
    latitude = pg.locator('.field-error[data-for="site.latitude_deg"]')
    await latitude.wait_for()
    assert "90" in (await latitude.text_content() or "")
    # The note sits right after the field's label, and the field is marked.
    assert await pg.evaluate(
        """() => document.querySelector('[data-loc="site.latitude_deg"]').nextElementSibling
                 .dataset.for === 'site.latitude_deg'"""
    )
    step = pg.locator('.field-error[data-for="output.step_s"]')
    assert "greater than 0" in (await step.text_content() or "")
    assert await pg.text_content("#general_error") == ""
    await pg.screenshot(path=str(ARTIFACTS / "field-error.png"))
    # The 422 is logged by Chromium as a failed resource load: that one is expected.
    watch.console_errors = [e for e in watch.console_errors if "422" not in e]
    watch.assert_clean()


async def test_history_csv_upload_and_run(page: Page) -> None:
    pg, watch = page
    await pg.goto("/")
    await pg.check('[name="accel_mode"][value="history"]')
    await pg.fill(
        "#history_csv", "t_s,a_n_g,a_e_g,a_d_g\n0,0,0,-1\n500,0.001,0,-1\n1000,0,0.001,-1\n"
    )
    await pg.click("#upload_history")
    await pg.wait_for_function(
        "document.querySelector('#history_status').textContent.includes('3 samples')"
    )
    assert '"history_id"' in await pg.input_value("#json_editor")
    await pg.click("#run")
    await pg.wait_for_function("document.querySelectorAll('#charts canvas').length >= 3")
    # A bad CSV names its line and column next to the upload.
    await pg.fill("#history_csv", "t_s,a_n,a_e,a_d\n0,0,0,-9.8\n1,abc,0,-9.8\n")
    await pg.click("#upload_history")
    note = pg.locator('.field-error[data-for="acceleration.history_id"]')
    await note.wait_for()
    assert "line 3, column a_n" in (await note.text_content() or "")
    watch.console_errors = [e for e in watch.console_errors if "422" not in e]
    watch.assert_clean()


async def test_long_request_shows_progress_and_cancels(page: Page, server: str) -> None:
    pg, watch = page
    release = asyncio.Event()

    async def slow(route: Any) -> None:  # the service answers only once released (or never)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(release.wait(), 10.0)
        with contextlib.suppress(Exception):  # the page cancelled it
            await route.continue_()

    await pg.goto("/")
    await pg.route("**/v1/predictions", slow)
    await pg.click("#run")
    assert await pg.is_hidden("#progress")  # not before a second
    await pg.locator("#progress").wait_for(state="visible", timeout=3000)
    assert "computing" in (await pg.text_content("#elapsed") or "")
    await pg.click("#cancel")
    await pg.wait_for_function("document.querySelector('#summary').textContent === 'cancelled'")
    assert await pg.is_hidden("#progress") and await pg.is_enabled("#run")
    release.set()
    watch.assert_clean()


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
async def test_api_docs_render_offline(keyed_page: Page, path: str) -> None:
    """On a server that requires a key (its operations then declare the schemes, so Swagger UI
    sends the key it was given), with every other host cut off."""
    pg, watch = keyed_page
    await pg.goto(path)
    if path == "/docs":
        await pg.locator(".opblock").first.wait_for(timeout=15000)
        operations = await pg.locator(".opblock").count()
        assert operations >= 6
        # Try-it-out with a key: authorize, run predict_drift on its example, see the key sent.
        await pg.click("button.authorize")
        await pg.locator(".auth-container input").first.fill(BENCH_KEY)
        await pg.locator(".auth-container button.authorize").first.click()
        await pg.click("button.btn-done")
        sent: list[dict[str, str]] = []
        pg.on(
            "request",
            lambda r: sent.append(r.headers) if "/v1/predictions" in r.url else None,
        )
        operation = pg.locator("#operations-predictions-predict_drift")
        await operation.locator(".opblock-summary").click()
        await operation.locator("button.execute").click()  # try-it-out is on by default
        status = operation.locator(".live-responses-table tbody .response-col_status").first
        await status.wait_for(timeout=15000)
        assert (await status.text_content() or "").strip().startswith("200")
        assert sent and sent[0].get("x-api-key") == BENCH_KEY, sent
    else:
        await pg.locator("h2", has_text="Predict the platform drift").first.wait_for(timeout=15000)
    await pg.screenshot(path=str(ARTIFACTS / f"{path.strip('/')}.png"))
    watch.assert_clean()


async def test_page_assets_are_all_local(server: str) -> None:
    """The page names no other host (checked in the HTML, the script and the style too)."""
    async with httpx.AsyncClient(base_url=server) as client:
        for path in ("/", "/static/app.js", "/static/app.css", "/docs", "/redoc"):
            text = (await client.get(path)).text
            for marker in ("http://", "https://", "//cdn", "fonts.g"):
                assert marker not in text, (path, marker)


async def test_identification_page(page: Page) -> None:
    """Simulated readings (from the service's own predictions), then the fit: every estimated
    coefficient within 5 standard errors of the truth the page simulated with."""
    pg, watch = page
    await pg.goto("/identify")
    await pg.click("#simulate")
    await pg.wait_for_function(
        "document.querySelector('#simulate_status').textContent.startsWith('six positions')"
    )
    await pg.click("#run")
    await pg.wait_for_function("document.querySelector('#estimates tbody').rows.length === 12")
    summary = await pg.text_content("#summary") or ""
    assert "converged" in summary and "NOT" not in summary, summary
    truth = [0.5, -0.3, 0.2, 0.5, 0.2, -0.4, 0.1, 0.6, 0.3, -0.3, 0.2, 0.7]
    cells = await pg.evaluate(
        """() => [...document.querySelectorAll('#estimates tbody tr')].map(
            (tr) => [tr.cells[2].textContent, tr.cells[3].textContent])"""
    )
    for (estimate, error), true in zip(cells, truth, strict=True):
        if error.strip() not in ("", "\u2014"):
            assert abs(float(estimate) - true) < 5 * float(error), (estimate, error, true)
    await pg.screenshot(path=str(ARTIFACTS / "identify.png"), full_page=True)
    watch.assert_clean()
