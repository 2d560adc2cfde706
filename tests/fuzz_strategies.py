"""Hypothesis strategies and the contract check shared by the fuzz suite (tests/test_fuzz_*.py).

The contract (issue 11, docs/reliability.md): a public constructor or entry point given any
value Python or numpy can hand over either returns a valid object or raises admc's own
exception, a ``ValueError`` subclass, whose message starts with the name of a field of that
entry point; inside ``step``/``update`` nothing raises.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Iterable
from fractions import Fraction
from typing import Any

import numpy as np
from hypothesis import event
from hypothesis import strategies as st

import admc

#: 20 with ``HYPOTHESIS_PROFILE=long``, else 1: the factor on every fuzz test's examples.
FACTOR = 20 if os.environ.get("HYPOTHESIS_PROFILE") == "long" else 1


def examples(n: int) -> int:
    """``n`` examples in the "ci" profile, ``20 n`` in "long"."""
    return n * FACTOR


#: Values that are wrong in type whatever the field: each must be rejected by a number field.
NOT_NUMBERS = st.sampled_from(
    [
        "0.1",
        "abc",
        "",
        b"1",
        None,
        True,
        False,
        np.True_,
        1j,
        complex(1.0, 0.0),
        np.complex128(1.0),
        [1.0],
        (1.0, 2.0),
        {"a": 1},
        object(),
        np.array([1.0, 2.0]),
    ]
)

#: Awkward numbers: huge and tiny magnitudes, infinities, NaN, big ints, numpy scalars.
AWKWARD_NUMBERS = st.one_of(
    st.sampled_from(
        [
            10**400,
            -(10**400),
            2**1024,
            1e308,
            -1e308,
            1e300,
            -1e300,
            1e100,
            -1e100,
            1e-300,
            -1e-300,
            5e-324,
            0.0,
            -0.0,
            math.inf,
            -math.inf,
            math.nan,
            np.float32(0.5),
            np.float64(-2.5),
            np.int64(3),
            np.int8(-1),
            np.uint16(7),
            np.array(0.25),
            np.array(2),
            Fraction(1, 3),
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**3), max_value=10**3),
)


def number(good: st.SearchStrategy[Any] | None = None) -> st.SearchStrategy[Any]:
    """A value for a number field: often ``good`` (valid), otherwise awkward or not a number."""
    parts = [AWKWARD_NUMBERS, NOT_NUMBERS]
    if good is not None:
        parts = [good, good, *parts]
    return st.one_of(*parts)


def integer_field(good: st.SearchStrategy[Any] | None = None) -> st.SearchStrategy[Any]:
    """A value for an integer field: ``good``, awkward integers, floats and non-numbers."""
    awkward = st.sampled_from(
        [0, -1, -(10**400), 10**400, 2**63, 1.0, 5.0, 2.5, math.nan, np.int64(4), np.int32(2),
         np.array(3), np.float64(3.0), True, False, "3", None, 3j]
    )  # fmt: skip
    parts = [awkward, NOT_NUMBERS]
    if good is not None:
        parts = [good, good, *parts]
    return st.one_of(*parts)


def _as(kind: str, values: list[float]) -> Any:
    if kind == "list":
        return values
    if kind == "tuple":
        return tuple(values)
    if kind == "float32":
        with np.errstate(over="ignore"):  # 1e300 becomes inf: one more awkward value
            return np.array(values, dtype=np.float32)
    if kind == "int64":
        ok = all(math.isfinite(v) and abs(v) < 1e18 for v in values)
        return np.array(values).astype(np.int64) if ok else values
    if kind == "complex":
        return np.array(values, dtype=complex)
    if kind == "2d":
        return np.array(values)[:, None]
    return np.array(values)


def vector_field(
    good: st.SearchStrategy[Any] | None = None, max_len: int = 12
) -> st.SearchStrategy[Any]:
    """A value for a vector field: ``good``, or awkward arrays and sequences of every kind."""
    element = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True, width=64),
        st.sampled_from([1e300, -1e300, 1e100, 1e-300, 0.0, 1.0]),
    )
    arrays = st.builds(
        _as,
        st.sampled_from(["list", "tuple", "ndarray", "float32", "int64", "complex", "2d"]),
        st.lists(element, min_size=0, max_size=max_len),
    )
    odd = st.sampled_from(
        [
            [[1.0], [1.0, 2.0]],  # ragged
            [1.0, "2"],
            ["0.1"] * 5,
            [True, False, True],
            [1j, 2.0],
            [10**400, 1.0],
            [None, 1.0],
            [[1.0, 2.0], [3.0, 4.0]],
            np.zeros((2, 3)),
            np.array(1.0),
            np.array([1.0, 2.0], dtype=object),
            np.array(["1", "2"]),
            {"a": 1.0},
            {1.0, 2.0},
            "1,2,3",
            3.0,
            None,
            [],
        ]
    )
    parts = [arrays, odd]
    if good is not None:
        parts = [good, good, good, *parts]
    return st.one_of(*parts)


def choice_field(good: Iterable[str]) -> st.SearchStrategy[Any]:
    """A value for a name field: a valid name, a wrong one or not a string."""
    return st.one_of(
        st.sampled_from(list(good)), st.sampled_from(["", "nope", "OSQP", " rk4"]), NOT_NUMBERS
    )


def bool_field() -> st.SearchStrategy[Any]:
    """A value for a flag: True/False, or 0/1, strings and None."""
    return st.one_of(st.booleans(), st.sampled_from([0, 1, "yes", None, np.True_, 1.0]))


_FIELD = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*")


def named_fields(message: str) -> list[str]:
    """The field names a message starts with.

    ``"p, c: ..."`` gives ``["p", "c"]``, ``"inertia[0]: ..."`` gives ``["inertia"]`` and
    ``"constraints.u_min: ..."`` gives ``["constraints"]``.
    """
    head = message.split(":", 1)[0]
    names = []
    for part in head.split(","):
        m = _FIELD.match(part.strip())
        names.append(m.group(0) if m else part.strip())
    return names


def check_contract(fields: Iterable[str], call: Callable[[], Any]) -> Any:
    """Call ``call()``; if it raises, the error must be admc's own, a ``ValueError``, and its
    message must start with one of ``fields``. Returns the result or ``None``.

    Records the outcome as a hypothesis event (``valid`` or ``rejected: <type>``), which
    ``--hypothesis-show-statistics`` reports per test."""
    allowed = set(fields)
    try:
        out = call()
        event("valid")
        return out
    except admc.AdmcError as err:
        event(f"rejected: {type(err).__name__}")
        # SolverNotFound (a LookupError) is the one non-ValueError: an unknown solver name
        ok = isinstance(err, ValueError) or (
            isinstance(err, admc.SolverNotFound) and "solver" in allowed
        )
        assert ok, f"{type(err).__name__} is not a ValueError: {err}"
        names = named_fields(str(err))
        assert names and all(n in allowed for n in names), (
            f"message does not start with a field of {sorted(allowed)}: {err}"
        )
        return None
