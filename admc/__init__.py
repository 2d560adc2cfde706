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

# Importing admc is cheap: each public name below is imported from its module on first use
# (PEP 562), so `import admc` loads neither python-control, scipy.signal, matplotlib, pandas
# nor CasADi (docs/performance.md, "Start-up").

from __future__ import annotations

import importlib

from .exceptions import AdmcError, InputTypeError, ProblemError, SolverError, SolverNotFound

# not `from typing import TYPE_CHECKING`: typing alone is most of this module's import time,
# and a Ctrl-C there would escape the CLI's handler (type checkers know the name)
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from .adaptive import AdaptiveDMC, Supervisor, SupervisorConfig
    from .apps import study
    from .dmc.controller import DMC
    from .dmc.problem import (
        Constraints,
        DMCProblem,
        OutputConstraint,
        dynamic_matrix,
        gain_matrix,
        reference_trajectory,
    )
    from .dmc.qp import build_qp
    from .dmc.solve import DMCSolution, available_solvers, solve
    from .estimation.rls import RLS
    from .models import linear
    from .models.arx import ARXModel, ARXRegressor, step_response_function
    from .models.identification import fit_percent, identify_arx, identify_plant, select_order
    from .models.pid import PID, PIDGains, tune_altitude_pid
    from .models.quadrotor import Quadrotor, QuadrotorParams, linearize
    from .sim import metrics
    from .sim.loops import Cascade, admc_loop, dmc_loop, pid_loop
    from .sim.presets import ROBUST_ADMC, ROBUST_TUNING
    from .sim.scenarios import SAMPLING_TIMES, SCENARIOS, Scenario
    from .sim.simulate import simulate
    from .sim.trace import Trace

__version__ = "0.1.0"

#: Where each lazily imported public name lives (a module name maps to itself).
_LAZY: dict[str, str] = {
    "metrics": "sim.metrics",
    "linear": "models.linear",
    "study": "apps.study",
    **dict.fromkeys(("AdaptiveDMC", "Supervisor", "SupervisorConfig"), "adaptive"),
    **dict.fromkeys(("ARXModel", "ARXRegressor", "step_response_function"), "models.arx"),
    "DMC": "dmc.controller",
    **dict.fromkeys(
        ("fit_percent", "identify_arx", "identify_plant", "select_order"), "models.identification"
    ),
    **dict.fromkeys(("Cascade", "admc_loop", "dmc_loop", "pid_loop"), "sim.loops"),
    **dict.fromkeys(("ROBUST_ADMC", "ROBUST_TUNING"), "sim.presets"),
    **dict.fromkeys(("PID", "PIDGains", "tune_altitude_pid"), "models.pid"),
    **dict.fromkeys(
        (
            "Constraints",
            "DMCProblem",
            "OutputConstraint",
            "dynamic_matrix",
            "gain_matrix",
            "reference_trajectory",
        ),
        "dmc.problem",
    ),
    "build_qp": "dmc.qp",
    **dict.fromkeys(("Quadrotor", "QuadrotorParams", "linearize"), "models.quadrotor"),
    "RLS": "estimation.rls",
    **dict.fromkeys(("SAMPLING_TIMES", "SCENARIOS", "Scenario"), "sim.scenarios"),
    "simulate": "sim.simulate",
    **dict.fromkeys(("DMCSolution", "available_solvers", "solve"), "dmc.solve"),
    "Trace": "sim.trace",
}
#: Public names that are modules: ``admc.metrics``, ``admc.linear``, ``admc.study``.
_MODULES = frozenset(("metrics", "linear", "study"))


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value: Any = importlib.import_module(f".{module}", __name__)
    if name not in _MODULES:
        value = getattr(value, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "DMC",
    "PID",
    "RLS",
    "ROBUST_ADMC",
    "ROBUST_TUNING",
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
    "linear",
    "linearize",
    "metrics",
    "pid_loop",
    "reference_trajectory",
    "select_order",
    "simulate",
    "solve",
    "step_response_function",
    "study",
    "tune_altitude_pid",
]
