"""Validation helpers for backend settings: each check names the setting and the allowed range.

Backends declare their settings as frozen dataclasses whose ``__post_init__`` calls these
helpers; :func:`build_settings` turns unknown names into a :class:`ProblemError` that lists the
allowed ones. Backends that forward native options (qpsolvers, CasADi) describe them with a
``{name: kind}`` table and call :func:`check_options`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

from .exceptions import ProblemError

T = TypeVar("T")

#: Kinds understood by :func:`check_kind` (``"any"`` accepts every value).
KINDS = ("bool", "int", "float", "str", "dict", "list", "any")


def _is_bool(value: object) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not _is_bool(value)


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not _is_bool(value)


def require_bool(name: str, value: object) -> None:
    """Raise :class:`ProblemError` unless ``value`` is a bool."""
    if not _is_bool(value):
        raise ProblemError(f"setting {name!r}: expected True or False, got {value!r}")


def require_int(name: str, value: object, minimum: int) -> None:
    """Raise :class:`ProblemError` unless ``value`` is an integer ``>= minimum``."""
    if not _is_int(value) or int(value) < minimum:  # type: ignore[call-overload]
        raise ProblemError(f"setting {name!r}: expected an integer >= {minimum}, got {value!r}")


def require_float(
    name: str,
    value: object,
    minimum: float = -math.inf,
    *,
    strict: bool = True,
    maximum: float = math.inf,
    optional: bool = False,
) -> None:
    """Raise :class:`ProblemError` unless ``value`` is a finite real in the stated range.

    ``strict`` makes the lower bound exclusive; ``optional`` also accepts ``None``.
    """
    if optional and value is None:
        return
    ok = _is_real(value) and math.isfinite(float(value))  # type: ignore[arg-type]
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = (v > minimum if strict else v >= minimum) and v <= maximum
    if not ok:
        low = f"> {minimum:g}" if strict else f">= {minimum:g}"
        high = f" and <= {maximum:g}" if math.isfinite(maximum) else ""
        none = " or None" if optional else ""
        raise ProblemError(
            f"setting {name!r}: expected a finite number {low}{high}{none}, got {value!r}"
        )


def require_choice(name: str, value: object, choices: Iterable[object]) -> None:
    """Raise :class:`ProblemError` unless ``value`` is one of ``choices``."""
    allowed = tuple(choices)
    if not any(value is c or (type(value) is type(c) and value == c) for c in allowed):
        raise ProblemError(f"setting {name!r}: expected one of {allowed!r}, got {value!r}")


def check_kind(name: str, value: object, kind: str) -> None:
    """Raise :class:`ProblemError` unless ``value`` has the given kind (see :data:`KINDS`)."""
    ok = {
        "bool": _is_bool,
        "int": _is_int,
        "float": lambda v: _is_real(v) and not math.isnan(float(v)),
        "str": lambda v: isinstance(v, str),
        "dict": lambda v: isinstance(v, Mapping),
        "list": lambda v: isinstance(v, list | tuple),
        "any": lambda v: True,
    }[kind](value)
    if not ok:
        raise ProblemError(f"setting {name!r}: expected a {kind}, got {value!r}")


def kind_of(default: object) -> str:
    """The :data:`KINDS` entry matching a native default value (used to introspect options)."""
    if _is_bool(default):
        return "bool"
    if _is_int(default):
        return "int"
    if _is_real(default):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, Mapping):
        return "dict"
    if isinstance(default, list | tuple):
        return "list"
    return "any"


def build_settings(cls: type[T], given: Mapping[str, Any], backend: str) -> T:
    """Instantiate the settings dataclass ``cls`` from keyword arguments.

    Raises
    ------
    ProblemError
        For an unknown name (the message lists the allowed ones) or a value the dataclass's
        ``__post_init__`` rejects (the message names the setting), prefixed by ``backend``.
    """
    allowed = sorted(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ProblemError(f"{backend}: unknown setting(s) {unknown}; allowed: {allowed}")
    try:
        return cls(**given)
    except ProblemError as err:
        raise ProblemError(f"{backend}: {err}") from None


def check_options(
    backend: str, given: Mapping[str, Any], spec: Mapping[str, str] | None
) -> dict[str, Any]:
    """Validate native options against ``spec`` (``{name: kind}``) and return them as a dict.

    ``spec=None`` means the layer has no table for this native solver: names are passed
    through unchecked.
    """
    if spec is None:
        return dict(given)
    unknown = sorted(set(given) - set(spec))
    if unknown:
        raise ProblemError(f"{backend}: unknown setting(s) {unknown}; allowed: {sorted(spec)}")
    for name, value in given.items():
        try:
            check_kind(name, value, spec[name])
        except ProblemError as err:
            raise ProblemError(f"{backend}: {err}") from None
    return dict(given)


#: Native option names that set how feasible an "optimal" answer is (OSQP, SCS, PIQP, DAQP,
#: Clarabel, qpOASES): a user loosening one loosens the layer's residual check with it.
FEASIBILITY_OPTIONS = frozenset(
    (
        "eps_abs",
        "eps_rel",
        "eps",
        "primal_tol",
        "tol_feas",
        "tol_gap_abs",
        "tol_gap_rel",
        "boundTolerance",
        "terminationTolerance",
    )
)


def loosest_feasibility_option(given: Mapping[str, Any]) -> float:
    """The largest finite value among :data:`FEASIBILITY_OPTIONS` in ``given`` (0 if none).

    Nested dicts (CasADi's ``{"osqp": {...}}``) are searched one level deep.
    """
    out = 0.0
    for key, value in given.items():
        if isinstance(value, Mapping):
            out = max(out, loosest_feasibility_option(value))
        elif key in FEASIBILITY_OPTIONS and _is_real(value) and math.isfinite(float(value)):
            out = max(out, float(value))
    return out
