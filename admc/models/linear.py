r"""The linear altitude loop: its own step-response models, and the margins of a cascade on it.

DMC and ADMC command the altitude set-point of the PID loop (docs/loops.md). At hover that loop
is linear: the ZOH altitude channel :math:`G(z) = \frac{\Delta t^2}{2m}\frac{z+1}{(z-1)^2}` and
the PID's :math:`U = C_r R - C_y Y` (:mod:`admc.models.pid`). Its models, all exact for the
unsaturated
loop and built with python-control from the polynomials:

- :func:`loop_model`: command to altitude, :math:`T(z) = C_r G / (1 + C_y G)`, an ARX of order
  4 (poles ≈ 0.976, 0.960, 0.752 ± 0.074j at 0.025 s; DC gain 1 from the integral action). The
  default internal model of :func:`admc.dmc_loop`, in place of the paper's eqs (6)-(7), which
  describe the authors' Simulink loop;
- :func:`force_responses`: a unit vertical force to altitude, :math:`G/(1 + C_y G)`, and to
  thrust, :math:`-C_y G/(1 + C_y G)`, with the command held: eq. (17)'s :math:`\mathbf s^d`.

:func:`cascade_margins` treats a cascade's outer controller as the linear controller it is with
no bound active (the DMC's state is its free response and last input; the observer's, its
estimate) and gives the gain and phase margins of the loop broken at the altitude command (the
outer loop: the DMC against the PID loop) and at the altitude measurement (everything against
the bare plant), with the spectral radius of the closed loop.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: python-control costs ~1 s to import
    import control
import numpy as np

from .._validate import MAX_HORIZON, boolean, instance, optional, size
from ..exceptions import InputTypeError, ProblemError
from .arx import ARXModel
from .frequency import (
    Network,
    Response,
    dmc_frequency_response,
    dmc_gains,
    loop_crossings,
    margin_grid,
    spectral_radius,
)
from .pid import PIDGains, _closed_loop_polynomials, _plant_polynomials
from .quadrotor import QuadrotorParams

#: The longest :func:`force_responses` (python-control simulates it: ~0.1 ms a sample, 7 s for
#: 100,000).
MAX_FORCE_SAMPLES = MAX_HORIZON
#: The longest DMC model :func:`cascade_margins` linearises: its state-space form is dense in
#: the model's samples and python-control's interconnection grows as their cube (here, loaded:
#: 288 samples, the default loop's, 14 s; 400, 68 s; 1,000, 430 s).
MAX_LINEARISED_SAMPLES = 400
#: The longest DMC model the fast path (``cascade_margins(method="fast")``) takes: it never
#: forms the interconnection, but the spectral radius is an eigenvalue problem dense in the
#: model's samples (CPU, one thread: 288 samples 0.14 s, 600 1.0 s, 1,000 2.3 s, 2,000 10 s).
#: A slower PID (``pid_tuning={"omega": 1.5}``) needs 451 samples to settle.
MAX_FAST_SAMPLES = 1000
#: The most frequencies :func:`cascade_margins` evaluates.
MAX_FREQUENCIES = 100_000


def _loop_arguments(gains: object, params: object) -> QuadrotorParams:
    """``gains`` a :class:`PIDGains`, ``params`` a :class:`QuadrotorParams` or None (the
    default vehicle)."""
    instance("gains", gains, PIDGains, "admc.models.pid.PIDGains (a PID's .gains)")
    checked = optional(instance, "params", params, cls=QuadrotorParams, what="QuadrotorParams")
    return QuadrotorParams() if checked is None else checked


def _arx_from_polynomials(num: np.ndarray, den: np.ndarray, dt: float) -> ARXModel:
    """:math:`N(z)/D(z)` in descending powers of z, strictly proper, as an ARX in
    :math:`z^{-1}` (``b`` padded to the order of ``den``)."""
    num = np.trim_zeros(np.asarray(num, dtype=np.float64), "f")
    den = np.asarray(den, dtype=np.float64)
    lead = den[0]
    order = den.size - 1
    if num.size > order:
        raise ProblemError("model: not strictly proper")
    b = np.r_[np.zeros(order - num.size), num / lead]
    return ARXModel(tuple(den[1:] / lead), tuple(b), dt)


def loop_model(gains: PIDGains, params: QuadrotorParams | None = None) -> ARXModel:
    r"""The PID loop from altitude command to altitude, :math:`T(z) = C_r G/(1 + C_y G)`, as an
    ARX model (order 4, ``nb = na``) at the PID's sampling time.

    Exact for the unsaturated loop at hover (identification at small amplitude recovers it,
    docs/loops.md); its step response is the DMC's :math:`\mathbf s^u`.
    """
    params = _loop_arguments(gains, params)
    num_r, _, _, num_g, _, den = _closed_loop_polynomials(gains, params)
    return _arx_from_polynomials(np.polymul(num_r, num_g), den, gains.dt)


def force_transfer_functions(
    gains: PIDGains, params: QuadrotorParams | None = None
) -> tuple[control.TransferFunction, control.TransferFunction]:
    r"""A vertical force :math:`F` (N, up) into the PID loop with the command held: to altitude
    :math:`G/(1 + C_y G)` and to thrust :math:`-C_y G/(1 + C_y G)` (deviation from hover)."""
    import control

    params = _loop_arguments(gains, params)
    _, num_y, den_c, num_g, _, den = _closed_loop_polynomials(gains, params)
    to_h = control.tf(np.polymul(den_c, num_g), den, gains.dt)
    to_u = control.tf(-np.polymul(num_y, num_g), den, gains.dt)
    return to_h, to_u


def force_responses(
    gains: PIDGains, params: QuadrotorParams | None = None, n: int = 400
) -> tuple[np.ndarray, np.ndarray]:
    r"""Step responses to a unit force, ``(s_d, s_dz)``, in the conventions of
    :class:`admc.DMC`'s ``disturbance_response`` and ``disturbance_output_response``:
    ``s_d[i-1]`` is the altitude :math:`i` samples after the step (:math:`i \ge 1`),
    ``s_dz[j]`` the thrust :math:`j` samples after it (:math:`j \ge 0`, ``s_dz[0] = 0``).
    ``n``: 2 … :data:`MAX_FORCE_SAMPLES`."""
    import control

    n = size("n", n, MAX_FORCE_SAMPLES, "a force response's length", low=2)
    to_h, to_u = force_transfer_functions(gains, params)
    t = np.arange(n + 1) * gains.dt
    _, yh = control.step_response(to_h, T=t)
    _, yu = control.step_response(to_u, T=t)
    return np.ravel(yh)[1:].astype(np.float64), np.ravel(yu)[:n].astype(np.float64)


# --------------------------------------------------------------------------- linear controllers


def dmc_state_space(
    dmc: Any, dt: float | bool = True, alpha: float | None = None
) -> control.StateSpace:
    r"""The unconstrained :class:`admc.DMC` as a discrete state-space system.

    Inputs ``[y, d]`` (the measurement and the level given to ``feed_forward``; the set-point
    is 0, deviation variables), output the manipulated variable :math:`u(k)`. State: the free
    response :math:`y^0(k \dots k+M-1)`, :math:`u(k-1)` and :math:`d(k-1)`. One sample is
    exactly :meth:`admc.DMC.step` with no bound active (scalar set-point):

    .. math::

        y^{0\prime} = y^0 + \mathbf s^d (d - d^-), \quad
        \Delta u = \mathbf h_1^\top\big(\boldsymbol\alpha\, y - \mathbf y^{0\prime}_{1..p}
            - (y - y^{0\prime}_0)\mathbf 1\big), \quad
        y^{0+} = \mathrm{shift}(y^{0\prime}) + \mathbf s\,\Delta u, \quad u = u^- + \Delta u

    with :math:`\mathbf h_1` the first row of :math:`H` (eq. 20) and
    :math:`\boldsymbol\alpha_i = \alpha^i` (eq. 16 with a constant set-point); ``alpha``
    overrides the DMC's own :math:`\alpha` (e.g. the one of an ADMC mode it is not in).
    """
    import control

    s, sd, kx, ky = dmc_gains(dmc, alpha)
    m = s.size
    n = m + 2  # [y0, u_prev, d_prev]
    shift = np.zeros((m, m))
    shift[np.arange(m - 1), np.arange(1, m)] = 1.0
    shift[m - 1, m - 1] = 1.0
    # y0' = y0 + sd (d - d_prev);  du = kx y0' + ky y
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    # rows of y0+ = shift y0' + s du = (shift + s kx) y0'  + s ky y
    T = shift + np.outer(s, kx)
    A[:m, :m] = T
    A[:m, m + 1] = -(T @ sd)
    B[:m, 0] = s * ky
    B[:m, 1] = T @ sd
    # u+ = u_prev + du
    A[m, :m] = kx
    A[m, m] = 1.0
    A[m, m + 1] = -(kx @ sd)
    B[m, 0] = ky
    B[m, 1] = kx @ sd
    # d_prev+ = d
    B[m + 1, 1] = 1.0
    C = A[m : m + 1, :].copy()
    D = B[m : m + 1, :].copy()
    return control.ss(A, B, C, D, dt)


def observer_state_space(observer: Any) -> control.StateSpace:
    r"""The :class:`admc.estimation.kalman.ForceObserver` as a state-space system: inputs
    ``[y, u1]``
    (altitude, applied thrust deviation), output :math:`\hat F(k)`; state
    :math:`[\hat x(k-1), u_1(k-1)]`."""
    import control

    A, B, K = observer.A, observer.B, observer.K
    IKC = np.eye(3) - np.outer(K, observer.C)
    Ao = np.zeros((4, 4))
    Ao[:3, :3] = IKC @ A
    Ao[:3, 3] = IKC @ B
    Bo = np.zeros((4, 2))
    Bo[:3, 0] = K
    Bo[3, 1] = 1.0
    Co = Ao[2:3, :].copy()
    Do = Bo[2:3, :].copy()
    return control.ss(Ao, Bo, Co, Do, observer.dt)


def filter_state_space(estimator: Any, fast: bool = False) -> control.StateSpace:
    r"""The :class:`admc.estimation.vertical.VerticalKalman` (no fault) as a state-space system.

    Inputs ``[y, u1]`` (altitude, applied thrust deviation), outputs ``[h, F]``
    (:math:`\hat h(k)`, :math:`\hat F(k)`); state the prior :math:`x^-(k)`:

    .. math::

        \hat x(k) = (I - KC)\,x^-(k) + K y(k), \qquad
        x^-(k+1) = A\hat x(k) + B u_1(k),

    with the slow gain, or the fast one (``fast``, the ``disturbance`` mode)."""
    import control

    A, B, C = estimator.A, estimator.B, estimator.C
    K = estimator.K_fast if fast else estimator.K
    IKC = np.eye(3) - np.outer(K, C)
    Af = A @ IKC
    Bf = np.column_stack([A @ K, B])
    Cf = np.vstack([C @ IKC, IKC[2]])
    Df = np.array([[C @ K, 0.0], [K[2], 0.0]])
    return control.ss(Af, Bf, Cf, Df, estimator.dt)


def feed_forward_state_space(adaptation: Any, estimator: Any, fast: bool) -> control.StateSpace:
    r"""The force fed forward by :class:`admc.adaptive.physical.PhysicalAdaptation` as a system
    from :math:`\hat F` to the thrust's feed-forward change :math:`-F_{ff}`: the low-pass of
    nominal mode, or :math:`-\hat F` itself in ``disturbance`` mode (``fast``)."""
    import control

    dt = estimator.dt
    if fast:
        return control.ss([], [], [], [[-1.0]], dt)
    tau = adaptation.feed_forward_tau(estimator.sigma_y)
    b = dt / (dt + tau)  # q(k+1) = (1 - b) q(k) + b F(k); output (1 - b) q + b F
    return control.ss([[1.0 - b]], [[b]], [[-(1.0 - b)]], [[-b]], dt)


# --------------------------------------------------------------------------- margins


@dataclass(frozen=True)
class Margins:
    """Gain and phase margins of one loop break (python-control ``stability_margins`` on the
    loop's frequency response).

    ``gain_margin_db`` is the upper margin (how much the loop gain may grow),
    ``lower_gain_margin_db`` the lower one (how much it may shrink; the altitude loop is
    conditionally stable), ``inf`` / ``-inf`` when the phase never crosses -180° there.
    """

    gain_margin_db: float
    lower_gain_margin_db: float
    phase_margin: float
    crossover_frequency: float


@dataclass(frozen=True)
class CascadeMargins:
    """Margins of a cascade on the linear loop, and its closed-loop spectral radius.

    ``outer`` breaks the loop at the altitude command (the outer controller against the PID
    loop, the plant it was designed for); ``sensor`` at the altitude measurement, which feeds
    both controllers (everything against the bare plant). ``spectral_radius`` is the largest
    closed-loop pole modulus, leaving out the modes at exactly 1 that no output sees (eq. 19's
    correction makes a constant added to the free response invisible): < 1 means stable.
    """

    outer: Margins
    sensor: Margins
    spectral_radius: float

    @property
    def stable(self) -> bool:
        """``spectral_radius < 1``."""
        return self.spectral_radius < 1.0

    @property
    def worst_phase_margin(self) -> float:
        """The smaller phase margin of the two breaks (degrees)."""
        return min(self.outer.phase_margin, self.sensor.phase_margin)

    @property
    def worst_gain_margin_db(self) -> float:
        """The smallest gain margin of the two breaks in either direction (dB): the upper
        margins and the lower ones' magnitudes (the loop is conditionally stable)."""
        return min(
            self.outer.gain_margin_db,
            -self.outer.lower_gain_margin_db,
            self.sensor.gain_margin_db,
            -self.sensor.lower_gain_margin_db,
        )


def _margins(loop: control.StateSpace, dt: float, n_freq: int) -> Margins:
    """The reference path: ``loop`` evaluated on the grid, margins from python-control's
    ``stability_margins`` on that data (it refines the crossings on a spline through it)."""
    import control

    w = margin_grid(dt, n_freq)
    resp = control.frequency_response(loop, w)
    frd = control.frd(np.ravel(resp.complex), w)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, _, wc, _ = control.stability_margins(frd, returnall=True)
    return _margins_of(gm, pm, wc)


def _margins_of(gm: Any, pm: Any, wc: Any) -> Margins:
    """:class:`Margins` from all the crossings' gain margins (absolute), phase margins and
    gain-crossover frequencies."""
    gm = np.atleast_1d(np.asarray(gm, dtype=float))
    pm = np.atleast_1d(np.asarray(pm, dtype=float))
    wc = np.atleast_1d(np.asarray(wc, dtype=float))
    gm = gm[np.isfinite(gm) & (gm > 0)]
    up, lo = gm[gm > 1.0], gm[gm < 1.0]
    if pm.size:
        i = int(np.argmin(np.abs(pm)))
        pm_deg, w_c = float(pm[i]), float(wc[i])
    else:
        pm_deg, w_c = math.inf, math.nan
    return Margins(
        gain_margin_db=float(20 * np.log10(up.min())) if up.size else math.inf,
        lower_gain_margin_db=float(20 * np.log10(lo.max())) if lo.size else -math.inf,
        phase_margin=pm_deg,
        crossover_frequency=w_c,
    )


def cascade_margins(
    cascade: Any,
    params: QuadrotorParams | None = None,
    *,
    feed_forward: bool | None = None,
    n_freq: int = 800,
    method: str = "fast",
) -> CascadeMargins:
    r"""Margins of a :class:`admc.sim.loops.Cascade` (DMC or ADMC on the PID) on the linear loop.

    Parameters
    ----------
    cascade
        ``dmc_loop()`` or ``admc_loop()``; its outer controller's DMC is linearised with no bound
        active, its PID taken as the unsaturated :func:`admc.models.pid.pid_transfer_functions`.
    feed_forward
        For an ADMC with a force observer: analyse the disturbance mode (the estimate fed
        forward on every sample, with that mode's α, ``True``) or the nominal mode (``False``);
        default: the state it is in. For a cascade with the filter in the loop and the
        ``physical`` adaptation: ``True`` is the ``disturbance`` mode (the filter's fast gain,
        :math:`\hat F` fed forward as it is), ``False`` the ``nominal`` mode (the slow gain,
        the low-passed force); default: the mode it is in. Ignored for a plain DMC.
    n_freq
        Points of the log-spaced grid (1e-3 rad/s to Nyquist) on which the crossings are
        bracketed.
    method
        ``"fast"`` (default): each block's own frequency response, the connections solved per
        frequency and the crossings refined on the exact loop (:mod:`admc.models.frequency`);
        ``"interconnect"``: the reference, the whole cascade joined by ``control.interconnect``
        and evaluated on the grid, the crossings refined on a spline through it (~80 times
        the CPU). On the shipped cascades they differ by at most 0.005 dB and 0.007°, the
        reference's spline error: refined to 3,200 points it meets the fast path's values
        (docs/performance.md, "Margins: how fast, how exact").

    Notes
    -----
    With an estimator (``dmc_loop(sigma_y=...)``, ``admc_loop()``), the filter sits between
    the sensor and both controllers (:func:`filter_state_space`), its thrust input taken from
    the PID's output: the ``sensor`` break cuts the measurement before the filter, so its
    margins include the filter's dynamics.
    """
    if method not in ("fast", "interconnect"):
        raise ProblemError(f"method: {method!r} is not one of 'fast', 'interconnect'")
    dmc = _linearised_dmc(
        cascade, MAX_FAST_SAMPLES if method == "fast" else MAX_LINEARISED_SAMPLES, method
    )
    params = _loop_arguments(cascade.inner.gains, params)
    if feed_forward is not None:
        feed_forward = boolean("feed_forward", feed_forward)
    n_freq = size("n_freq", n_freq, MAX_FREQUENCIES, "the frequencies evaluated", low=2)
    import control  # after the checks: it takes seconds to import

    outer = cascade.outer
    gains = _flown_gains(cascade.inner)
    dt = gains.dt
    observer = getattr(outer, "observer", None)
    feed_forward, mode_alpha = _analysed_mode(outer, observer, feed_forward)
    dmc_ss = dmc_state_space(dmc, dt, alpha=mode_alpha)
    syss, conns = _cascade_blocks(dmc_ss, gains, params, observer if feed_forward else None, dt)
    estimator = getattr(cascade, "estimator", None)
    if estimator is not None:
        _insert_filter(syss, conns, cascade, estimator, feed_forward)
    cuts = {"outer": ("dmc.cmd", "pid_r.cmd"), "sensor": ("plant.h", "sensor.h")}
    if method == "fast":
        dmc_response = dmc_frequency_response(dmc, dt, alpha=mode_alpha)
        w = margin_grid(dt, n_freq)
        fast = {}
        for brk, cut in cuts.items():
            crossings = loop_crossings(_fast_open_loop(syss, conns, cut, dt, dmc_response), w)
            fast[brk] = _margins_of(crossings.gain, crossings.phase, crossings.w_gain)
        A, c = Network.of(syss, _links(conns, None)).closed_loop("plant.h")
        return CascadeMargins(**fast, spectral_radius=spectral_radius(A, c))
    loops = {brk: _open_loop(syss, conns, cut, dt) for brk, cut in cuts.items()}
    closed = control.feedback(loops["sensor"], 1, sign=-1)
    return CascadeMargins(
        outer=_margins(loops["outer"], dt, n_freq),
        sensor=_margins(loops["sensor"], dt, n_freq),
        spectral_radius=_spectral_radius(closed),
    )


def _flown_gains(pid: Any) -> PIDGains:
    r"""The gains the PID flies with: its :class:`PIDGains` times its ``gain_scale`` (an
    adaptation's :meth:`admc.models.pid.PID.set_gain_scale`, e.g. :math:`\hat m / m`), its
    derivative filter's :math:`T_f` times its ``filter_scale``
    (:meth:`~admc.models.pid.PID.set_filter_scale`)."""
    import dataclasses

    gains: PIDGains = pid.gains
    scale = float(getattr(pid, "gain_scale", 1.0))
    tf_scale = float(getattr(pid, "filter_scale", 1.0))
    if scale == 1.0 and tf_scale == 1.0:
        return gains
    return dataclasses.replace(
        gains,
        kp=gains.kp * scale,
        ki=gains.ki * scale,
        kd=gains.kd * scale,
        tf=gains.tf * tf_scale,
    )


def _linearised_dmc(cascade: object, limit: int, method: str) -> Any:
    """The DMC of a cascade :func:`cascade_margins` can linearise (duck-typed: models sit below
    :mod:`admc.sim`), else admc's error naming ``cascade``."""
    from ..dmc.controller import DMC

    inner = getattr(cascade, "inner", None)
    outer = getattr(cascade, "outer", None)
    dmc = getattr(outer, "dmc", outer)
    if not isinstance(getattr(inner, "gains", None), PIDGains) or not isinstance(dmc, DMC):
        raise InputTypeError(
            "cascade: expected a cascade with a DMC on the PID (dmc_loop() or admc_loop()), "
            f"got {type(cascade).__name__}"
        )
    m = dmc._s_ext.size
    if m > limit:
        raise ProblemError(
            f"cascade: its DMC's model has {m} samples; at most {limit} are linearised by "
            f"method={method!r} (the limit on a linearised model: it is dense in them)"
        )
    return dmc


def _analysed_mode(
    outer: Any, observer: Any, feed_forward: bool | None
) -> tuple[bool, float | None]:
    """The mode :func:`cascade_margins` analyses: ``(feed_forward, alpha)``, ``alpha`` being
    that mode's α when a mode is asked for, else ``None`` (the DMC's α as it stands)."""
    mode_alpha = None  # default: the DMC's α as it stands (the mode it is in)
    if feed_forward is None:
        feed_forward = observer is not None and (
            getattr(outer, "always", False) or getattr(outer, "mode", "nominal") != "nominal"
        )
    elif observer is not None:  # a mode asked for: that mode's α
        attr = "alpha_disturbance" if feed_forward else "alpha_nominal"
        mode_alpha = getattr(outer, attr, None)
    return feed_forward, mode_alpha


def _cascade_blocks(
    dmc_ss: control.StateSpace,
    gains: PIDGains,
    params: QuadrotorParams,
    observer: Any,
    dt: float,
) -> tuple[list[Any], list[list[str]]]:
    """The cascade's blocks and their connections for ``control.interconnect``, the two
    cuts left open: the DMC, the PID's two halves, the plant, the sensor and, when
    ``observer`` is given (the estimate fed forward), the force observer."""
    import control

    from .pid import pid_transfer_functions

    cr, cy = pid_transfer_functions(gains)
    num_g, den_g = _plant_polynomials(params, dt)
    syss = [
        control.ss(dmc_ss, inputs=["y", "d"], outputs=["cmd"], name="dmc"),
        control.ss(cr, inputs=["cmd"], outputs=["ur"], name="pid_r"),
        control.ss(cy, inputs=["y"], outputs=["uy"], name="pid_y"),
        control.summing_junction(inputs=["ur", "-uy"], output="u1", name="pid", dt=dt),
        control.ss(control.tf(num_g, den_g, dt), inputs=["u1"], outputs=["h"], name="plant"),
        control.ss([], [], [], [[1.0]], dt, inputs=["h"], outputs=["y"], name="sensor"),
    ]
    conns = [
        ["dmc.y", "sensor.y"],
        ["pid_y.y", "sensor.y"],
        ["pid.ur", "pid_r.ur"],
        ["pid.uy", "pid_y.uy"],
        ["plant.u1", "pid.u1"],
    ]
    if observer is not None:
        obs_ss = observer_state_space(observer)
        syss.append(control.ss(obs_ss, inputs=["y", "u1"], outputs=["d"], name="observer"))
        conns += [["dmc.d", "observer.d"], ["observer.y", "sensor.y"], ["observer.u1", "pid.u1"]]
    # with no observer, dmc.d is left as an external input (zero) and ignored below
    return syss, conns


def _insert_filter(
    syss: list[Any], conns: list[list[str]], cascade: Any, estimator: Any, mode: bool | None
) -> None:
    """Put the filter (and the physical adaptation's force feed-forward) between the sensor
    and the controllers of :func:`_cascade_blocks`'s blocks, in place."""
    import control

    adaptation = getattr(cascade, "adaptation", None)
    fast = bool(mode) if mode is not None else getattr(adaptation, "mode", "nominal") != "nominal"
    quiet = getattr(adaptation, "quiet", None)
    quiet = quiet is not None and quiet(estimator.sigma_y)  # no fast gain, no feed-forward
    fast = fast and not quiet
    syss.append(
        control.ss(
            filter_state_space(estimator, fast), inputs=["y", "u1"], outputs=["h", "f"], name="kf"
        )
    )
    rewired = {"dmc.y": "kf.h"}
    if getattr(cascade, "filter_pid", True):
        rewired["pid_y.y"] = "kf.h"
    for c in conns:
        if c[0] in rewired:
            c[1] = rewired[c[0]]
    conns += [["kf.y", "sensor.y"], ["kf.u1", "pid.u1"]]
    if adaptation is not None and getattr(adaptation, "feed_forward", False) and not quiet:
        ff = feed_forward_state_space(adaptation, estimator, fast)
        syss.append(control.ss(ff, inputs=["f"], outputs=["uf"], name="ff"))
        i = next(i for i, b in enumerate(syss) if b.name == "pid")
        syss[i] = control.summing_junction(
            inputs=["ur", "-uy", "uf"], output="u1", name="pid", dt=estimator.dt
        )
        conns += [["ff.f", "kf.f"], ["pid.uf", "ff.uf"]]


def _open_loop(
    syss: list[Any], conns: list[list[str]], cut: tuple[str, str], dt: float
) -> control.StateSpace:
    """The loop cut between ``cut[0]`` (a signal) and ``cut[1]`` (the input it fed):
    the transfer from that input round to that signal, as negative feedback."""
    import control

    links = _links(conns, cut)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys = control.interconnect(syss, connections=links, inplist=[cut[1]], outlist=[cut[0]])
    return -control.ss(sys.A, sys.B, sys.C, sys.D, dt)


def _links(conns: list[list[str]], cut: tuple[str, str] | None) -> list[list[str]]:
    """The connections with the two loop breaks closed, but the one into ``cut[1]``."""
    closed = [["pid_r.cmd", "dmc.cmd"], ["sensor.h", "plant.h"]]
    return conns + [c for c in closed if cut is None or c[0] != cut[1]]


def _fast_open_loop(
    syss: list[Any], conns: list[list[str]], cut: tuple[str, str], dt: float, dmc: Response
) -> Response:
    """:func:`_open_loop`'s frequency response, from the blocks' own (``dmc`` the DMC's)."""
    evaluate = Network.of(syss, _links(conns, cut)).evaluator(cut[1], cut[0], dt, {"dmc": dmc})
    return lambda w: -evaluate(w)


def _spectral_radius(closed: control.StateSpace) -> float:
    """Largest closed-loop pole modulus, leaving out the unobservable modes at exactly 1."""
    return spectral_radius(np.asarray(closed.A), np.asarray(closed.C))
