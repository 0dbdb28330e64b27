"""The contract of ``POST /v1/histories``: an acceleration history uploaded as CSV, parsed and
validated at the edge, and the ``StoredHistory`` document that describes one.

The CSV has a header ``t_s,a_n,a_e,a_d`` (the unit in the header names, ``a_n_g`` /
``a_n_m_s2``, or as a query parameter); the samples are kept exactly as parsed and in the unit
given. How they are stored and named by ``history_id`` is the app's (``app.histories``).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

import core
from api_schemas.errors import FieldError, InvalidRequest
from api_schemas.units import M_S2_PER_ACCELERATION_UNIT, AccelerationUnit
from core.arrays import FloatArray

__all__ = ["ParsedHistory", "parse_history_csv", "StoredHistory"]

_COLUMNS = ("t_s", "a_n", "a_e", "a_d")
_UNIT_SUFFIXES: dict[str, AccelerationUnit] = {"_g": "g", "_m_s2": "m/s^2"}


@dataclass(frozen=True)
class ParsedHistory:
    """Samples as uploaded: times (s) and the three components in ``unit``."""

    t_s: FloatArray
    a: FloatArray
    """Shape (n, 3): a_n, a_e, a_d."""
    unit: AccelerationUnit

    @property
    def samples(self) -> int:
        return int(self.t_s.size)

    def summary(self, history_id: str) -> dict[str, Any]:
        return {
            "id": history_id,
            "samples": self.samples,
            "t_start_s": float(self.t_s[0]),
            "t_end_s": float(self.t_s[-1]),
            "unit": self.unit,
        }


def _error(line: int | None, column: str | None, msg: str, type_: str) -> InvalidRequest:
    loc: tuple[str | int, ...] = ("body",)
    where = []
    if line is not None:
        loc = (*loc, line)
        where.append(f"line {line}")
    if column is not None:
        loc = (*loc, column)
        where.append(f"column {column}")
    prefix = ", ".join(where)
    return InvalidRequest([FieldError(loc, f"{prefix}: {msg}" if prefix else msg, type_)])


def _data_lines(text: str) -> list[tuple[int, str]]:
    """(1-based line number, line) of every line that is not blank or a ``#`` comment."""
    return [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def _header(
    line_number: int, line: str, unit_param: AccelerationUnit | None
) -> tuple[list[int], AccelerationUnit]:
    """The position of t_s, a_n, a_e, a_d among the header's columns, and the unit."""
    names = [name.strip().lower() for name in line.split(",")]
    expected = "t_s,a_n,a_e,a_d (optionally a_n_g,... or a_n_m_s2,... for the unit)"
    if len(names) != 4:
        raise _error(
            line_number,
            None,
            f"the header has {len(names)} columns; expected {expected}",
            "csv_header",
        )
    units: set[AccelerationUnit] = set()
    canonical: list[str] = []
    for name in names:
        base = name
        for suffix, suffix_unit in _UNIT_SUFFIXES.items():
            if name.startswith("a_") and name.endswith(suffix):
                base = name.removesuffix(suffix)
                units.add(suffix_unit)
        canonical.append(base)
    if sorted(canonical) != sorted(_COLUMNS):
        raise _error(
            line_number,
            None,
            f"the header is {line.strip()[:80]!r}; expected {expected}",
            "csv_header",
        )
    suffixed = sum(1 for n in names if n != "t_s" and n not in _COLUMNS)
    if len(units) > 1 or suffixed not in (0, 3):
        raise _error(
            line_number,
            None,
            "give the same unit suffix on a_n, a_e and a_d (or none)",
            "csv_header",
        )
    unit: AccelerationUnit = units.pop() if units else (unit_param or "m/s^2")
    if unit_param is not None and unit_param != unit:
        raise _error(
            line_number,
            None,
            f"the header says {unit} but the unit parameter says {unit_param}",
            "csv_unit",
        )
    return [canonical.index(c) for c in _COLUMNS], unit


def _slow_scan(rows: list[tuple[int, str]], order: list[int]) -> FloatArray:
    """Parse row by row, for the exact line and column of the first bad cell."""
    out = np.empty((len(rows), 4), dtype=np.float64)
    for i, (number, line) in enumerate(rows):
        cells = line.split(",")
        if len(cells) != 4:
            raise _error(number, None, f"{len(cells)} cells; expected 4", "csv_cells")
        for j, position in enumerate(order):
            cell = cells[position].strip()
            try:
                if "_" in cell:  # Python's float() takes 1_000: a typo or a separator, here
                    raise ValueError(cell)
                value = float(cell)
            except ValueError:
                raise _error(
                    number, _COLUMNS[j], f"{cell[:40]!r} is not a number", "csv_number"
                ) from None
            if not math.isfinite(value):
                raise _error(
                    number, _COLUMNS[j], f"{cell[:40]!r} is not a finite number", "csv_number"
                )
            out[i, j] = value
    return out


def parse_history_csv(
    data: bytes, unit_param: AccelerationUnit | None, max_samples: int
) -> ParsedHistory:
    """Samples from a CSV body; ``InvalidRequest`` naming the line and the column otherwise.

    Blank lines and lines starting with ``#`` are skipped; cells are decimal numbers (finite).
    CPU-bound for large bodies (numpy's parser, then checks): run it in a thread.
    """
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise _error(line, None, "the body is not UTF-8 text", "csv_encoding") from None
    lines = _data_lines(text)
    if not lines:
        raise _error(None, None, "the body holds no header (t_s,a_n,a_e,a_d)", "csv_header")
    order, unit = _header(*lines[0], unit_param)
    rows = lines[1:]
    if len(rows) < 2:
        raise _error(None, None, f"{len(rows)} samples; at least 2 needed", "csv_too_short")
    if len(rows) > max_samples:
        raise _error(None, None, f"{len(rows)} samples; at most {max_samples} allowed", "too_long")
    values: FloatArray | None = None
    body = "\n".join(line for _, line in rows)
    try:
        if "_" in body:  # digit separators are not numbers here: the slow scan says where
            raise ValueError("_")
        parsed = np.loadtxt(
            io.StringIO(body),
            delimiter=",",
            dtype=np.float64,
            ndmin=2,
            encoding=None,
        )
        if parsed.shape == (len(rows), 4) and np.isfinite(parsed).all():
            values = parsed[:, order]
    except ValueError:
        values = None
    if values is None:  # something is wrong: find exactly what and where
        values = _slow_scan(rows, order)
    t = np.ascontiguousarray(values[:, 0])
    a = np.ascontiguousarray(values[:, 1:])
    # The core owns the preconditions on samples (order, range); its index is a data row.
    samples = core.SpecificForceHistory(t, a * M_S2_PER_ACCELERATION_UNIT[unit], "linear")
    try:
        core.check_history(samples)
    except core.InputError as exc:
        at = rows[exc.index][0] if exc.index is not None else None
        column = None
        if exc.parameter == "history.t_s":
            column = "t_s"
        elif exc.parameter == "history.specific_force_ned_m_s2" and exc.index is not None:
            column = _COLUMNS[1 + int(np.argmax(np.abs(a[exc.index])))]  # the cell at fault
        raise _error(at, column, exc.message, exc.kind) from None
    return ParsedHistory(t, a, unit)


class StoredHistory(BaseModel):
    """An uploaded history: name it in a prediction as ``acceleration.history_id``."""

    id: str = Field(description="SHA-256 (hex) of the unit and samples: the history_id.")
    samples: int = Field(description="Number of samples.")
    t_start_s: float = Field(description="First sample time, s.")
    t_end_s: float = Field(description="Last sample time, s.")
    unit: AccelerationUnit = Field(description="Unit of the components, as uploaded.")
