"""``/v1/predictions/{id}/plot.svg`` and ``.png``: a cached prediction drawn (matplotlib, Agg)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query
from starlette.responses import Response

from app.deps import ServiceDep
from app.http.errors import ProblemException
from app.http.openapi import documented_problem
from app.http.security import require_api_key
from app.predictions import PredictionService
from app.render.csv_format import DisplayUnits
from app.render.plots import PlotFormat, render_plot
from app.routes.predictions import AngleUnitQuery, RateUnitQuery

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/predictions",
    tags=["predictions"],
    dependencies=[Depends(require_api_key("v1"))],
)

_MEDIA: dict[PlotFormat, str] = {"svg": "image/svg+xml", "png": "image/png"}

IdPath = Annotated[str, Path(description="Prediction id (SHA-256 hex) from predict_drift.")]
ReferenceQuery = Annotated[
    str | None,
    Query(
        description=(
            "Id of a second cached prediction drawn over this one, dashed (e.g. the same "
            "request with method numerical, to see both methods)."
        )
    ),
]


def _responses(fmt: PlotFormat) -> dict[int | str, dict[str, Any]]:
    return {
        200: {
            "description": f"The plot ({fmt.upper()}).",
            "content": {_MEDIA[fmt]: {"schema": {"type": "string", "format": "binary"}}},
        },
        401: documented_problem("An API key is required and was missing or wrong."),
        404: documented_problem("No prediction (or reference) with this id is cached."),
        422: documented_problem("Invalid parameters."),
    }


async def _plot(
    service: PredictionService,
    key: str,
    fmt: PlotFormat,
    units: DisplayUnits,
    reference: str | None,
) -> Response:
    hit = await service.lookup(key)
    if hit is None:
        raise ProblemException(404, "Not Found", "no cached prediction with this id")
    other: bytes | None = None
    if reference is not None:
        ref_hit = await service.lookup(reference)
        if ref_hit is None:
            raise ProblemException(404, "Not Found", "no cached prediction with the reference id")
        other = ref_hit.value
    image = await service.pool.run_in_thread(render_plot, hit.value, units, fmt, other)
    return Response(
        image,
        media_type=_MEDIA[fmt],
        headers={"Content-Disposition": f'inline; filename="prediction-{key[:12]}.{fmt}"'},
    )


@router.get(
    "/{id}/plot.svg",
    operation_id="plot_prediction_svg",
    summary="Plot a cached prediction (SVG)",
    response_class=Response,
    responses=_responses("svg"),
)
async def plot_svg(
    service: ServiceDep,
    id: IdPath,
    angle_unit: AngleUnitQuery = "rad",
    rate_unit: RateUnitQuery = "rad/s",
    reference: ReferenceQuery = None,
) -> Response:
    """nu(t), the platform-axis projections and the drift angles, in the units asked for."""
    return await _plot(service, id, "svg", DisplayUnits(angle_unit, rate_unit), reference)


@router.get(
    "/{id}/plot.png",
    operation_id="plot_prediction_png",
    summary="Plot a cached prediction (PNG)",
    response_class=Response,
    responses=_responses("png"),
)
async def plot_png(
    service: ServiceDep,
    id: IdPath,
    angle_unit: AngleUnitQuery = "rad",
    rate_unit: RateUnitQuery = "rad/s",
    reference: ReferenceQuery = None,
) -> Response:
    """The same plot as PNG (100 dpi, 900 x 750 pixels)."""
    return await _plot(service, id, "png", DisplayUnits(angle_unit, rate_unit), reference)
