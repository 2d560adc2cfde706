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
import sys
import types

from .exceptions import AdmcError, InputTypeError, ProblemError, SolverError, SolverNotFound

# not `from typing import TYPE_CHECKING`: typing alone is most of this module's import time,
# and a Ctrl-C there would escape the CLI's handler (type checkers know the name)
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from . import metrics
    from .adaptive import AdaptiveDMC, Supervisor, SupervisorConfig
    from .arx import ARXModel, step_response_function
    from .controller import DMC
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

#: Where each lazily imported public name lives (a module name maps to itself).
_LAZY: dict[str, str] = {
    "metrics": "metrics",
    **dict.fromkeys(("AdaptiveDMC", "Supervisor", "SupervisorConfig"), "adaptive"),
    **dict.fromkeys(("ARXModel", "step_response_function"), "arx"),
    "DMC": "controller",
    **dict.fromkeys(
        ("fit_percent", "identify_arx", "identify_plant", "select_order"), "identification"
    ),
    **dict.fromkeys(("Cascade", "admc_loop", "dmc_loop", "pid_loop"), "loops"),
    **dict.fromkeys(("PID", "PIDGains", "tune_altitude_pid"), "pid"),
    **dict.fromkeys(
        (
            "Constraints",
            "DMCProblem",
            "OutputConstraint",
            "dynamic_matrix",
            "gain_matrix",
            "reference_trajectory",
        ),
        "problem",
    ),
    "build_qp": "qp",
    **dict.fromkeys(("Quadrotor", "QuadrotorParams", "linearize"), "quadrotor"),
    **dict.fromkeys(("RLS", "ARXRegressor"), "rls"),
    **dict.fromkeys(("SAMPLING_TIMES", "SCENARIOS", "Scenario"), "scenarios"),
    "simulate": "simulate",
    **dict.fromkeys(("DMCSolution", "available_solvers", "solve"), "solve"),
    "Trace": "trace",
}
#: Functions named like the module that holds them: ``admc.simulate`` is the function.
_SHADOWED = frozenset(name for name, module in _LAZY.items() if name == module != "metrics")


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value: Any = importlib.import_module(f".{module}", __name__)
    if name != "metrics":
        value = getattr(value, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package module; importing the submodule ``admc.simulate`` (or ``admc.solve``)
    makes Python set ``admc.simulate`` to the module: keep the function there instead."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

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
