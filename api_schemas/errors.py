"""The one error the HTTP contract layer raises: a request that cannot be served as written;
and the table that reports the core's own rejections at the request field they come from.

It carries field errors in the shape of the Problem document's ``errors`` list, and pickles, so a
worker process can raise it and the server can still report the field path.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

import core
from core.errors import GyrodriftError

__all__ = [
    "FieldError",
    "InvalidRequest",
    "MAX_REPORTED_ERRORS",
    "PREDICTION_LOCS",
    "core_errors_at",
    "history_locs",
    "invalid_request_from_core",
]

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


def history_locs(loc: Loc) -> dict[str, Loc]:
    """Where the core's history parameters are in a request whose history is at ``loc``."""
    return {
        "history": loc,
        "history.t_s": (*loc, "t_s"),
        "history.t_s[i]": (*loc, "t_s"),
        "history.specific_force_ned_m_s2": loc,
        "history.interpolation": (*loc, "interpolation"),
    }


PREDICTION_LOCS: Mapping[str, Loc] = {
    "t_s": ("body", "output"),  # the grid as a whole: t_s, or t_end_s with step_s
    "t_s[i]": ("body", "output", "t_s"),  # one of the times given
    **history_locs(("body", "acceleration")),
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
"""Where each core parameter of :func:`core.predict` comes from in a prediction request. A key
``name[i]`` says where the elements of the array ``name`` are: an error naming an element
(``index``) is reported there with the index appended; without that key, at ``name``."""


def invalid_request_from_core(
    exc: core.InputError, locs: Mapping[str, Loc] = PREDICTION_LOCS
) -> InvalidRequest:
    """The core's rejection of an input, reported at the request field it comes from.

    ``locs`` maps core parameter names to request paths. The error's ``type`` is the core's
    kind (``not_increasing``, ``history_coverage``...) and, for an element of an array, its
    index ends the path. A parameter the table does not name is reported at its nearest named
    parent, with the core's name in the message.
    """
    name = exc.parameter
    if exc.index is not None and f"{name}[i]" in locs:
        return InvalidRequest.at((*locs[f"{name}[i]"], exc.index), exc.message, exc.kind)
    loc = locs.get(name)
    if loc is not None:
        return InvalidRequest.at(loc, exc.message, exc.kind)
    parent = locs.get(name.split(".", 1)[0], ("body",))
    return InvalidRequest.at(parent, f"{name}: {exc.message}", exc.kind)


@contextmanager
def core_errors_at(locs: Mapping[str, Loc] = PREDICTION_LOCS) -> Iterator[None]:
    """Report a core ``InputError`` raised inside the block as an :class:`InvalidRequest`."""
    try:
        yield
    except core.InputError as exc:
        raise invalid_request_from_core(exc, locs) from None
