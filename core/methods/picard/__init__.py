"""The exact Chebyshev-Picard iteration on the drift rotation (:mod:`.solver`)."""

from core.methods.picard.forcing import MAX_NODES
from core.methods.picard.iteration import GROUP_NODES
from core.methods.picard.solver import solve_picard

__all__ = ["solve_picard", "MAX_NODES", "GROUP_NODES"]
