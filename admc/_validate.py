"""One validation layer: the input checks every constructor and entry point of admc uses.

Each helper takes the field's name and the value a caller handed over, returns it in its
canonical type (``float``, ``int``, a read-only ``float64`` array, ``str``, ``bool``) and
otherwise raises admc's own exception naming the field, what it must be and what it got::

    r: must be a finite real number >= 0, got '0.1' (str)

The rules (docs/api.md, "Validation of inputs"):

- **Numbers** are ``int``, ``float``, numpy integer and floating scalars, 0-d real numpy arrays
  and other :class:`numbers.Real` (``Fraction``). ``np.float32`` and ``np.int64`` become
  ``float``. A ``bool`` is *not* a number (``r=True`` is a bug, not 1.0), a ``str`` is not
  converted (``r="0.1"`` is rejected), a ``complex`` is rejected even with a zero imaginary
  part. An ``int`` too large for a float (``10**400``) is rejected, never an ``OverflowError``.
- **Integers** are ``int`` and numpy integers (and 0-d integer arrays); not ``bool``, not
  ``5.0``.
- **Arrays** are sequences or arrays whose entries are numbers by the rule above: no strings,
  bools, complex entries or complex dtypes; a ragged list is rejected; entries are finite and,
  where the field asks for it, below a magnitude bound (:data:`MAX_MAGNITUDE` for model data),
  so that nothing computed from a validated problem can overflow.
- **Names** are ``str`` members of a fixed set; **flags** are ``bool`` (or ``numpy.bool_``).

A value of the wrong *type* raises :class:`InputTypeError` (a :class:`ProblemError`, hence a
``ValueError``, and a ``TypeError``); a value of the right type outside its range raises
:class:`ProblemError`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Collection
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from .exceptions import InputTypeError, ProblemError

__all__ = [
    "MAX_CONTROL_HORIZON",
    "MAX_HORIZON",
    "MAX_MAGNITUDE",
    "MAX_MODEL_LENGTH",
    "MAX_SEEDS",
    "MIN_POSITIVE",
    "boolean",
    "choice",
    "describe",
    "instance",
    "integer",
    "matrix",
    "optional",
    "real",
    "settings",
    "short",
    "size",
    "vector",
]

#: Bound on the magnitude of model data (step responses, free responses, set-points, measured
#: values, finite bounds, RLS estimates): squares and products of a few hundred such values stay
#: far below float64's 1.8e308. The same value as :data:`admc.dmc.controller.MAX_MAGNITUDE`.
MAX_MAGNITUDE = 1e100
#: The least magnitude of a physical parameter that must be > 0 (a mass, a time, a noise
#: level): below it products underflow towards the subnormals (gravity = 5e-324 made the
#: maximum thrust equal to the hover thrust).
MIN_POSITIVE = 1e-100

# Declared size limits (docs/api.md, "Size limits"): every size that sets the work of a call is
# bounded so that a call within them takes seconds and a few hundred MB at most, and a size
# beyond them is refused by its field's name before anything is sized by it. No real use comes
# near them (the paper's horizons are 5; 400 samples settle the loop at 0.025 s).

#: The longest prediction horizon ``p`` (and output-constraint horizon): 10,000 samples, 250 s
#: at the paper's 0.025 s. The dense ``p x c`` matrices are at most 16 MB.
MAX_HORIZON = 10_000
#: The longest control horizon ``c``: the QP's variables. Dense QP time grows as c³ (OSQP took
#: 63 s at c = 1000); c = 200 solves in about a second.
MAX_CONTROL_HORIZON = 200
#: The longest step response, ``n_model`` and response length (``n``): 100,000 samples (0.8 MB).
MAX_MODEL_LENGTH = 100_000
#: The most seeds a library function runs (:func:`size` with this bound where one is taken).
MAX_SEEDS = 10_000

T = TypeVar("T")


def short(value: object) -> str:
    """``repr(value)`` cut to 60 characters (a 400-digit integer does not fill the message)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def describe(value: object) -> str:
    """``'0.1' (str)``: a short repr of ``value`` and its type, for messages."""
    return f"{short(value)} ({type(value).__name__})"


def _is_real_scalar(value: object) -> bool:
    """True for the scalar types accepted as real numbers (not bool, str, complex)."""
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real | np.integer | np.floating)


def _range_text(low: float, high: float, low_open: bool, high_open: bool, allow_inf: bool) -> str:
    kind = "a real number" if allow_inf else "a finite real number"
    parts = []
    if low > -math.inf:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high < math.inf:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    return kind + (" " + " and ".join(parts) if parts else "")


def real(
    name: str,
    value: object,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
    max_abs: float = math.inf,
) -> float:
    """A real number as ``float``, in ``[low, high]`` (ends open where asked).

    Parameters
    ----------
    name
        The field's name, first in the message.
    value
        What the caller gave.
    low, high, low_open, high_open
        The allowed range.
    allow_inf
        Accept ``±inf`` (a bound that is absent); NaN is never accepted.
    max_abs
        Finite values must have a magnitude below this.

    Raises
    ------
    InputTypeError
        ``value`` is not a real number (str, bool, complex, None, a sequence...).
    ProblemError
        NaN, an infinity not allowed, outside the range, or too large.
    """
    if type(value) is float:  # the common case first: no conversion, no message built
        v = value
    else:
        if not _is_real_scalar(value):
            want = _range_text(low, high, low_open, high_open, allow_inf)
            raise InputTypeError(f"{name}: must be {want}, got {describe(value)}")
        try:
            v = float(value)  # type: ignore[arg-type]
        except OverflowError as err:  # an int beyond float64
            want = _range_text(low, high, low_open, high_open, allow_inf)
            raise ProblemError(
                f"{name}: must be {want}, got an integer too large for a float"
            ) from err
        except (TypeError, ValueError) as err:  # an odd numbers.Real subclass
            want = _range_text(low, high, low_open, high_open, allow_inf)
            raise InputTypeError(f"{name}: must be {want}, got {describe(value)}") from err
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        want = _range_text(low, high, low_open, high_open, allow_inf)
        raise ProblemError(f"{name}: must be {want}, got {v!r}")
    if (
        v < low
        or v > high
        or (low_open and v == low)
        or (high_open and v == high)
        or (math.isfinite(v) and abs(v) >= max_abs)
    ):
        want = _range_text(low, high, low_open, high_open, allow_inf)
        bound = f" of magnitude < {max_abs:g}" if math.isfinite(max_abs) else ""
        raise ProblemError(f"{name}: must be {want}{bound}, got {v!r}")
    return v


def integer(name: str, value: object, *, low: int | None = None, high: int | None = None) -> int:
    """An integer as ``int`` in ``[low, high]``; not a bool, not a float such as ``5.0``.

    Raises
    ------
    InputTypeError
        Not an integer.
    ProblemError
        Outside the range.
    """
    parts = []
    if low is not None:
        parts.append(f">= {low}")
    if high is not None:
        parts.append(f"<= {high}")
    want = "an integer" + (" " + " and ".join(parts) if parts else "")
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        ok, value = True, value.item()
    if not ok:
        raise InputTypeError(f"{name}: must be {want}, got {describe(value)}")
    v = int(value)  # type: ignore[call-overload]
    if (low is not None and v < low) or (high is not None and v > high):
        raise ProblemError(f"{name}: must be {want}, got {short(v)}")
    return v


def size(name: str, value: object, high: int, what: str, *, low: int | None = 1) -> int:
    """A size that sets the work of a call (a horizon, a length, a count) as ``int``.

    An integer by :func:`integer`'s rule in ``[low, high]``, ``high`` one of the declared limits
    (:data:`MAX_HORIZON`…; ``low=None``: no lower bound, for a caller whose own message
    states it); beyond ``high`` the message names the limit::

        p: must be an integer <= 10000 (the limit on the prediction horizon), got 1000001

    Checked before anything is sized by it.
    """
    v = integer(name, value, low=low)
    if v > high:
        raise ProblemError(
            f"{name}: must be an integer <= {high} (the limit on {what}), got {short(v)}"
        )
    return v


def _length(value: object) -> int | None:
    """The length of a sequence or the size of an array, before any conversion (None if it has
    none)."""
    if isinstance(value, np.ndarray):
        return int(value.size)
    try:
        return len(value)  # type: ignore[arg-type]
    except TypeError:
        return None


def _array(name: str, value: object, what: str) -> NDArray[np.float64]:
    """Any array-like of real numbers as a new float64 array; type errors named."""
    if value is None or isinstance(value, str | bytes | dict | set | frozenset):
        raise InputTypeError(f"{name}: must be {what}, got {describe(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as err:  # ragged (numpy >= 1.24), odd types
        raise InputTypeError(
            f"{name}: must be {what}, got a ragged or non-numeric {describe(value)}"
        ) from err
    kind = raw.dtype.kind
    if kind in "iuf":
        return np.array(raw, dtype=np.float64)
    if kind == "O":  # big ints, Fractions, mixed or nested objects
        flat = raw.ravel().tolist()
        if not all(_is_real_scalar(v) for v in flat):
            bad = next(v for v in flat if not _is_real_scalar(v))
            raise InputTypeError(f"{name}: must be {what}; an entry is {describe(bad)}")
        try:
            return np.array(flat, dtype=np.float64).reshape(raw.shape)
        except OverflowError as err:
            raise ProblemError(f"{name}: an entry is an integer too large for a float") from err
    entries = {"b": "bools", "c": "complex", "U": "strings", "S": "bytes"}.get(kind, kind)
    raise InputTypeError(f"{name}: must be {what}, got an array of {entries}")


def _check_entries(name: str, arr: NDArray[np.float64], max_abs: float, allow_inf: bool) -> None:
    if np.isnan(arr).any() or (not allow_inf and np.isinf(arr).any()):
        raise ProblemError(f"{name}: contains non-finite values")
    if math.isfinite(max_abs):
        finite = arr[np.isfinite(arr)] if allow_inf else arr
        if finite.size and float(np.abs(finite).max()) >= max_abs:
            raise ProblemError(
                f"{name}: entries must have magnitude < {max_abs:g}, got "
                f"{float(np.abs(finite).max()):g}"
            )


def vector(
    name: str,
    value: object,
    *,
    length: int | None = None,
    min_length: int = 0,
    max_abs: float = math.inf,
    allow_inf: bool = False,
    max_length: int | None = None,
) -> NDArray[np.float64]:
    """A 1-d real vector as a new read-only ``float64`` array with finite entries.

    Parameters
    ----------
    name, value
        As :func:`real`.
    length
        The exact length required (``None``: any length ``>= min_length``).
    min_length
        The least length.
    max_abs
        Finite entries must have magnitude below this (:data:`MAX_MAGNITUDE` for model data).
    allow_inf
        Accept ``±inf`` entries (bounds).
    max_length
        A declared limit on the length (:data:`MAX_MODEL_LENGTH`): checked on the sequence's
        own length before it is converted.
    """
    what = "a 1-d sequence of real numbers"
    if max_length is not None:
        n = _length(value)
        if n is not None and n > max_length:
            raise ProblemError(
                f"{name}: at most {max_length} values (a declared size limit), got {n}"
            )
    arr = _array(name, value, what)
    if arr.ndim != 1:
        raise ProblemError(f"{name}: must be {what}, got shape {arr.shape}")
    if length is not None and arr.size != length:
        raise ProblemError(f"{name}: expected length {length}, got {arr.size}")
    if arr.size < min_length:
        raise ProblemError(f"{name}: needs at least {min_length} values, got {arr.size}")
    _check_entries(name, arr, max_abs, allow_inf)
    arr.setflags(write=False)
    return arr


def matrix(
    name: str,
    value: object,
    *,
    shape: tuple[int | None, int | None] = (None, None),
    max_abs: float = math.inf,
) -> NDArray[np.float64]:
    """A 2-d real matrix as a new read-only ``float64`` array with finite entries.

    ``shape`` gives the required rows and columns (``None``: any).
    """
    what = "a 2-d array of real numbers"
    arr = _array(name, value, what)
    if arr.ndim != 2:
        raise ProblemError(f"{name}: must be {what}, got shape {arr.shape}")
    for axis, want in enumerate(shape):
        if want is not None and arr.shape[axis] != want:
            raise ProblemError(f"{name}: expected shape {shape}, got {arr.shape}")
    _check_entries(name, arr, max_abs, False)
    arr.setflags(write=False)
    return arr


def choice(name: str, value: object, options: Collection[str]) -> str:
    """A name from ``options`` (a ``str``; the message lists the options)."""
    listed = ", ".join(repr(o) for o in options)
    if not isinstance(value, str):
        raise InputTypeError(f"{name}: must be one of {listed}, got {describe(value)}")
    if value not in options:
        raise ProblemError(f"{name}: must be one of {listed}, got {value!r}")
    return value


def boolean(name: str, value: object) -> bool:
    """``True`` or ``False`` (also ``numpy.bool_``); not 0/1, not a string."""
    if not isinstance(value, bool | np.bool_):
        raise InputTypeError(f"{name}: must be True or False, got {describe(value)}")
    return bool(value)


def instance(name: str, value: object, cls: type[T] | tuple[type, ...], what: str) -> T:
    """``value`` itself if it is an instance of ``cls`` (``what`` names it in the message)."""
    if not isinstance(value, cls):
        raise InputTypeError(f"{name}: expected {what}, got {describe(value)}")
    return value  # type: ignore[return-value]


def optional(check: Callable[..., T], name: str, value: object, **kwargs: Any) -> T | None:
    """``None`` for ``None``, otherwise ``check(name, value, **kwargs)``."""
    return None if value is None else check(name, value, **kwargs)


def settings(name: str, value: object) -> dict[str, Any]:
    """Keyword settings: ``None`` (none) or a mapping with ``str`` keys, as a new ``dict``."""
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise InputTypeError(
            f"{name}: must be None or a dict of settings by name, got {describe(value)}"
        )
    return dict(value)


def fit_preview(setpoint: np.ndarray, p: int) -> np.ndarray:
    r"""A previewed trajectory :math:`y^{sp}(k+1), y^{sp}(k+2), \dots` fitted to the prediction
    horizon ``p``: a shorter one holds its last value to the horizon's end, a longer one is cut
    at ``p`` (MATLAB's ``mpcmove`` convention for a reference with fewer or more rows than the
    horizon). Raises :class:`admc.ProblemError` naming ``setpoint`` for an empty or
    multi-dimensional array (a programming error, not a sensor's: the caller's shape)."""
    if setpoint.ndim != 1 or setpoint.size == 0:
        raise ProblemError(
            f"setpoint: expected a scalar or 1 to {p} future values, got shape {setpoint.shape}"
        )
    n = setpoint.size
    if n == p:
        return setpoint
    if n > p:
        return setpoint[:p]
    out = np.empty(p)
    out[:n] = setpoint
    out[n:] = setpoint[-1]
    return out
