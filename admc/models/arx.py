"""ARX models, eqs (3)-(7), and their step responses as CasADi Functions of the parameters.

.. math::

    A(z) y(t) = B(z) u(t) + e(t), \\qquad
    A(z) = 1 + a_1 z^{-1} + \\dots + a_{n_a} z^{-n_a}, \\qquad
    B(z) = b_1 z^{-1} + \\dots + b_{n_b} z^{-n_b}

The step response is built once per ``(n_a, n_b, n)`` as a CasADi ``Function`` of
:math:`\\theta = [a_1 \\dots a_{n_a}, b_1 \\dots b_{n_b}]` and re-evaluated whenever the
parameters change: the adaptive controller hands it the RLS estimate every sample.

The regressor form of eqs (3)-(5), :math:`y(k) = \\varphi(k)^\\top\\theta + e(k)` (eq. (8)), is
built online by :class:`ARXRegressor` (for RLS, :mod:`admc.estimation.rls`) and stacked over a
record by :func:`arx_regressors` (for batch least squares, :mod:`admc.models.identification`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca

if TYPE_CHECKING:  # imported where used: python-control costs ~1 s to import
    import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import logm

from .._validate import MAX_MAGNITUDE, MAX_MODEL_LENGTH, integer, real, size, vector
from ..exceptions import ProblemError

FloatArray = NDArray[np.float64]

#: The paper's identified model, eqs (6)-(7), sampled at 0.025 s (§4).
PAPER_A = (-1.811, 0.8147)
PAPER_B = (0.0044,)
PAPER_DT = 0.025
#: The longest step response :meth:`ARXModel.step_response` evaluates: the declared limit on a
#: model's length, :data:`admc._validate.MAX_MODEL_LENGTH`.
MAX_STEP_SAMPLES = MAX_MODEL_LENGTH
#: The most operations :func:`step_response_function` unrolls, ``n (na + nb)``: building the
#: CasADi expression costs about 0.1 ms an operation, so 30,000 take a few seconds (3,750
#: samples of the order-4 loop model, 10,000 of the paper's ARX(2,1)).
MAX_UNROLLED = 30_000
#: :meth:`ARXModel.step_response` evaluates the CasADi Function up to ``n (na + nb)`` of this
#: many operations (the shipped loops' models: 300 samples of the paper's ARX, 288 of the loop
#: model; built in a fraction of a second, cached) and scipy's ``lfilter`` beyond.
CASADI_STEP_OPERATIONS = 5_000
#: The highest polynomial order accepted.
MAX_ORDER = 1000
#: The largest ARX order (or number of parameters) :class:`ARXRegressor` and
#: :func:`arx_regressors` accept: ``admc.estimation.rls.MAX_PARAMS``, the bound of RLS.
MAX_PARAMS = 10_000


@lru_cache(maxsize=64)
def step_response_function(na: int, nb: int, n: int) -> ca.Function:
    """CasADi Function ``theta -> s`` giving the first ``n`` step-response samples.

    Unrolls the difference equation :math:`y(k) = -\\sum_i a_i y(k-i) + \\sum_j b_j u(k-j)`
    with :math:`u(k) = 1` for :math:`k \\ge 0` and zero initial conditions, so that
    ``s[0]`` is :math:`y(1) = b_1`, the output one sample after the unit step.

    Parameters
    ----------
    na, nb
        Orders of :math:`A(z)` and :math:`B(z)` (``na >= 0``, ``nb >= 1``).
    n
        Number of samples ``s(1) ... s(n)``, at most :func:`max_unrolled_samples`.
    """
    na, nb = _orders(na, nb)
    n = size("n", n, max_unrolled_samples(na, nb), "samples unrolled for this order")
    theta = ca.SX.sym("theta", na + nb)
    a = [theta[i] for i in range(na)]
    b = [theta[na + j] for j in range(nb)]
    y: list[ca.SX] = []  # y[k-1] is y(k), k >= 1; y(k) = 0 for k <= 0
    for k in range(1, n + 1):
        yk = ca.SX(0)
        for j, bj in enumerate(b, start=1):
            if k - j >= 0:  # u(k-j) = 1
                yk += bj
        for i, ai in enumerate(a, start=1):
            if k - i >= 1:
                yk -= ai * y[k - i - 1]
        y.append(yk)
    return ca.Function("step_response", [theta], [ca.vertcat(*y)], ["theta"], ["s"])


def max_unrolled_samples(na: int, nb: int) -> int:
    """The longest step response :func:`step_response_function` builds for these orders:
    :data:`MAX_UNROLLED` operations, ``n (na + nb)``, and at most :data:`MAX_STEP_SAMPLES`."""
    return min(MAX_STEP_SAMPLES, MAX_UNROLLED // max(na + nb, 1))


def _vector(name: str, value: object, min_len: int) -> tuple[float, ...]:
    arr = vector(name, value, min_length=min_len, max_abs=MAX_MAGNITUDE)
    return tuple(float(v) for v in arr)


def _orders(na: object, nb: object) -> tuple[int, int]:
    return integer("na", na, low=0, high=MAX_ORDER), integer("nb", nb, low=1, high=MAX_ORDER)


@dataclass(frozen=True)
class ARXModel:
    """Discrete-time ARX model :math:`A(z)y = B(z)u` (eqs 3-5) with zero input delay.

    Parameters
    ----------
    a
        :math:`[a_1, \\dots, a_{n_a}]` (may be empty: a pure FIR model).
    b
        :math:`[b_1, \\dots, b_{n_b}]`, at least one coefficient.
    dt
        Sampling time in seconds.
    """

    a: tuple[float, ...]
    b: tuple[float, ...]
    dt: float

    def __post_init__(self) -> None:
        a = self.a
        empty = isinstance(a, list | tuple) and len(a) == 0
        object.__setattr__(self, "a", () if empty else _vector("a", a, 0))
        object.__setattr__(self, "b", _vector("b", self.b, 1))
        if len(self.a) > MAX_ORDER or len(self.b) > MAX_ORDER:
            raise ProblemError(f"a, b: orders above {MAX_ORDER} are not supported")
        object.__setattr__(self, "dt", real("dt", self.dt, low=0.0, low_open=True))

    @classmethod
    def paper(cls) -> ARXModel:
        """The paper's identified model, eqs (6)-(7), at the §4 sampling time of 0.025 s.

        :math:`A(z) = 1 - 1.811 z^{-1} + 0.8147 z^{-2}`, :math:`B(z) = 0.0044 z^{-1}`.
        """
        return cls(PAPER_A, PAPER_B, PAPER_DT)

    @classmethod
    def from_theta(cls, theta: np.ndarray, na: int, nb: int, dt: float) -> ARXModel:
        """Build from :math:`\\theta = [a_1 \\dots a_{n_a}, b_1 \\dots b_{n_b}]` (the RLS order).

        ``theta`` must be a 1-d sequence of exactly ``na + nb`` values.
        """
        na, nb = _orders(na, nb)
        theta = np.array(vector("theta", theta, max_abs=MAX_MAGNITUDE))
        if theta.size != na + nb:
            raise ProblemError(
                f"theta: expected {na + nb} values for na={na}, nb={nb}, got {theta.size}"
            )
        return cls(tuple(theta[:na]), tuple(theta[na:]), dt)

    @property
    def na(self) -> int:
        """Order of :math:`A(z)`."""
        return len(self.a)

    @property
    def nb(self) -> int:
        """Order of :math:`B(z)`."""
        return len(self.b)

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector :math:`[a_1 \\dots a_{n_a}, b_1 \\dots b_{n_b}]`."""
        return np.array(self.a + self.b)

    @property
    def poles(self) -> np.ndarray:
        """Roots of :math:`z^{n_a} A(z)`."""
        return np.roots(np.r_[1.0, self.a]) if self.na else np.zeros(0)

    @property
    def is_stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    @property
    def dc_gain(self) -> float:
        """:math:`B(1)/A(1)` (``inf`` for a pole at 1)."""
        den = 1.0 + sum(self.a)
        return float(sum(self.b) / den) if den != 0 else float("inf")

    def step_response(self, n: int) -> np.ndarray:
        """Step-response coefficients :math:`s(1) \\dots s(n)` as a length-``n`` array.

        ``s[0]`` is the output one sample after a unit step applied at sample 0. Evaluated by
        the cached CasADi Function :func:`step_response_function` of :attr:`theta` up to
        :data:`CASADI_STEP_OPERATIONS` (the loops' own models), beyond by scipy's ``lfilter``
        on a unit step (the same values to rounding): building the Function costs ~0.1 ms per
        sample and parameter (351 s for 100,000 samples of the loop model).

        Raises
        ------
        ProblemError
            ``n`` is not an integer in ``1 … MAX_STEP_SAMPLES``, or the response of an unstable
            model reaches :data:`admc._validate.MAX_MAGNITUDE` (1e100) within ``n`` samples
            (it would overflow to ``inf`` soon after; no controller can use it).
        """
        n = size("n", n, MAX_STEP_SAMPLES, "a model's length")
        with np.errstate(over="ignore", invalid="ignore"):
            if n * (self.na + self.nb) <= CASADI_STEP_OPERATIONS:
                fun = step_response_function(self.na, self.nb, n)
                s = np.asarray(fun(self.theta), dtype=np.float64).ravel()
            else:
                from scipy.signal import lfilter

                out = lfilter(np.r_[0.0, self.b], np.r_[1.0, self.a], np.ones(n + 1))
                s = np.asarray(out[1:], dtype=np.float64)
        if not (np.isfinite(s).all() and float(np.abs(s).max()) < MAX_MAGNITUDE):
            k = int(np.argmax(~(np.abs(s) < MAX_MAGNITUDE)))
            raise ProblemError(
                f"n: the step response of this model (poles {np.round(self.poles, 4).tolist()}) "
                f"reaches magnitude {MAX_MAGNITUDE:g} at sample {k + 1} of {n}"
            )
        return s

    def resample(self, dt: float) -> ARXModel:
        """The zero-order-hold equivalent of this model at another sampling time.

        The model is taken as the ZOH discretisation of a continuous system: its state-space
        matrices are mapped back with the matrix logarithm,
        :math:`A_c = \\log(A_d)/T`, :math:`B_c = (A_d - I)^{-1} A_c B_d`, and discretised again at
        ``dt``. Step responses then agree at every common instant. Needs poles off the
        negative real axis (a real logarithm); the result has ``nb = na``.
        """
        from scipy.signal import BadCoefficients

        new_dt = real("dt", dt, low=0.0, low_open=True)
        if (
            self.na == 0
            or np.any(np.abs(self.poles) == 0)
            or np.any((np.abs(self.poles.imag) < 1e-12) & (self.poles.real < 0))
        ):
            raise ProblemError(
                "dt: cannot resample a model with poles at 0 or on the negative real axis"
            )
        if np.any(np.abs(self.poles - 1.0) < 1e-9):
            raise ProblemError(
                "dt: cannot resample a model with a pole at z = 1 (an integrator: "
                "A_d - I is singular in the ZOH inversion)"
            )
        order = max(self.na, self.nb)
        num = np.zeros(order + 1)
        num[1 : self.nb + 1] = self.b
        den = np.r_[1.0, self.a, np.zeros(order - self.na)]
        with warnings.catch_warnings():  # scipy warns on tiny leading coefficients at small dt
            warnings.simplefilter("ignore", BadCoefficients)
            # nb > na pads the realisation with poles at 0 (the input's extra delays), which have
            # no logarithm: logm warns and regularises them to a pole at about -46/dt, which
            # discretises back to ~1e-40, the delay (tests/test_identification.py checks the
            # step response at every common instant)
            warnings.filterwarnings("ignore", message="The logm input matrix is exactly singular")
            try:
                with np.errstate(all="ignore"):
                    return self._resample(num, den, order, new_dt)
            except (np.linalg.LinAlgError, ValueError, OverflowError) as err:  # ProblemError too
                raise ProblemError(
                    f"dt: resampling at dt = {new_dt!r} gives no representable model "
                    f"({type(err).__name__}: {err})"
                ) from err

    def _resample(self, num: np.ndarray, den: np.ndarray, order: int, new_dt: float) -> ARXModel:
        from scipy.signal import cont2discrete, ss2tf, tf2ss

        A_d, B_d, C, D = tf2ss(num, den)
        A_c = np.real(logm(A_d)) / self.dt
        B_c = np.linalg.solve(A_d - np.eye(order), A_c @ B_d)
        A2, B2, C2, D2, _ = cont2discrete((A_c, B_c, C, D), new_dt, method="zoh")
        num2, den2 = ss2tf(A2, B2, C2, D2)
        num2 = np.ravel(num2) / den2[0]
        den2 = np.ravel(den2) / den2[0]
        return ARXModel(tuple(den2[1:]), tuple(num2[1:]), new_dt)

    def to_tf(self) -> control.TransferFunction:
        """:math:`B(z)/A(z)` as a discrete ``control.TransferFunction`` with ``dt``."""
        import control

        order = max(self.na, self.nb)
        num = np.zeros(order + 1)
        num[1 : self.nb + 1] = self.b
        den = np.zeros(order + 1)
        den[0] = 1.0
        den[1 : self.na + 1] = self.a
        return control.tf(num, den, self.dt)

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Run the difference equation from rest: ``y[k]`` depends on ``u[:k]``.

        Parameters
        ----------
        u
            Input sequence ``u(0) ... u(N-1)``.

        Returns
        -------
        numpy.ndarray
            Output ``y(0) ... y(N-1)`` (``y(0) = 0``).
        """
        from scipy.signal import lfilter

        u = np.array(vector("u", np.ravel(u) if isinstance(u, np.ndarray) else u))
        if u.size == 0:  # no input, no output (lfilter refuses an empty signal)
            return np.zeros(0)
        return np.asarray(lfilter(np.r_[0.0, self.b], np.r_[1.0, self.a], u), dtype=np.float64)


class ARXRegressor:
    """Regressor of the ARX model, eqs. (3)-(5), built online from past outputs and inputs.

    With :math:`\\theta = [a_1, \\dots, a_{n_a}, b_1, \\dots, b_{n_b}]`,

    .. math::

        \\varphi(k) = [-y(k-1), \\dots, -y(k-n_a),\\; u(k-1), \\dots, u(k-n_b)]^\\top,
        \\qquad y(k) = \\varphi(k)^\\top\\theta + e(k),

    which is :math:`A(z)y = B(z)u + e` with :math:`A = 1 + a_1z^{-1} + \\dots`,
    :math:`B = b_1z^{-1} + \\dots`. For the paper's model, eqs. (6)-(7), ``na=2, nb=1``.

    Use per sample :math:`k`: ``phi = reg.phi()`` (uses data up to :math:`k-1`), then
    ``rls.update(phi, y_k)``, decide :math:`u(k)`, then ``reg.push(y_k, u_k)``.

    Parameters
    ----------
    na, nb
        Orders of :math:`A` and :math:`B` (``na >= 0``, ``nb >= 0``, ``na + nb >= 1``).
    y_init, u_init
        Value assumed for every sample before the first :meth:`push` (default 0).
    """

    __slots__ = ("_buf", "_na", "_nb")

    def __init__(self, na: int, nb: int, *, y_init: float = 0.0, u_init: float = 0.0) -> None:
        self._na, self._nb = _regressor_orders(na, nb)
        y0 = real("y_init", y_init, allow_inf=True)
        u0 = real("u_init", u_init, allow_inf=True)
        if not math.isfinite(y0):
            raise ProblemError(f"y_init: must be finite, got {y_init!r}")
        if not math.isfinite(u0):
            raise ProblemError(f"u_init: must be finite, got {u_init!r}")
        self._buf = np.concatenate([np.full(self._na, -y0), np.full(self._nb, u0)])

    @property
    def na(self) -> int:
        """Order of :math:`A(z)`."""
        return self._na

    @property
    def nb(self) -> int:
        """Order of :math:`B(z)`."""
        return self._nb

    @property
    def n_params(self) -> int:
        """:math:`n_a + n_b`, the length of :math:`\\varphi`."""
        return self._na + self._nb

    def phi(self) -> FloatArray:
        """:math:`\\varphi(k)` from the pushed past (a fresh array, safe to keep)."""
        return self._buf.copy()

    def push(self, y: float, u: float) -> None:
        """Record :math:`y(k)` and :math:`u(k)` so the next :meth:`phi` is :math:`\\varphi(k+1)`."""
        na, buf = self._na, self._buf
        if na:
            buf[1:na] = buf[: na - 1]
            buf[0] = -float(y)
        if self._nb:
            buf[na + 1 :] = buf[na:-1]
            buf[na] = float(u)

    def __repr__(self) -> str:
        return f"ARXRegressor(na={self._na}, nb={self._nb})"


def arx_regressors(
    u: ArrayLike | Sequence[float], y: ArrayLike | Sequence[float], na: int, nb: int
) -> tuple[FloatArray, FloatArray]:
    """Stack the ARX regressors of a record for batch least squares.

    Parameters
    ----------
    u, y
        Input and output records of equal length :math:`N`.
    na, nb
        Orders of :math:`A(z)` and :math:`B(z)`, as for :class:`ARXRegressor`.

    Returns
    -------
    Phi : numpy.ndarray
        Shape ``(N - m, na + nb)`` with :math:`m = \\max(n_a, n_b)`; row :math:`j` is
        :math:`\\varphi(m + j)^\\top` (only samples whose whole past is in the record).
    Y : numpy.ndarray
        Shape ``(N - m,)``, :math:`Y_j = y(m + j)`, so that ``Y ≈ Phi @ theta``.
    """
    na_i, nb_i = _regressor_orders(na, nb)
    u_a = np.array(vector("u", u, max_abs=MAX_MAGNITUDE))
    y_a = np.array(vector("y", y, max_abs=MAX_MAGNITUDE))
    if u_a.shape != y_a.shape:
        raise ProblemError(f"u, y: lengths differ ({u_a.size} != {y_a.size})")
    m = max(na_i, nb_i)
    n_rows = y_a.size - m
    if n_rows < 1:
        raise ProblemError(f"y: needs more than max(na, nb) = {m} samples, got {y_a.size}")
    cols = [-y_a[m - i : m - i + n_rows] for i in range(1, na_i + 1)]
    cols += [u_a[m - i : m - i + n_rows] for i in range(1, nb_i + 1)]
    return np.column_stack(cols), y_a[m:].copy()


def _regressor_orders(na: object, nb: object) -> tuple[int, int]:
    """Orders of a regressor: ``na, nb >= 0`` (at most :data:`MAX_PARAMS`), ``na + nb >= 1``."""
    na_i = integer("na", na, low=0, high=MAX_PARAMS)
    nb_i = integer("nb", nb, low=0, high=MAX_PARAMS)
    if na_i + nb_i < 1:
        raise ProblemError("na, nb: na + nb must be >= 1")
    return na_i, nb_i
