"""admc: adaptive Dynamic Matrix Control on CasADi and OSQP.

The solve API (Chikasha & Dube, IFAC 2017, §3.2, eqs 15-20):

>>> import admc
>>> model = admc.ARXModel.paper()
>>> s = model.step_response(60)
>>> problem = admc.DMCProblem(s, p=5, c=5, r=0.1, y=0.0, free_response=[0.0] * 5,
...                           setpoint=1.0, u_prev=0.0,
...     constraints=admc.Constraints(u_min=-2, u_max=2, du_min=-0.5, du_max=0.5))
>>> sol = admc.solve(problem, solver="osqp")
>>> sol.status.value
'optimal'
"""

from .arx import ARXModel, step_response_function
from .controller import DMC
from .exceptions import AdmcError, ProblemError, SolverError, SolverNotFound
from .problem import Constraints, DMCProblem, dynamic_matrix, gain_matrix, reference_trajectory
from .qp import build_qp
from .solve import DMCSolution, available_solvers, solve

__version__ = "0.1.0"

__all__ = [
    "DMC",
    "ARXModel",
    "AdmcError",
    "Constraints",
    "DMCProblem",
    "DMCSolution",
    "ProblemError",
    "SolverError",
    "SolverNotFound",
    "__version__",
    "available_solvers",
    "build_qp",
    "dynamic_matrix",
    "gain_matrix",
    "reference_trajectory",
    "solve",
    "step_response_function",
]
