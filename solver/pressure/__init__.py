"""Pressure solvers, each a pass provider owning its scratch: WCSPH (Tait), PCISPH and DFSPH."""

from .dfsph import DFSPHSolver
from .pcisph import PCISPHSolver
from .wcsph import WCSPHSolver

SOLVERS = {"wcsph": WCSPHSolver, "pcisph": PCISPHSolver, "dfsph": DFSPHSolver}


def solver_class(method: str):
    """The pressure-solver class of ``solver.method``."""
    return SOLVERS[method]
