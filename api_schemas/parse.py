"""Turning a request body into a validated model: JSON, keys given twice, sizes and limits.

Every POST of the contract goes through :func:`parse_document` (predictions, identifications,
test plans): orjson decodes the body, a key given twice in one object is refused (orjson would
keep the last silently), and the route's model validates it with the service's ``Limits`` in
the validation context, where the models' validators read them (``limits_of``, ``refuse_too_long``).
Long arrays of plain numbers are validated in one numpy call (``Numbers``).
"""

from __future__ import annotations

import json
import re
from typing import Annotated, Any, TypeVar

import numpy as np
import orjson
from pydantic import (
    BaseModel,
    ConfigDict,
    ValidationError,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    WrapValidator,
)
from pydantic_core import PydanticCustomError

from api_schemas.errors import FieldError, InvalidRequest
from api_schemas.limits import Limits

__all__ = [
    "StrictModel",
    "Numbers",
    "parse_document",
    "limits_of",
    "refuse_too_long",
    "INLINE_TAG",
    "STORED_TAG",
    "PRESET_TAG",
    "TUMBLE_TAG",
]


class StrictModel(BaseModel):
    """The base of every request model: strict JSON types (no "1.5" for 1.5), unknown fields
    rejected, NaN/Infinity rejected."""

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


LIMITS_CONTEXT_KEY = "limits"
M = TypeVar("M", bound=BaseModel)


def limits_of(info: ValidationInfo) -> Limits:
    """The service's limits, from a validator's context (the defaults outside a request)."""
    context = info.context if isinstance(info.context, dict) else {}
    limits = context.get(LIMITS_CONTEXT_KEY)
    return limits if isinstance(limits, Limits) else Limits()


def refuse_too_long(value: Any, limit: int, what: str) -> None:
    """A validator's refusal of a list longer than ``limit`` (``what`` names its items)."""
    # Runs before item validation so a list far over the limit is not validated item by item.
    if isinstance(value, list) and len(value) > limit:
        raise PydanticCustomError(
            "too_long",
            "at most {limit} {what} allowed, got {count}",
            {"limit": limit, "what": what, "count": len(value)},
        )


def _numbers_fast(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
    """A long list of plain finite numbers becomes a float64 array in one numpy call; anything
    else goes through pydantic's own item-by-item validation, for its exact error locations.

    Hand-written because pydantic validates a 1e6-item ``list[float]`` at about 125 ns an item
    and the arrays are converted to numpy next anyway; this costs about 40 ns an item. Strictness
    is kept: only ``float`` and ``int`` items (no ``bool``, no strings) take the fast path.
    """
    if isinstance(value, list) and len(value) >= _FAST_ITEMS and set(map(type, value)) <= _NUMBER:
        array = np.array(value, dtype=np.float64)
        if np.isfinite(array).all():
            return array
    return handler(value)


_FAST_ITEMS = 256
_NUMBER = {float, int}
Numbers = Annotated[list[float], WrapValidator(_numbers_fast)]
"""A list of finite numbers (JSON array); held as a float64 array when long."""


# The tags of the forms of the contract's tagged unions: an ``acceleration`` (samples inline, or a
# stored history's id: ``api_schemas.request.AccelerationInput``) and a test plan's ``positions``
# (a preset's name, or a tumble). pydantic puts them in error locations; parse_document takes
# them out, so that a path names the request's fields only.
INLINE_TAG, STORED_TAG = "inline", "stored"
PRESET_TAG, TUMBLE_TAG = "preset", "tumbling"  # not "tumble": that is the field inside
_UNION_TAGS = {"acceleration": (INLINE_TAG, STORED_TAG), "positions": (PRESET_TAG, TUMBLE_TAG)}


def _untagged(loc: tuple[str | int, ...]) -> tuple[str | int, ...]:
    """The error location without the union tags pydantic puts after a tagged union's field."""
    out: list[str | int] = []
    for part in loc:
        if out and isinstance(part, str) and part in _UNION_TAGS.get(str(out[-1]), ()):
            continue
        out.append(part)
    return tuple(out)


# Arrays of plain numbers (no strings, objects or nested arrays inside): what a large body is
# made of, and where no object key can hide.
_NUMBER_ARRAY = re.compile(rb"\[[-+0-9.eE,\s]*\]")


def _count_keys(tree: Any) -> int:
    """Keys of every object in ``tree``; a list whose ends are numbers is taken as all numbers
    (an object hidden inside one is not counted, which can only send the caller to the exact
    check)."""
    count = 0
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            count += len(node)
            stack.extend(node.values())
        elif isinstance(node, list) and node:
            if type(node[0]) in _NUMBER and type(node[-1]) in _NUMBER:
                continue
            stack.extend(node)
    return count


def _duplicate_key(body: bytes, tree: Any) -> tuple[tuple[str | int, ...], str] | None:
    """The path and name of the first key given twice in one JSON object, or ``None``.

    orjson (like most parsers) keeps the last of duplicate keys silently, and no fast parser
    reports them. Every key is followed by one colon, and arrays of numbers hold none: when the
    body has no more colons than the parsed objects have keys, no key was given twice (the
    usual case, a few milliseconds even for 1e6 samples). Otherwise (a duplicate, or colons
    inside strings) the structure is parsed again by the standard library with a hook on every
    object, after the arrays of numbers are collapsed to ``[]`` (collapsing whole arrays keeps
    valid JSON valid).
    """
    if body.count(b":") == _count_keys(tree):
        return None
    found: list[str] = []

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in items:
            if key in out and not found:
                found.append(key)
            out[key] = value
        return out

    skeleton = _NUMBER_ARRAY.sub(b"[]", body)
    skeleton_tree = json.loads(skeleton, object_pairs_hook=pairs)
    if not found:
        return None
    return _path_to_duplicate(skeleton_tree, found[0]), found[0]


def _path_to_duplicate(tree: Any, key: str) -> tuple[str | int, ...]:
    """A path to an object holding ``key`` (the first such object, depth first)."""
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), tree)]
    while stack:
        path, node = stack.pop(0)
        if isinstance(node, dict):
            if key in node:
                return path
            stack.extend(((*path, k), v) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend(((*path, i), v) for i, v in enumerate(node))
    return ()


def parse_document(body: bytes, model: type[M], limits: Limits) -> M:
    """Decode and validate a request body as ``model`` (every POST of the contract).

    Raises
    ------
    InvalidRequest
        The body is not JSON, gives a key twice in one object, is not an object, or fails
        validation.
    """
    try:
        data = orjson.loads(body)
    except orjson.JSONDecodeError as exc:
        # orjson's message names the position and reason, never the input: safe to return.
        raise InvalidRequest.at(("body",), f"invalid JSON: {exc}", "json_invalid") from None
    duplicate = _duplicate_key(body, data)
    if duplicate is not None:
        path, key = duplicate
        raise InvalidRequest.at(
            ("body", *path, key[:64]), "this key is given more than once", "duplicate_key"
        )
    if not isinstance(data, dict):
        raise InvalidRequest.at(("body",), "the body must be a JSON object", "model_type")
    try:
        return model.model_validate(data, context={LIMITS_CONTEXT_KEY: limits})
    except ValidationError as exc:
        invalid = InvalidRequest.from_validation_error(exc)
        errors = [FieldError(_untagged(e.loc), e.msg, e.type) for e in invalid.errors]
        raise InvalidRequest(errors, invalid.total) from None
