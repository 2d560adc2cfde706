"""Closed-loop metrics: tracking, disturbance rejection, effort, constraints, compute time.

Pure functions of sampled records. ``t`` is a strictly increasing time vector (uniform or not),
``y`` the output, ``r`` the reference (scalar or one value per sample), ``u`` the input.
The tracking error is :math:`e_k = r_k - y_k`.

Integration rules, chosen on purpose:

* Output integrals (IAE, ISE, ITAE) use the **trapezoidal** rule: the plant output is continuous
  between samples, and the trapezoid is second-order accurate (:math:`O(\\Delta t^2)`).
* Control effort uses the **zero-order hold** (left rectangle) rule: a digital controller holds
  :math:`u_k` on :math:`[t_k, t_{k+1})`, so :math:`\\sum_k |u_k|(t_{k+1} - t_k)` is the exact
  integral of the applied signal over the record. The last sample's hold interval lies
  outside the record and is not counted.

Event times (rise, settling, recovery) are interpolated linearly between the two samples that
bracket the crossing. A metric that the record cannot determine (the response never reaches
90 %, never settles, never recovers before the end) is ``nan``, never an exception. Bad input
(empty, mismatched lengths, non-finite values, non-increasing ``t``) raises
:class:`~admc.exceptions.ProblemError` naming the argument.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ProblemError

__all__ = [
    "ComputeTimeStats",
    "ConstraintViolation",
    "compute_time_stats",
    "constraint_violation",
    "control_effort",
    "iae",
    "ise",
    "itae",
    "limit_share",
    "oscillating",
    "overshoot",
    "peak_deviation",
    "recovery_time",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "summarize",
    "total_variation",
]

FloatArray = NDArray[np.float64]


# -- validation --------------------------------------------------------------------------------


def _series(name: str, value: ArrayLike) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: cannot be read as a float64 array ({err})") from err
    if arr.ndim != 1:
        raise ProblemError(f"{name}: expected a 1-d array, got shape {arr.shape}")
    if arr.size == 0:
        raise ProblemError(f"{name}: is empty")
    if not np.isfinite(arr).all():
        raise ProblemError(f"{name}: contains non-finite values")
    return arr


def _time(t: ArrayLike) -> FloatArray:
    arr = _series("t", t)
    if arr.size < 2:
        raise ProblemError(f"t: needs at least 2 samples, got {arr.size}")
    if not (np.diff(arr) > 0).all():
        raise ProblemError("t: must be strictly increasing")
    return arr


def _like(name: str, value: ArrayLike, n: int, against: str = "t") -> FloatArray:
    """A scalar broadcast to ``n`` samples, or a 1-d array of exactly ``n`` samples."""
    if np.ndim(value) == 0:
        return np.full(n, _scalar(name, value))
    arr = _series(name, value)
    if arr.size != n:
        raise ProblemError(f"{name}: length {arr.size} does not match {against} (length {n})")
    return arr


def _scalar(name: str, value: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: expected a real number, got {value!r}") from err
    if not math.isfinite(out):
        raise ProblemError(f"{name}: must be finite, got {value!r}")
    return out


def _positive(name: str, value: object) -> float:
    out = _scalar(name, value)
    if out <= 0.0:
        raise ProblemError(f"{name}: must be > 0, got {value!r}")
    return out


def _fraction(name: str, value: object, *, closed_low: bool = False) -> float:
    out = _scalar(name, value)
    ok = (0.0 <= out <= 1.0) if closed_low else (0.0 < out <= 1.0)
    if not ok:
        interval = "[0, 1]" if closed_low else "(0, 1]"
        raise ProblemError(f"{name}: must lie in {interval}, got {value!r}")
    return out


def _ty(t: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    t_a = _time(t)
    y_a = _series("y", y)
    if y_a.size != t_a.size:
        raise ProblemError(f"y: length {y_a.size} does not match t (length {t_a.size})")
    return t_a, y_a


def _trapezoid(t: FloatArray, f: FloatArray) -> float:
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _step(y: FloatArray, y_final: float | None, y0: float | None) -> tuple[float, float]:
    y0_f = float(y[0]) if y0 is None else _scalar("y0", y0)
    yf = float(y[-1]) if y_final is None else _scalar("y_final", y_final)
    if yf == y0_f:
        raise ProblemError(f"y_final: equals y0 ({yf!r}), the step size is zero")
    return y0_f, yf


def _last_exit(t: FloatArray, dev: FloatArray, band: float) -> float:
    """Time after which ``|dev| <= band`` holds to the end of the record.

    ``t[0]`` if it always holds, ``nan`` if it fails at the last sample; otherwise the linear
    interpolation of the crossing of the band edge between the last sample outside and the next.
    """
    outside = np.flatnonzero(np.abs(dev) > band)
    if outside.size == 0:
        return float(t[0])
    j = int(outside[-1])
    if j == dev.size - 1:
        return math.nan
    edge = math.copysign(band, dev[j])
    frac = (dev[j] - edge) / (dev[j] - dev[j + 1])
    return float(t[j] + frac * (t[j + 1] - t[j]))


def _first_reach(t: FloatArray, s: FloatArray, level: float) -> float:
    """First time the normalised response ``s`` reaches ``level`` (interpolated), else nan."""
    hit = np.flatnonzero(s >= level)
    if hit.size == 0:
        return math.nan
    i = int(hit[0])
    if i == 0:
        return float(t[0])
    frac = (level - s[i - 1]) / (s[i] - s[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


# -- tracking ----------------------------------------------------------------------------------


def iae(t: ArrayLike, y: ArrayLike, r: ArrayLike) -> float:
    """Integral of the absolute error, trapezoidal rule.

    .. math:: \\mathrm{IAE} = \\int_{t_0}^{t_N} |r(t) - y(t)|\\,dt

    Parameters
    ----------
    t, y
        Time and output, equal length, ``t`` strictly increasing.
    r
        Reference, scalar or one value per sample.
    """
    t_a, y_a = _ty(t, y)
    return _trapezoid(t_a, np.abs(_like("r", r, t_a.size) - y_a))


def ise(t: ArrayLike, y: ArrayLike, r: ArrayLike) -> float:
    """Integral of the squared error, trapezoidal rule.

    .. math:: \\mathrm{ISE} = \\int_{t_0}^{t_N} (r(t) - y(t))^2\\,dt
    """
    t_a, y_a = _ty(t, y)
    return _trapezoid(t_a, (_like("r", r, t_a.size) - y_a) ** 2)


def itae(t: ArrayLike, y: ArrayLike, r: ArrayLike, t0: float | None = None) -> float:
    """Integral of time-weighted absolute error, trapezoidal rule.

    .. math:: \\mathrm{ITAE} = \\int_{t_0}^{t_N} (t - t_0)\\,|r(t) - y(t)|\\,dt

    Parameters
    ----------
    t0
        Origin of the time weight (the step time); ``t[0]`` by default. Samples before ``t0``
        get a negative weight, so pass a record that starts at the step.
    """
    t_a, y_a = _ty(t, y)
    origin = float(t_a[0]) if t0 is None else _scalar("t0", t0)
    return _trapezoid(t_a, (t_a - origin) * np.abs(_like("r", r, t_a.size) - y_a))


def overshoot(y: ArrayLike, y_final: float | None = None, y0: float | None = None) -> float:
    """Percent overshoot of a step response from ``y0`` to ``y_final``.

    .. math::

        \\mathrm{OS} = 100 \\max\\Bigl(0,\\ \\max_k \\frac{y_k - y_0}{y_f - y_0} - 1\\Bigr)
        \\ [\\%]

    The normalisation makes it valid for steps down as well as up. Sampled peak (no
    interpolation). ``y_final`` defaults to ``y[-1]``, ``y0`` to ``y[0]``; pass the setpoint as
    ``y_final`` to measure against the reference rather than the reached value.
    """
    y_a = _series("y", y)
    y0_f, yf = _step(y_a, y_final, y0)
    s = (y_a - y0_f) / (yf - y0_f)
    return 100.0 * max(0.0, float(s.max()) - 1.0)


def rise_time(
    t: ArrayLike,
    y: ArrayLike,
    y_final: float | None = None,
    y0: float | None = None,
    low: float = 0.1,
    high: float = 0.9,
) -> float:
    """Time from first reaching ``low`` to first reaching ``high`` of the step (10 %-90 %).

    .. math::

        t_r = t_{\\mathrm{high}} - t_{\\mathrm{low}}, \\qquad
        t_{\\alpha} = \\min\\{t : s(t) \\ge \\alpha\\}, \\quad s = \\frac{y - y_0}{y_f - y_0}

    with :math:`t_\\alpha` interpolated linearly between samples. For
    :math:`y = 1 - e^{-t/\\tau}`, :math:`t_r = \\tau\\ln 9`. ``nan`` if ``high`` is never reached.
    """
    t_a, y_a = _ty(t, y)
    lo = _fraction("low", low, closed_low=True)
    hi = _fraction("high", high)
    if not lo < hi:
        raise ProblemError(f"low: must be < high, got low={low!r}, high={high!r}")
    y0_f, yf = _step(y_a, y_final, y0)
    s = (y_a - y0_f) / (yf - y0_f)
    return _first_reach(t_a, s, hi) - _first_reach(t_a, s, lo)


def settling_time(
    t: ArrayLike,
    y: ArrayLike,
    y_final: float | None = None,
    y0: float | None = None,
    band: float = 0.02,
    t0: float | None = None,
) -> float:
    """Time from ``t0`` after which :math:`y` stays within ``band`` of the step around ``y_final``.

    .. math::

        t_s = \\min\\bigl\\{\\tau \\ge t_0 : |y(t) - y_f| \\le \\beta\\,|y_f - y_0|
        \\ \\forall t \\ge \\tau\\bigr\\} - t_0

    (:math:`\\beta` = ``band``, 2 % by default; the last exit is interpolated linearly). For
    :math:`y = 1 - e^{-t/\\tau}`, :math:`t_s = \\tau\\ln(1/\\beta) = \\tau\\ln 50`. ``0`` if ``y``
    starts and stays in the band, ``nan`` if the last sample is outside it (not settled
    within the record). ``t0`` defaults to ``t[0]``.
    """
    t_a, y_a = _ty(t, y)
    beta = _positive("band", band)
    origin = float(t_a[0]) if t0 is None else _scalar("t0", t0)
    y0_f, yf = _step(y_a, y_final, y0)
    keep = t_a >= origin
    if not keep.any():
        raise ProblemError(f"t0: {origin!r} is after the end of the record")
    return _last_exit(t_a[keep], y_a[keep] - yf, beta * abs(yf - y0_f)) - origin


def steady_state_error(y: ArrayLike, r: ArrayLike, fraction: float = 0.1) -> float:
    """Mean tracking error over the last ``fraction`` of the samples.

    .. math::

        e_{ss} = \\frac{1}{m} \\sum_{k=N-m}^{N-1} (r_k - y_k), \\qquad
        m = \\max(1, \\lceil f N \\rceil)

    Signed: positive when the output stays below the reference. Counts samples, so it means
    "the last fraction of the time" for uniformly sampled records.
    """
    y_a = _series("y", y)
    f = _fraction("fraction", fraction)
    r_a = _like("r", r, y_a.size, against="y")
    m = max(1, math.ceil(f * y_a.size))
    return float(np.mean(r_a[-m:] - y_a[-m:]))


# -- disturbance rejection ---------------------------------------------------------------------


def _after(
    t: ArrayLike, y: ArrayLike, ref: ArrayLike, t_d: float
) -> tuple[FloatArray, FloatArray, float]:
    t_a, y_a = _ty(t, y)
    ref_a = _like("ref", ref, t_a.size)
    td = _scalar("t_d", t_d)
    if not (t_a[0] <= td <= t_a[-1]):
        raise ProblemError(
            f"t_d: must lie in [t[0], t[-1]] = [{t_a[0]!r}, {t_a[-1]!r}], got {td!r}"
        )
    keep = t_a >= td
    return t_a[keep], y_a[keep] - ref_a[keep], td


def recovery_time(t: ArrayLike, y: ArrayLike, ref: ArrayLike, t_d: float, band: float) -> float:
    """Time after the disturbance onset ``t_d`` until :math:`|y - r|` stays within ``band``.

    .. math::

        t_{rec} = \\min\\bigl\\{\\tau \\ge t_d : |y(t) - r(t)| \\le \\delta
        \\ \\forall t \\ge \\tau\\bigr\\} - t_d

    :math:`\\delta` = ``band`` is absolute (a disturbance has no step size to scale by). Only
    samples with :math:`t \\ge t_d` count; the last exit is interpolated linearly. ``0`` if
    the output never leaves the band, ``nan`` if it is outside at the end of the record.
    """
    t_a, dev, td = _after(t, y, ref, t_d)
    return _last_exit(t_a, dev, _positive("band", band)) - td


def peak_deviation(t: ArrayLike, y: ArrayLike, ref: ArrayLike, t_d: float) -> float:
    """Largest sampled deviation after the disturbance onset.

    .. math:: \\max_{k : t_k \\ge t_d} |y_k - r_k|
    """
    _, dev, _ = _after(t, y, ref, t_d)
    return float(np.abs(dev).max())


# -- effort ------------------------------------------------------------------------------------


def control_effort(
    t: ArrayLike, u: ArrayLike, u_ref: ArrayLike = 0.0, *, squared: bool = False
) -> float:
    """Integral of the input's distance from ``u_ref`` under a zero-order hold.

    .. math::

        E_1 = \\sum_{k=0}^{N-2} |u_k - u_{\\mathrm{ref},k}|\\,(t_{k+1} - t_k)
        \\quad\\text{or, if ``squared``,}\\quad
        E_2 = \\sum_{k=0}^{N-2} (u_k - u_{\\mathrm{ref},k})^2\\,(t_{k+1} - t_k)

    This is the exact :math:`\\int|u - u_{\\mathrm{ref}}|\\,dt` (or :math:`\\int (u -
    u_{\\mathrm{ref}})^2 dt`) of the held input over the record. Pass the hover input as
    ``u_ref`` to count only the effort spent on control, not on holding the weight.
    """
    t_a = _time(t)
    u_a = _series("u", u)
    if u_a.size != t_a.size:
        raise ProblemError(f"u: length {u_a.size} does not match t (length {t_a.size})")
    d = u_a - _like("u_ref", u_ref, t_a.size)
    f = d**2 if squared else np.abs(d)
    return float(np.sum(f[:-1] * np.diff(t_a)))


def total_variation(u: ArrayLike) -> float:
    """Total variation of the input sequence.

    .. math:: \\mathrm{TV} = \\sum_{k=1}^{N-1} |u_k - u_{k-1}|

    A square wave between :math:`\\pm A` with :math:`m` transitions has :math:`\\mathrm{TV} = 2Am`.
    """
    u_a = _series("u", u)
    return float(np.abs(np.diff(u_a)).sum())


def limit_share(
    t: ArrayLike, u: ArrayLike, lo: float, hi: float, t0: float = 0.0, tol: float = 1e-6
) -> float:
    r"""The share of the samples from :math:`t_0` on with :math:`u` on a limit.

    .. math:: \frac{1}{|K|} \#\{k \in K : u_k \ge hi - tol \ \text{or}\ u_k \le lo + tol\},
        \quad K = \{k : t_k \ge t_0\}

    0 when no sample is at or after :math:`t_0`. The adaptive benchmark takes :math:`t_0` = 2 s
    after a disturbance's onset, :math:`[lo, hi] = [0, T_{max}]` (docs/adaptive.md).
    """
    t_a = _time(t)
    u_a = _like("u", u, t_a.size)
    late = t_a >= float(t0)
    if not late.any():
        return 0.0
    v = u_a[late]
    return float(np.mean((v >= float(hi) - tol) | (v <= float(lo) + tol)))


def oscillating(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, sigma: float, window: float = 8.0
) -> float:
    r"""1.0 if the tracking error oscillates over the last ``window`` seconds, else 0.0.

    .. math:: \operatorname{std}\{y_k - r_k : t_k \ge t_N - w\} > 3\sigma + 0.01

    with :math:`\sigma` the sensor noise (m): three noise standard deviations and a centimetre
    of margin (the issue's "sustained oscillation"; a moving reference is not one, the error
    is what is measured).
    """
    t_a, y_a = _ty(t, y)
    r_a = _like("r", r, t_a.size)
    last = t_a >= t_a[-1] - float(window)
    return float(np.std((y_a - r_a)[last]) > 3.0 * float(sigma) + 0.01)


# -- constraints -------------------------------------------------------------------------------


class ConstraintViolation(NamedTuple):
    """Result of :func:`constraint_violation`."""

    #: Largest violation :math:`\max_k \max(lo_k - u_k,\ u_k - hi_k,\ 0)`, in the units of u.
    max_violation: float
    #: Number of samples (rows of ``u``) violating a bound by more than ``tol``.
    n_violations: int


def constraint_violation(
    u: ArrayLike, lo: ArrayLike = -np.inf, hi: ArrayLike = np.inf, tol: float = 0.0
) -> ConstraintViolation:
    """Largest bound violation and number of violating samples.

    .. math::

        v_k = \\max\\bigl(lo_k - u_k,\\ u_k - hi_k,\\ 0\\bigr), \\qquad
        \\text{max\\_violation} = \\max_k v_k, \\qquad
        \\text{n\\_violations} = \\#\\{k : v_k > \\text{tol}\\}

    Parameters
    ----------
    u
        Input record, shape ``(N,)`` or ``(N, m)`` (one row per sample).
    lo, hi
        Bounds broadcastable to ``u``; ``-inf``/``inf`` mean unbounded.
    tol
        Violations up to ``tol`` (e.g. a solver's feasibility tolerance) are not counted;
        ``max_violation`` is reported regardless.
    """
    try:
        u_a = np.asarray(u, dtype=np.float64)
        lo_a = np.asarray(lo, dtype=np.float64)
        hi_a = np.asarray(hi, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"u, lo, hi: cannot be read as float64 arrays ({err})") from err
    if u_a.ndim not in (1, 2) or u_a.shape[0] == 0:
        raise ProblemError(f"u: expected a non-empty (N,) or (N, m) array, got shape {u_a.shape}")
    if not np.isfinite(u_a).all():
        raise ProblemError("u: contains non-finite values")
    if np.isnan(lo_a).any() or np.isposinf(lo_a).any():
        raise ProblemError("lo: contains NaN or +inf")
    if np.isnan(hi_a).any() or np.isneginf(hi_a).any():
        raise ProblemError("hi: contains NaN or -inf")
    tol_f = _scalar("tol", tol)
    if tol_f < 0.0:
        raise ProblemError(f"tol: must be >= 0, got {tol!r}")
    try:
        lo_b, hi_b = np.broadcast_to(lo_a, u_a.shape), np.broadcast_to(hi_a, u_a.shape)
    except ValueError as err:
        raise ProblemError(f"lo, hi: do not broadcast to u's shape {u_a.shape}") from err
    if (lo_b > hi_b).any():
        raise ProblemError("lo: exceeds hi somewhere")
    v = np.maximum(np.maximum(lo_b - u_a, u_a - hi_b), 0.0)
    per_sample = v if v.ndim == 1 else v.max(axis=1)
    return ConstraintViolation(float(per_sample.max()), int((per_sample > tol_f).sum()))


# -- compute time ------------------------------------------------------------------------------


class ComputeTimeStats(NamedTuple):
    """Result of :func:`compute_time_stats` (times in the units of the input, e.g. seconds)."""

    median: float
    p99: float
    max: float
    #: Number of steps whose compute time exceeded the sampling period (missed deadline).
    n_miss: int
    #: ``n_miss / N``.
    miss_fraction: float


def compute_time_stats(times: ArrayLike, dt: float) -> ComputeTimeStats:
    """Summary of per-step compute times against the real-time deadline ``dt``.

    Median and 99th percentile use :func:`numpy.percentile` (linear interpolation). A step
    misses its deadline when :math:`t_k > \\Delta t` (strictly: using the whole period is on
    time).
    """
    x = _series("times", times)
    if (x < 0).any():
        raise ProblemError("times: contains negative values")
    period = _positive("dt", dt)
    n_miss = int((x > period).sum())
    return ComputeTimeStats(
        median=float(np.median(x)),
        p99=float(np.percentile(x, 99)),
        max=float(x.max()),
        n_miss=n_miss,
        miss_fraction=n_miss / x.size,
    )


# -- summary -----------------------------------------------------------------------------------


def summarize(
    t: ArrayLike,
    y: ArrayLike,
    r: ArrayLike,
    u: ArrayLike | None = None,
    *,
    band: float = 0.02,
    fraction: float = 0.1,
    u_ref: ArrayLike = 0.0,
    u_bounds: tuple[ArrayLike, ArrayLike] | None = None,
) -> dict[str, float]:
    """The tracking metrics of one step-response record, and effort metrics if ``u`` is given.

    The step runs from ``y[0]`` to the final reference ``r[-1]`` (the setpoint, not the value
    reached, so offset shows up in overshoot and settling). If they coincide (no step, e.g. a
    pure disturbance run) the step metrics are ``nan``.

    Returns
    -------
    dict
        ``iae, ise, itae, overshoot, rise_time, settling_time, steady_state_error`` and, with
        ``u``: ``control_effort, total_variation``; with ``u_bounds = (lo, hi)`` also
        ``max_violation, n_violations``. All values are floats.
    """
    t_a, y_a = _ty(t, y)
    r_a = _like("r", r, t_a.size)
    out: dict[str, float] = {
        "iae": iae(t_a, y_a, r_a),
        "ise": ise(t_a, y_a, r_a),
        "itae": itae(t_a, y_a, r_a),
    }
    y0, yf = float(y_a[0]), float(r_a[-1])
    if yf != y0:
        out["overshoot"] = overshoot(y_a, yf, y0)
        out["rise_time"] = rise_time(t_a, y_a, yf, y0)
        out["settling_time"] = settling_time(t_a, y_a, yf, y0, band=band)
    else:
        out["overshoot"] = out["rise_time"] = out["settling_time"] = math.nan
    out["steady_state_error"] = steady_state_error(y_a, r_a, fraction)
    if u is not None:
        out["control_effort"] = control_effort(t_a, u, u_ref)
        out["total_variation"] = total_variation(u)
        if u_bounds is not None:
            cv = constraint_violation(u, u_bounds[0], u_bounds[1])
            out["max_violation"] = cv.max_violation
            out["n_violations"] = float(cv.n_violations)
    return out
