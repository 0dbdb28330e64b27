"""Display units and the CSV representation of a ``Prediction`` document.

The CSV is made from the JSON document (the cached bytes), never recomputed: one row per output
time, one column per series component, each column named with its unit (``t_s``,
``nu_rad_s``, ``drift_angle_x_arcsec``...). Values are the document's float64 numbers times the
unit factor (exactly 1.0 for SI, so SI columns are the JSON numbers themselves), each written as
its shortest round-trip decimal (orjson's float formatting, as in the JSON): parsing a cell gives
back the same float64 to the last bit.

The interval table is not in the CSV (it has one row per interval, not per output time): it is
in the JSON document.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import orjson

from api_schemas.units import RateUnit
from core.arrays import FloatArray

__all__ = [
    "AngleUnit",
    "RateUnit",  # re-exported: the routes take display units from here
    "DisplayUnits",
    "ANGLE_FACTORS",
    "RATE_FACTORS",
    "CSV_MEDIA_TYPE",
    "prediction_columns",
    "prediction_csv",
    "wants_csv",
]

AngleUnit = Literal["rad", "deg", "arcmin", "arcsec"]
"""Display units of angles (the request's rate units are ``api_schemas.units.RateUnit``)."""
CSV_MEDIA_TYPE = "text/csv"

ANGLE_FACTORS: dict[str, float] = {
    "rad": 1.0,
    "deg": 180.0 / math.pi,
    "arcmin": 180.0 * 60.0 / math.pi,
    "arcsec": 180.0 * 3600.0 / math.pi,
}
"""Display unit per radian: a value in rad times the factor is the value in the unit."""
RATE_FACTORS: dict[str, float] = {
    "rad/s": 1.0,
    "deg/h": 180.0 * 3600.0 / math.pi,
}
"""Display unit per rad/s (the inverse of ``api_schemas.units.RAD_S_PER_RATE_UNIT``, written as
the exact product so that deg/h columns are the SI values times one rounded factor)."""
_RATE_SUFFIX = {"rad/s": "rad_s", "deg/h": "deg_h"}


@dataclass(frozen=True)
class DisplayUnits:
    """The units a client asked to see angles and rates in (SI by default)."""

    angle: AngleUnit = "rad"
    rate: RateUnit = "rad/s"

    @property
    def angle_factor(self) -> float:
        return ANGLE_FACTORS[self.angle]

    @property
    def rate_factor(self) -> float:
        return RATE_FACTORS[self.rate]

    @property
    def angle_suffix(self) -> str:
        return self.angle  # the unit names are valid column suffixes as they are

    @property
    def rate_suffix(self) -> str:
        return _RATE_SUFFIX[self.rate]


def _column(values: Any, factor: float) -> FloatArray:
    array = np.asarray(values, dtype=np.float64)
    return array if factor == 1.0 else array * factor


def prediction_columns(
    document: dict[str, Any], units: DisplayUnits
) -> list[tuple[str, FloatArray]]:
    """The document's series as named columns in ``units`` (parts it does not hold left out)."""
    r, a = units.rate_suffix, units.angle_suffix
    columns: list[tuple[str, FloatArray]] = [("t_s", _column(document["t_s"], 1.0))]
    if document.get("nu_rad_s") is not None:
        columns.append((f"nu_{r}", _column(document["nu_rad_s"], units.rate_factor)))
    for part in ("omega_platform", "omega_inertial"):
        series = document.get(f"{part}_rad_s")
        if series is not None:
            for axis in "xyz":
                columns.append((f"{part}_{axis}_{r}", _column(series[axis], units.rate_factor)))
    if document.get("rotation_angle_rad") is not None:
        columns.append(
            (f"rotation_angle_{a}", _column(document["rotation_angle_rad"], units.angle_factor))
        )
    drift = document.get("drift_angle_rad")
    if drift is not None:
        for axis in "xyz":
            columns.append((f"drift_angle_{axis}_{a}", _column(drift[axis], units.angle_factor)))
    return columns


def _cells(values: FloatArray) -> list[bytes]:
    # orjson writes each float64 as its shortest round-trip decimal (as in the JSON document).
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)
    return text[1:-1].split(b",") if values.size else []


def prediction_csv(document: bytes, units: DisplayUnits) -> bytes:
    """The CSV of a ``Prediction`` document (JSON bytes): a header row, then one row per time.

    CPU-bound for large documents (about a second per 1e6 rows): run it in a thread.
    """
    columns = prediction_columns(orjson.loads(document), units)
    header = ",".join(name for name, _ in columns).encode("ascii")
    cells = [_cells(values) for _, values in columns]
    rows = [b",".join(row) for row in zip(*cells, strict=True)]
    return b"\n".join([header, *rows]) + b"\n"


def _quality(params: list[str]) -> float:
    for param in params:
        name, _, value = param.partition("=")
        if name.strip().lower() == "q":
            try:
                return float(value.strip())
            except ValueError:
                return 0.0
    return 1.0


def wants_csv(accept: str | None) -> bool:
    """Whether an ``Accept`` header prefers ``text/csv`` to JSON (JSON wins ties and ``*/*``)."""
    if not accept:
        return False
    csv_q = json_q = -1.0
    for item in accept.split(","):
        media, *params = item.split(";")
        media = media.strip().lower()
        q = _quality(params)
        if media == CSV_MEDIA_TYPE:
            csv_q = max(csv_q, q)
        elif media in ("application/json", "application/*", "*/*"):
            json_q = max(json_q, q)
    return csv_q > 0.0 and csv_q > json_q
