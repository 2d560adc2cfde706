"""``admc solve``: one DMC instant given as JSON, the solution as JSON (schema: docs/cli.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from .common import CliError, _sub


def _read_text(option: str, path: str) -> str:
    try:
        if path == "-":
            return sys.stdin.read()
        return Path(path).read_text()
    except UnicodeDecodeError as err:
        raise CliError(f"{option}: {path} is not a text file ({err.reason})") from err
    except OSError as err:
        raise CliError(f"{option}: cannot read {path}: {err.strerror or err}") from err


#: The JSON schema of ``admc solve``'s input (docs/cli.md): field -> required.
PROBLEM_FIELDS = {
    "step_response": True,
    "p": True,
    "c": True,
    "r": True,
    "y": True,
    "free_response": True,
    "setpoint": True,
    "u_prev": True,
    "alpha": False,
    "constraints": False,
}
CONSTRAINT_FIELDS = ("u_min", "u_max", "du_min", "du_max")


def problem_from_json(data: object, source: str = "problem") -> Any:
    """A :class:`admc.DMCProblem` from the parsed JSON of ``admc solve`` (docs/cli.md).

    Bounds may be a number, ``null`` or absent (no bound). Raises :class:`admc.ProblemError`
    naming the field at fault.
    """
    from ...dmc.problem import Constraints, DMCProblem
    from ...exceptions import ProblemError

    if not isinstance(data, dict):
        raise ProblemError(f"{source}: expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(PROBLEM_FIELDS))
    if unknown:
        raise ProblemError(
            f"{source}: unknown field(s) {', '.join(unknown)} (known: {', '.join(PROBLEM_FIELDS)})"
        )
    missing = [k for k, req in PROBLEM_FIELDS.items() if req and k not in data]
    if missing:
        raise ProblemError(f"{source}: missing field(s) {', '.join(missing)}")
    raw = data.get("constraints")
    raw = {} if raw is None else raw  # false, 0, "" and [] are refused, not "no constraints"
    if not isinstance(raw, dict):
        raise ProblemError(f"constraints: expected an object with {', '.join(CONSTRAINT_FIELDS)}")
    bad = sorted(set(raw) - set(CONSTRAINT_FIELDS))
    if bad:
        raise ProblemError(
            f"constraints: unknown field(s) {', '.join(bad)} "
            f"(known: {', '.join(CONSTRAINT_FIELDS)})"
        )
    defaults = {"u_min": -math.inf, "u_max": math.inf, "du_min": -math.inf, "du_max": math.inf}
    bounds = {k: defaults[k] if raw.get(k) is None else raw[k] for k in CONSTRAINT_FIELDS}
    for key, value in bounds.items():
        if isinstance(value, bool | str | list | dict):
            raise ProblemError(f"constraints.{key}: expected a number or null, got {value!r}")
    kwargs = {k: v for k, v in data.items() if k != "constraints"}
    for key in ("step_response", "free_response"):
        if not isinstance(kwargs[key], list):
            raise ProblemError(f"{key}: expected a list of numbers, got {kwargs[key]!r}")
    return DMCProblem(**kwargs, constraints=Constraints(**bounds))


def _finite_or_none(values: Any) -> Any:
    """JSON has no NaN: non-finite numbers become null."""
    import numpy as np

    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 0:
        x = float(arr)
        return x if math.isfinite(x) else None
    return [float(x) if math.isfinite(x) else None for x in arr.tolist()]


def solution_to_json(sol: Any) -> dict[str, Any]:
    """The JSON object ``admc solve`` prints for a :class:`admc.DMCSolution` (docs/cli.md)."""
    return {
        "solver": sol.solver,
        "status": sol.status.value,
        "du": _finite_or_none(sol.du),
        "u": _finite_or_none(sol.u),
        "y_pred": _finite_or_none(sol.y_pred),
        "y_ref": _finite_or_none(sol.y_ref),
        "cost": _finite_or_none(sol.cost),
        "violation": _finite_or_none(sol.violation),
        "constraints_active": [bool(a) for a in sol.constraints_active],
        "fast_path": bool(sol.fast_path),
        "iterations": int(sol.iterations),
        "build_time": float(sol.build_time),
        "solve_time": float(sol.solve_time),
    }


def _solve(args: argparse.Namespace) -> int:
    from ...dmc.solve import solve

    text = _read_text("PROBLEM", args.problem)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise CliError(
            f"PROBLEM: {args.problem} is not valid JSON: {err.msg} "
            f"(line {err.lineno}, column {err.colno})"
        ) from err
    problem = problem_from_json(data, source="stdin" if args.problem == "-" else args.problem)
    sol = solve(problem, solver=args.solver, fast_path=not args.no_fast_path)
    print(json.dumps(solution_to_json(sol), indent=2))
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``solve`` subcommand to the ``admc`` parser."""
    slv = _sub(
        sub,
        "solve",
        "solve one DMC instant given as JSON; the solution as JSON on stdout",
        "admc solve problem.json --solver daqp\ncat problem.json | admc solve - --solver osqp",
        _solve,
    )
    slv.add_argument(
        "problem", metavar="PROBLEM", help="JSON file (schema: docs/cli.md), - for stdin"
    )
    slv.add_argument("--solver", default="osqp", help="backend or closed form (admc solvers)")
    slv.add_argument(
        "--no-fast-path",
        action="store_true",
        help="always call the QP backend, even when H e satisfies the bounds",
    )
