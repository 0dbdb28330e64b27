"""The exact Chebyshev-Picard iteration on the drift rotation (:mod:`.solver`)."""

from core.methods.picard.solver import GROUP_NODES, MAX_NODES, solve_picard

__all__ = ["solve_picard", "MAX_NODES", "GROUP_NODES"]
