"""Uploaded acceleration histories: CSV in, a compact stored form, and ``history_id`` resolution.

``POST /v1/histories`` takes a CSV (header ``t_s,a_n,a_e,a_d``; the unit in the header names,
``a_n_g`` / ``a_n_m_s2``, or as a query parameter) and keeps the samples, exactly as parsed and
in the unit given, in the same cache layers as the predictions (memory, and Redis when
configured) under ``history-<id>``, a key no prediction can have. The id is the SHA-256 of the
unit and the samples' float64 bytes: the same samples uploaded twice get the same id.

A prediction naming ``"acceleration": {"history_id": ..., "interpolation": ...}`` has the id
replaced by the stored samples (with their unit) before it is parsed, so it is validated,
keyed and computed exactly as the same samples sent inline: same checks, same prediction id.

The stored value is framed like a prediction document (``{"id":"history-<id>",...}``), which
is what the shared layer checks before it answers a value; the samples travel as base64 of
little-endian float64 (t, a_n, a_e, a_d), 10.7 bytes a number against about 20 in JSON.
"""

from __future__ import annotations

import base64
import hashlib
import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

import core
from api_schemas import InvalidRequest
from api_schemas.errors import FieldError
from api_schemas.units import M_S2_PER_ACCELERATION_UNIT, AccelerationUnit
from app.cache.tiered import TieredCache, is_key
from app.compute.pool import WorkPool
from app.http.body import ReceivedBody
from core.arrays import FloatArray

__all__ = [
    "ParsedHistory",
    "parse_history_csv",
    "encode_history",
    "decode_history",
    "history_key",
    "inline_history_ids",
    "named_history_ids",
    "resolve_history_ids",
    "stored_history",
    "HISTORY_KEY_PREFIX",
]

HISTORY_KEY_PREFIX = "history-"
_COLUMNS = ("t_s", "a_n", "a_e", "a_d")
_UNIT_SUFFIXES: dict[str, AccelerationUnit] = {"_g": "g", "_m_s2": "m/s^2"}
_HISTORY_ID = b'"history_id"'
_BY_ID_FIELDS = frozenset({"history_id", "interpolation"})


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


def _payload(history: ParsedHistory) -> bytes:
    stacked = np.concatenate([history.t_s, history.a[:, 0], history.a[:, 1], history.a[:, 2]])
    return np.ascontiguousarray(stacked, dtype="<f8").tobytes()


def history_key(history_id: str) -> str:
    """The cache key of a history (never a prediction id: those are bare hex)."""
    return HISTORY_KEY_PREFIX + history_id


def encode_history(history: ParsedHistory) -> tuple[str, bytes]:
    """The id of ``history`` and the bytes stored under ``history_key(id)``."""
    payload = _payload(history)
    history_id = hashlib.sha256(history.unit.encode("ascii") + b"\0" + payload).hexdigest()
    document = {
        "id": history_key(history_id),
        "unit": history.unit,
        "samples": history.samples,
        "float64le": base64.b64encode(payload).decode("ascii"),
    }
    return history_id, orjson.dumps(document)


def decode_history(value: bytes) -> ParsedHistory:
    """The samples stored by ``encode_history``."""
    document = orjson.loads(value)
    n = int(document["samples"])
    stacked = np.frombuffer(base64.b64decode(document["float64le"]), dtype="<f8")
    if stacked.size != 4 * n:
        raise ValueError("stored history of the wrong size")
    columns = stacked.astype(np.float64).reshape(4, n)
    return ParsedHistory(columns[0].copy(), columns[1:].T.copy(), document["unit"])


async def stored_history(cache: TieredCache, history_id: str) -> bytes | None:
    """The stored value of a history id, or ``None`` (not an id, never uploaded, or evicted)."""
    if not is_key(history_id):
        return None
    hit = await cache.lookup(history_key(history_id))
    return None if hit is None else hit.value


def _by_id(acceleration: Any) -> str | None:
    if (
        isinstance(acceleration, dict)
        and isinstance(acceleration.get("history_id"), str)
        and set(acceleration) <= _BY_ID_FIELDS
    ):
        return str(acceleration["history_id"])
    # Anything else beside the id is refused by validation (extra fields are forbidden there).
    return None


def _accelerations(tree: Any) -> list[dict[str, Any]]:
    """The objects holding an ``acceleration`` in a request: the request itself (a prediction)
    and each of its ``experiments`` (an identification or a test plan)."""
    if not isinstance(tree, dict):
        return []
    holders = [tree]
    experiments = tree.get("experiments")
    if isinstance(experiments, list):
        holders += [e for e in experiments if isinstance(e, dict)]
    return [h for h in holders if "acceleration" in h]


def named_history_ids(body: bytes) -> list[str]:
    """The ``history_id`` values a JSON body names (cheap when it names none: the bytes are
    searched before anything is parsed)."""
    if _HISTORY_ID not in body:
        return []
    try:
        tree = orjson.loads(body)
    except orjson.JSONDecodeError:
        return []
    ids = [_by_id(h["acceleration"]) for h in _accelerations(tree)]
    return list(dict.fromkeys(i for i in ids if i is not None))


def inline_history_ids(body: bytes, stored: dict[str, ParsedHistory]) -> bytes:
    """``body`` with every ``acceleration`` given by a held ``history_id`` replaced by its
    samples and unit (its interpolation kept). Ids not in ``stored`` are left for validation to
    refuse at their field.

    Numbers are written by orjson as their shortest round-trip decimals, so the body parses
    back to the very same float64 samples and the result has the inline request's id.
    """
    tree = orjson.loads(body)
    for holder in _accelerations(tree):
        acceleration = holder["acceleration"]
        history = stored.get(_by_id(acceleration) or "")
        if history is None:
            continue
        inline: dict[str, Any] = {
            "t_s": history.t_s,
            "a_n": np.ascontiguousarray(history.a[:, 0]),
            "a_e": np.ascontiguousarray(history.a[:, 1]),
            "a_d": np.ascontiguousarray(history.a[:, 2]),
            "unit": history.unit,
        }
        if "interpolation" in acceleration:
            inline["interpolation"] = acceleration["interpolation"]
        holder["acceleration"] = inline
    return orjson.dumps(tree, option=orjson.OPT_SERIALIZE_NUMPY)


async def resolve_history_ids(
    cache: TieredCache, pool: WorkPool, body: ReceivedBody
) -> ReceivedBody:
    """The body with the held histories it names by id written inline (a body in memory; a
    body spooled to a file is over the inline size and names its samples itself)."""
    if body.data is None:
        return body
    ids = named_history_ids(body.data)
    stored: dict[str, ParsedHistory] = {}
    for history_id in ids:
        value = await stored_history(cache, history_id)
        if value is not None:
            stored[history_id] = await pool.run_in_thread(decode_history, value)
    if not stored:
        return body
    data = await pool.run_in_thread(inline_history_ids, body.data, stored)
    return ReceivedBody(len(data), data=data)
