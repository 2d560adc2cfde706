"""A small, fast QP layer in OSQP form: ``min ½x'Px + q'x  s.t.  l <= Ax <= u``.

It knows QPs, not DMC, and never imports :mod:`admc`. One module per backend, one registry:

>>> import solvers
>>> solver = solvers.get_solver("osqp")          # doctest: +SKIP
>>> solver.setup(qp); sol = solver.solve()       # doctest: +SKIP
>>> solver.update(q=new_q); sol = solver.solve() # doctest: +SKIP
"""

from .base import Solver
from .exceptions import ProblemError, QPError, SolverError, SolverNotFound
from .problem import QP
from .registry import available, get_solver
from .solution import QPSolution, Status
from .tolerances import TOLERANCES, tolerance

__all__ = [
    "QP",
    "TOLERANCES",
    "ProblemError",
    "QPError",
    "QPSolution",
    "Solver",
    "SolverError",
    "SolverNotFound",
    "Status",
    "available",
    "get_solver",
    "tolerance",
]
