"""Real-browser fixtures: the service on a local port, Debian's Chromium driven by Playwright.

The browser is the system package (``/usr/bin/chromium``, installed by
``scripts/ensure-chromium.sh``), never a downloaded build. Without it the tests skip, except in
CI (``CI=true``), where a missing browser is a failure. Every request to a host other than the
service is refused and recorded; console errors and page errors are recorded too.
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest

from tests import ci
from tests.e2e.conftest import start_server, stop_server

CHROMIUM = Path(os.environ.get("GYRODRIFT_TEST_CHROMIUM", "/usr/bin/chromium"))
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
ROOT = Path(__file__).resolve().parents[2]


def _require_browser() -> None:
    missing = None
    if not CHROMIUM.exists():
        missing = f"{CHROMIUM} is missing (run scripts/ensure-chromium.sh)"
    else:
        try:
            import playwright.async_api  # noqa: F401
        except ImportError:
            missing = "the playwright package is missing (pip install -e '.[test]')"
    if missing is not None:
        ci.missing(f"browser tests need Chromium: {missing}")


@pytest.fixture(scope="session")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="session")
def server() -> Iterator[str]:
    """``python -m uvicorn app.main:app`` on a free local port (computing in threads)."""
    yield from _serve({}, "the page tests")


BENCH_KEY = "bench-key"


@pytest.fixture(scope="session")
def keyed_server() -> Iterator[str]:
    """The same, configured with the API key ``BENCH_KEY`` (so /docs must send it)."""
    yield from _serve({"GYRODRIFT_API_KEYS": BENCH_KEY}, "the keyed /docs tests")


def _serve(extra_env: dict[str, str], what: str) -> Iterator[str]:
    """One of the e2e tests' servers (``tests.e2e.conftest.start_server``), computing in threads,
    with no Redis and no key unless ``extra_env`` sets one."""
    _require_browser()
    ARTIFACTS.mkdir(exist_ok=True)
    env = {
        "GYRODRIFT_COMPUTE_PROCESSES": "0",
        "GYRODRIFT_REDIS_URL": "",
        "GYRODRIFT_API_KEYS": "",
    } | extra_env
    try:
        server = start_server(env)
    except RuntimeError as exc:
        pytest.fail(f"the server for {what} did not start: {exc}")
    try:
        yield server.base_url
    finally:
        stop_server(server)


@dataclass
class Watch:
    """What a page did that it should not: requests elsewhere, console errors, page errors."""

    foreign: list[str] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)

    def assert_clean(self) -> None:
        assert self.foreign == [], f"requests to other hosts: {self.foreign}"
        assert self.console_errors == [], f"console errors: {self.console_errors}"
        assert self.page_errors == [], f"page errors: {self.page_errors}"


@pytest.fixture(scope="session")
async def browser(anyio_backend: str) -> AsyncIterator[Any]:
    _require_browser()
    from playwright.async_api import async_playwright

    async with async_playwright() as p:
        b = await p.chromium.launch(
            executable_path=str(CHROMIUM),
            headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"],
        )
        try:
            yield b
        finally:
            await b.close()


@pytest.fixture
async def page(browser: Any, server: str) -> AsyncIterator[tuple[Any, Watch]]:
    """A fresh page in its own context, cut off from every host but the service."""
    async for opened in _page(browser, server):
        yield opened


@pytest.fixture
async def keyed_page(browser: Any, keyed_server: str) -> AsyncIterator[tuple[Any, Watch]]:
    """The same on the server that requires the API key ``BENCH_KEY``."""
    async for opened in _page(browser, keyed_server):
        yield opened


async def _page(browser: Any, server: str) -> AsyncIterator[tuple[Any, Watch]]:
    ARTIFACTS.mkdir(exist_ok=True)
    context = await browser.new_context(
        base_url=server, accept_downloads=True, viewport={"width": 1360, "height": 1000}
    )
    watch = Watch()
    local = urlsplit(server).netloc

    async def only_local(route: Any) -> None:
        url = route.request.url
        if urlsplit(url).netloc == local or url.startswith(("data:", "blob:")):
            await route.continue_()
        else:
            watch.foreign.append(url)
            await route.abort("blockedbyclient")

    await context.route("**/*", only_local)
    pg = await context.new_page()
    pg.on("console", lambda m: watch.console_errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: watch.page_errors.append(str(e)))
    try:
        yield pg, watch
    finally:
        await context.close()
