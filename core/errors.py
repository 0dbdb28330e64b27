"""Errors raised by the numeric core.

One root class, :class:`GyrodriftError`, for every error the project raises on purpose; bad input
is :class:`InputError` (also a ``ValueError``) and names the offending parameter so the HTTP layer
can report its path. Under the same root, outside the core:

- ``api_schemas.InvalidRequest``: a request that cannot be served as written (field errors);
- ``app.errors.ProblemException``: an HTTP error raised by the web layer itself (413, 415...);
- ``app.workers.ComputeError``: the compute transport (``ComputeTimeout``, ``WorkerDied``,
  ``Overloaded``, ``PoolStopped``), plain exceptions with no HTTP in them;
- ``app.compute.ComputeFailure``: a bug met in a job, carried back as its traceback.

``app.compute.contract_errors`` turns core errors into the contract's, once; ``app.errors``
alone turns these into HTTP responses.
"""

from __future__ import annotations

__all__ = ["GyrodriftError", "InputError", "WorkLimitError"]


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
    """

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(f"{parameter}: {message}")
        self.parameter = parameter
        self.message = message


class WorkLimitError(InputError):
    """The inputs are valid but would need more work than a solver allows (steps, intervals).

    Raised before or during a run instead of letting it run unbounded; ``parameter`` names the
    input to change (a looser ``tolerance``, a shorter horizon ``t_s``, a smaller ``drift``).
    """
