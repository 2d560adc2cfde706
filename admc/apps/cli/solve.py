"""``admc solve``: one DMC instant given as JSON, the solution as JSON (schema: docs/cli.md)."""

from __future__ import annotations

import argparse
import json
import math
import stat
import sys
from pathlib import Path
from typing import Any

from .common import CliError, _check_solver, _sub

#: ``admc solve``'s input limits (docs/cli.md, "Limits"). 4 MiB holds a step response of the
#: library's longest (``admc.models.arx.MAX_STEP_SAMPLES``, 100,000 samples) at full float
#: precision (~25 bytes a number) and parses in well under a second; a 100 MB file took 13 s
#: and 624 MB before this limit.
MAX_JSON_BYTES = 4 * 2**20

#: The deepest nesting a problem needs is 2 (``constraints`` in the top object); deeper JSON
#: is refused before Python's recursion limit turns it into a RecursionError.
MAX_JSON_DEPTH = 16

#: The most digits of a JSON integer: a float64 holds at most 1.8e308 (309 digits); Python
#: refuses to convert more than 4,300 digits (a ValueError, not our error).
MAX_INT_DIGITS = 309


def _read_text(option: str, path: str) -> str:
    """The input's text, at most :data:`MAX_JSON_BYTES` bytes read (a regular file's size is
    checked before reading; stdin, a pipe or a device is read up to one byte past the limit,
    so ``/dev/zero`` stops at once)."""
    limit = MAX_JSON_BYTES
    too_big = f"{option}: {path} is larger than {limit:,} bytes (the limit of admc solve)"
    try:
        if path == "-":
            stream = getattr(sys.stdin, "buffer", None)
            raw: str | bytes = (stream or sys.stdin).read(limit + 1)
        else:
            target = Path(path)
            st = target.stat()
            if stat.S_ISDIR(st.st_mode):
                raise CliError(f"{option}: {path} is a folder, expected a JSON file")
            if stat.S_ISREG(st.st_mode) and st.st_size > limit:
                raise CliError(too_big)
            with target.open("rb") as fh:
                raw = fh.read(limit + 1)
        if len(raw) > limit:
            raise CliError(too_big)
        return raw if isinstance(raw, str) else raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise CliError(f"{option}: {path} is not a text file ({err.reason})") from err
    except OSError as err:
        raise CliError(f"{option}: cannot read {path}: {err.strerror or err}") from err
    except ValueError:  # a NUL byte in the name: no file system takes it
        raise CliError(f"{option}: {path!r} contains a NUL character") from None


def _parse_int(token: str) -> int:
    digits = len(token.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise CliError(
            f"PROBLEM: an integer of {digits:,} digits; at most {MAX_INT_DIGITS} "
            "(a float64 holds at most 1.8e308)"
        )
    return int(token)


def _depth(value: object) -> int:
    """The nesting depth of parsed JSON (a scalar 0, ``[]`` 1), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict | list):
            level += 1
            deepest = max(deepest, level)
            stack.extend((v, level) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def _parse_json(text: str, path: str) -> object:
    """``json.loads`` within :data:`MAX_JSON_DEPTH` and :data:`MAX_INT_DIGITS`; one line
    naming what is wrong otherwise."""
    too_deep = f"PROBLEM: {path} nests deeper than {MAX_JSON_DEPTH} levels"
    try:
        data = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as err:
        raise CliError(
            f"PROBLEM: {path} is not valid JSON: {err.msg} (line {err.lineno}, column {err.colno})"
        ) from err
    except RecursionError:  # deeper than Python's recursion limit: far beyond ours
        raise CliError(too_deep) from None
    if _depth(data) > MAX_JSON_DEPTH:
        raise CliError(too_deep)
    return data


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


def _check(args: argparse.Namespace) -> None:
    """Read and parse the input within its limits, before the solvers are imported."""
    args.data = _parse_json(_read_text("PROBLEM", args.problem), args.problem)


def _solve(args: argparse.Namespace) -> int:
    from ...dmc.solve import solve

    _check_solver(args.solver)
    source = "stdin" if args.problem == "-" else args.problem
    problem = problem_from_json(args.data, source=source)
    sol = solve(problem, solver=args.solver, fast_path=not args.no_fast_path)
    print(json.dumps(solution_to_json(sol), indent=2))
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``solve`` subcommand to the ``admc`` parser."""
    slv = _sub(
        sub,
        "solve",
        "solve one DMC instant given as JSON; the solution as JSON on stdout",
        "admc solve examples/problem.json --solver daqp\n"
        "cat examples/problem.json | admc solve - --solver osqp",
        _solve,
        _check,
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
