"""The bench page at ``/``, its static assets, and ``/docs`` / ``/redoc`` served offline.

Everything the page and the documentation load comes from this app: the page's script and
style, uPlot (charts), Swagger UI and ReDoc are vendored under ``app/web/static/vendor`` (their
versions and licenses in ``app/web/static/vendor/VENDORED.md``). Nothing is fetched from another
host, so they work on a lab network with no internet.
"""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from starlette.responses import HTMLResponse, Response
from starlette.staticfiles import StaticFiles

from api_schemas import SEED_SCENARIO_REQUEST

__all__ = ["router", "mount_static", "WEB_DIR", "STATIC_PREFIX"]

WEB_DIR = Path(__file__).resolve().parents[1] / "web"
STATIC_PREFIX = "/static"
_VENDOR = f"{STATIC_PREFIX}/vendor"
_FAVICON = f"{STATIC_PREFIX}/favicon.svg"

router = APIRouter(include_in_schema=False)


def _page() -> bytes:
    template = (WEB_DIR / "index.html").read_text(encoding="utf-8")
    # The seed scenario goes into a JSON script element: "<" escaped so no "</script>" can close it.
    seed = json.dumps(SEED_SCENARIO_REQUEST).replace("<", "\\u003c")
    return template.replace("{{SEED_SCENARIO}}", seed).encode("utf-8")


_PAGE = _page()
_IDENTIFY_PAGE = (WEB_DIR / "identify.html").read_bytes()  # read once, as _PAGE is
_FAVICON_SVG = (WEB_DIR / "static" / "favicon.svg").read_bytes()
_NO_CACHE = {"Cache-Control": "no-cache"}


def mount_static(app: FastAPI) -> None:
    """Serve ``app/web/static`` under ``/static``."""
    app.mount(STATIC_PREFIX, StaticFiles(directory=WEB_DIR / "static"), name="static")


@router.get("/")
async def bench_page() -> Response:
    """The bench engineer's page: a form, Run, plots, the interval table, downloads."""
    return HTMLResponse(_PAGE, headers=_NO_CACHE)


@router.get("/identify")
async def identification_page() -> Response:
    """Identification: load bench readings (or simulate some), see the estimates with their
    standard errors and the combinations the data cannot see."""
    return HTMLResponse(_IDENTIFY_PAGE, headers=_NO_CACHE)


@router.get("/favicon.ico")
async def favicon() -> Response:
    """Browsers ask for it whatever the page says: the same icon as the page's."""
    return Response(_FAVICON_SVG, media_type="image/svg+xml")


@router.get("/docs")
async def swagger_ui() -> Response:
    """Swagger UI from the vendored bundle (try-it-out sends X-API-Key once authorized)."""
    return get_swagger_ui_html(
        openapi_url="/openapi.json",
        title="gyrodrift API (Swagger UI)",
        swagger_js_url=f"{_VENDOR}/swagger-ui/swagger-ui-bundle.js",
        swagger_css_url=f"{_VENDOR}/swagger-ui/swagger-ui.css",
        swagger_favicon_url=_FAVICON,
        swagger_ui_parameters={
            "validatorUrl": None,  # no call to validator.swagger.io
            "persistAuthorization": True,
            "tryItOutEnabled": True,
        },
    )


@router.get("/redoc")
async def redoc() -> Response:
    """ReDoc from the vendored standalone bundle, without Google Fonts."""
    return get_redoc_html(
        openapi_url="/openapi.json",
        title="gyrodrift API (ReDoc)",
        redoc_js_url=f"{_VENDOR}/redoc/redoc.standalone.js",
        redoc_favicon_url=_FAVICON,
        with_google_fonts=False,
    )
