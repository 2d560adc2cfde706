"""A small, fast QP layer in OSQP form: ``min ½x'Px + q'x  s.t.  l <= Ax <= u``.

It knows QPs, not DMC, and never imports :mod:`admc`. One module per backend, one registry:

>>> import solvers
>>> solver = solvers.get_solver("osqp")          # doctest: +SKIP
>>> solver.setup(qp); sol = solver.solve()       # doctest: +SKIP
>>> solver.update(q=new_q); sol = solver.solve() # doctest: +SKIP
"""

from .exceptions import ProblemError, QPError, SolverError, SolverNotFound
from .problem import QP
from .solution import QPSolution, Status

__all__ = [
    "QP",
    "ProblemError",
    "QPError",
    "QPSolution",
    "SolverError",
    "SolverNotFound",
    "Status",
]
