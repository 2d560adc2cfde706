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

from . import metrics
from .adaptive import AdaptiveDMC, Supervisor, SupervisorConfig
from .arx import ARXModel, step_response_function
from .controller import DMC
from .exceptions import AdmcError, InputTypeError, ProblemError, SolverError, SolverNotFound
from .identification import fit_percent, identify_arx, identify_plant, select_order
from .loops import Cascade, admc_loop, dmc_loop, pid_loop
from .pid import PID, PIDGains, tune_altitude_pid
from .problem import (
    Constraints,
    DMCProblem,
    OutputConstraint,
    dynamic_matrix,
    gain_matrix,
    reference_trajectory,
)
from .qp import build_qp
from .quadrotor import Quadrotor, QuadrotorParams, linearize
from .rls import RLS, ARXRegressor
from .scenarios import SAMPLING_TIMES, SCENARIOS, Scenario
from .simulate import simulate
from .solve import DMCSolution, available_solvers, solve
from .trace import Trace

__version__ = "0.1.0"

__all__ = [
    "DMC",
    "PID",
    "RLS",
    "SAMPLING_TIMES",
    "SCENARIOS",
    "ARXModel",
    "ARXRegressor",
    "AdaptiveDMC",
    "AdmcError",
    "Cascade",
    "Constraints",
    "DMCProblem",
    "DMCSolution",
    "InputTypeError",
    "OutputConstraint",
    "PIDGains",
    "ProblemError",
    "Quadrotor",
    "QuadrotorParams",
    "Scenario",
    "SolverError",
    "SolverNotFound",
    "Supervisor",
    "SupervisorConfig",
    "Trace",
    "__version__",
    "admc_loop",
    "available_solvers",
    "build_qp",
    "dmc_loop",
    "dynamic_matrix",
    "fit_percent",
    "gain_matrix",
    "identify_arx",
    "identify_plant",
    "linearize",
    "metrics",
    "pid_loop",
    "reference_trajectory",
    "select_order",
    "simulate",
    "solve",
    "step_response_function",
    "tune_altitude_pid",
]
