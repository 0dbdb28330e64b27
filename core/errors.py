"""Errors raised by the numeric core.

One root class, :class:`GyrodriftError`, for every error the project raises on purpose; bad input
is :class:`InputError` (also a ``ValueError``): it names the offending parameter, the element of
an array where that applies, and a short machine-readable kind, so the HTTP layer can report it
at the request field it came from. Under the same root, outside the core:

- ``api_schemas.InvalidRequest``: a request that cannot be served as written (field errors);
- ``app.http.errors.ProblemException``: an HTTP error raised by the web layer itself (413, 415);
- ``app.compute.pool.ComputeError``: the compute transport (``ComputeTimeout``, ``WorkerDied``,
  ``Overloaded``, ``PoolStopped``), plain exceptions with no HTTP in them;
- ``app.compute.tasks.ComputeFailure``: a bug met in a job, carried back as its traceback.

``api_schemas.errors.invalid_request_from_core`` turns core errors into the contract's, once;
``app.http.errors`` alone turns these into HTTP responses.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["GyrodriftError", "InputError", "WorkLimitError", "require_increasing"]


class GyrodriftError(Exception):
    """Root of every error the core raises on purpose."""


class InputError(GyrodriftError, ValueError):
    """An input violates the model's preconditions.

    Parameters
    ----------
    parameter : str
        Dotted name of the offending input (``"history.t_s"``, ``"t_s"``, ...).
    message : str
        What is wrong, in words a user can act on.
    index : int, optional
        The offending element of an array parameter (the first sample out of order, ...).
    kind : str
        What kind of precondition failed (``"not_increasing"``, ``"history_coverage"``,
        ``"quaternion_norm"``, ``"out_of_range"``, ...); the HTTP layer reports it as the
        error's ``type``.
    """

    def __init__(
        self,
        parameter: str,
        message: str,
        *,
        index: int | None = None,
        kind: str | None = None,
    ) -> None:
        super().__init__(f"{parameter}: {message}")
        self.parameter = parameter
        self.message = message
        self.index = index
        self.kind = kind or self.default_kind

    default_kind = "model_precondition"

    def __reduce__(self) -> tuple[object, ...]:
        # Keyword-only fields survive pickling (a worker process raises, the server reports).
        return (_rebuild, (type(self), self.parameter, self.message, self.index, self.kind))


def _rebuild(
    cls: type[InputError], parameter: str, message: str, index: int | None, kind: str | None
) -> InputError:
    return cls(parameter, message, index=index, kind=kind)


class WorkLimitError(InputError):
    """The inputs are valid but would need more work than a solver allows (steps, intervals).

    Raised before or during a run instead of letting it run unbounded; ``parameter`` names the
    input to change (a looser ``tolerance``, a shorter horizon ``t_s``, a smaller ``drift``).
    Its kind is ``work_limit`` unless told otherwise.
    """

    default_kind = "work_limit"


def require_increasing(t: ArrayLike, parameter: str) -> None:
    """Raise an :class:`InputError` at the first of ``t`` not after its predecessor.

    The element is the error's ``index``; the message gives the two times, not positions (a
    caller numbers its elements its own way: array indices, CSV lines).
    """
    t = np.asarray(t, dtype=float)
    steps = np.diff(t) <= 0.0
    if np.any(steps):
        i = int(np.argmax(steps)) + 1
        raise InputError(
            parameter,
            f"times must be strictly increasing: {t[i]:.9g} s comes after {t[i - 1]:.9g} s",
            index=i,
            kind="not_increasing",
        )
