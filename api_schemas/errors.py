"""The one error the HTTP contract layer raises: a request that cannot be served as written;
and the table that reports the core's own rejections at the request field they come from.

It carries field errors in the shape of the Problem document's ``errors`` list, and pickles, so a
worker process can raise it and the server can still report the field path.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

import core
from core.errors import GyrodriftError

__all__ = ["FieldError", "InvalidRequest", "MAX_REPORTED_ERRORS", "invalid_request_from_core"]

MAX_REPORTED_ERRORS = 20
_MAX_LOC_PART_CHARS = 64
_MAX_MSG_CHARS = 300

Loc = tuple[str | int, ...]


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class FieldError:
    """One reason a request is invalid: where (path from the body root), what, and a type tag."""

    loc: Loc
    msg: str
    type: str

    def as_dict(self) -> dict[str, Any]:
        return {"loc": list(self.loc), "msg": self.msg, "type": self.type}


def _safe_loc(loc: Iterable[Any]) -> Loc:
    # A loc part can be a key the client invented (extra="forbid"): never echo it at length.
    return tuple(p if isinstance(p, int) else _clip(str(p), _MAX_LOC_PART_CHARS) for p in loc)


class InvalidRequest(GyrodriftError, ValueError):
    """The request is well-formed HTTP but its content cannot be served (HTTP 422).

    Parameters
    ----------
    errors : sequence of FieldError
        At least one; only the first ``MAX_REPORTED_ERRORS`` are kept.
    total : int, optional
        How many errors there were in all (defaults to ``len(errors)``).
    """

    def __init__(self, errors: Sequence[FieldError], total: int | None = None) -> None:
        kept = tuple(
            FieldError(_safe_loc(e.loc), _clip(e.msg, _MAX_MSG_CHARS), e.type)
            for e in errors[:MAX_REPORTED_ERRORS]
        )
        self.errors = kept
        self.total = len(errors) if total is None else total
        super().__init__("; ".join(f"{_dotted(e.loc)}: {e.msg}" for e in kept))

    def __reduce__(self) -> tuple[Any, ...]:
        return (InvalidRequest, (self.errors, self.total))

    @classmethod
    def at(cls, loc: Loc, msg: str, type_: str) -> InvalidRequest:
        """One error at ``loc`` (a path from the body root, ``"body"`` first)."""
        return cls([FieldError(loc, msg, type_)])

    @classmethod
    def from_validation_error(cls, exc: ValidationError) -> InvalidRequest:
        """Pydantic's errors, without their inputs (which may be megabytes), under ``body``."""
        raw = exc.errors(include_url=False, include_context=False, include_input=False)
        errors = [
            FieldError(("body", *e["loc"]), e["msg"], e["type"]) for e in raw[:MAX_REPORTED_ERRORS]
        ]
        return cls(errors, total=exc.error_count())


def _dotted(loc: Loc) -> str:
    parts = [str(p) for p in loc]
    return ".".join(parts) if parts else "body"


_CORE_PARAMETER_LOCS: dict[str, tuple[str | int, ...]] = {
    "t_s": ("body", "output"),
    "history": ("body", "acceleration"),
    "history.t_s": ("body", "acceleration", "t_s"),
    "history.specific_force_ned_m_s2": ("body", "acceleration"),
    "history.interpolation": ("body", "acceleration", "interpolation"),
    "site": ("body", "site"),
    "site.latitude_rad": ("body", "site", "latitude_deg"),
    "site.height_m": ("body", "site", "height_m"),
    "attitude_np": ("body", "attitude"),
    "quaternion": ("body", "attitude", "quaternion"),
    "drift": ("body", "drift"),
    "drift.powers": ("body", "drift", "terms"),
    "drift.coefficients": ("body", "drift", "terms"),
    "gravity_m_s2": ("body", "gravity_m_s2"),
    "earth_rate_rad_s": ("body", "earth_rate_rad_s"),
    "method": ("body", "method"),
    "tolerance": ("body", "tolerance"),
    "representation": ("body", "representation"),
}


def invalid_request_from_core(exc: core.InputError) -> InvalidRequest:
    """The core's rejection of an input, reported at the request field it comes from."""
    name = exc.parameter
    loc = _CORE_PARAMETER_LOCS.get(name)
    if loc is None:
        head = name.split(".", 1)[0]
        loc = _CORE_PARAMETER_LOCS.get(head, ("body",))
    return InvalidRequest([FieldError(loc, f"{name}: {exc.message}", "model_precondition")])
