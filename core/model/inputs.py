"""The preconditions on a request's inputs that need no solve: the output grid, and the history
on it. O(n) numpy, no interpolant: what the HTTP layer runs before it queues a request, and what
every entry point (:func:`core.predict`, :func:`core.compare`, :func:`core.estimate_work`,
:func:`core.identify.identify`) runs first."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from core.arrays import FloatArray
from core.errors import InputError, require_increasing
from core.model.history import check_history
from core.types import PlatformModel

__all__ = ["check_output_times", "check_inputs"]


def check_output_times(t_s: ArrayLike, what: str = "output times") -> FloatArray:
    """The output grid as float64, checked: non-empty, 1-D, finite, from 0 on, increasing.

    ``what`` names the times in the messages (``"reading times"`` of a bench experiment).

    Raises
    ------
    InputError
        Naming ``t_s``, with the ``index`` of the first time at fault.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InputError("t_s", f"expected a non-empty 1-D array of {what}", kind="too_short")
    finite = np.isfinite(t)
    if not np.all(finite):
        first = int(np.argmin(finite))
        raise InputError("t_s", f"{what} must be finite", index=first, kind="not_finite")
    if t[0] < 0.0:
        raise InputError(
            "t_s",
            f"{what} start at 0 or later (the initial attitude is at t = 0)",
            index=0,
            kind="negative_time",
        )
    require_increasing(t, "t_s")
    return t


def check_inputs(model: PlatformModel, t_s: ArrayLike) -> FloatArray:
    """The preconditions of :func:`predict` on the grid and the history, in O(n), no solve.

    The output times (:func:`check_output_times`) and the history's samples, which must cover
    ``[0, t_s[-1]]`` (:func:`core.model.history.check_history`). :func:`predict`,
    :func:`compare` and :func:`core.estimate_work` call it; the HTTP layer calls the two checks
    it is made of, each at its request field, before it queues a request.
    Returns the grid as float64.
    """
    t = check_output_times(t_s)
    if model.history is not None:
        check_history(model.history, float(t[-1]))
    return t
