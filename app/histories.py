"""Uploaded acceleration histories: a compact stored form, and ``history_id`` resolution.

``POST /v1/histories`` takes a CSV (parsed and validated by ``api_schemas.histories``) and keeps
the samples, exactly as parsed and in the unit given, in the same cache layers as the
predictions (memory, and Redis when configured) under ``history-<id>``, a key no prediction can
have. The id is the SHA-256 of the unit and the samples' float64 bytes: the same samples
uploaded twice get the same id.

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
from typing import Any

import numpy as np
import orjson

from api_schemas.histories import ParsedHistory
from app.cache.tiered import TieredCache, is_key
from app.compute.pool import WorkPool
from app.http.body import ReceivedBody

__all__ = [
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
_HISTORY_ID = b'"history_id"'
_BY_ID_FIELDS = frozenset({"history_id", "interpolation"})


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
