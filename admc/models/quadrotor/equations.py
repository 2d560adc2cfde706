r"""Eqs. (1)-(2) of §2.1 in CasADi: the rotor map, the ODE, RK4 and CVODES, trim, linearisation.

See :mod:`admc.models.quadrotor` for the state, the frames and the equations as implemented.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from ...exceptions import ProblemError
from .params import (
    INPUT_NAMES,
    IZ,
    NP,
    NU,
    NX,
    STATE_NAMES,
    FloatArray,
    QuadrotorParams,
    _finite,
    _positive,
    _vector,
)

if TYPE_CHECKING:  # python-control costs ~1.7 s to import: only linearize() needs it
    import control


# --------------------------------------------------------------------------- rotor map


def mixer_matrix(params: QuadrotorParams) -> FloatArray:
    r"""Matrix :math:`M` with :math:`u = M\,[\omega_1^2, \ldots, \omega_4^2]^\top`.

    Plus configuration (rotor 1 rear, 2 right, 3 front, 4 left; 1 and 3 spin clockwise seen
    from above, 2 and 4 anticlockwise):

    .. math::

        u_1 = b\textstyle\sum_i \omega_i^2,\quad
        \tau_\phi = l b(\omega_4^2 - \omega_2^2),\quad
        \tau_\theta = l b(\omega_3^2 - \omega_1^2),\quad
        \tau_\psi = d(-\omega_1^2 + \omega_2^2 - \omega_3^2 + \omega_4^2).
    """
    b, lb, d = params.thrust_factor, params.arm_length * params.thrust_factor, params.drag_factor
    return np.array(
        [
            [b, b, b, b],
            [0.0, -lb, 0.0, lb],
            [-lb, 0.0, lb, 0.0],
            [-d, d, -d, d],
        ]
    )


def inputs_from_rotor_speeds_squared(
    omega_sq: npt.ArrayLike, params: QuadrotorParams
) -> FloatArray:
    r"""Inputs :math:`u = M\,\omega^2` from squared rotor speeds (see :func:`mixer_matrix`)."""
    w2 = _vector("omega_sq", omega_sq, 4)
    return mixer_matrix(params) @ w2


def inputs_from_rotor_speeds(omega: npt.ArrayLike, params: QuadrotorParams) -> FloatArray:
    r"""Inputs from rotor speeds :math:`\omega_i` (rad/s); their sign is ignored."""
    w = _vector("omega", omega, 4)
    return mixer_matrix(params) @ (w * w)


@lru_cache(maxsize=16)
def _mixer_pair(params: QuadrotorParams) -> tuple[FloatArray, FloatArray]:
    """:math:`M` and :math:`M^{-1}` of ``params``, computed once (read-only)."""
    m = mixer_matrix(params)
    m_inv = np.asarray(np.linalg.inv(m), dtype=np.float64)
    m.setflags(write=False)
    m_inv.setflags(write=False)
    return m, m_inv


def rotor_speeds_squared_from_inputs(u: npt.ArrayLike, params: QuadrotorParams) -> FloatArray:
    r"""Exact inverse :math:`\omega^2 = M^{-1} u`; entries may be negative (infeasible input)."""
    w2 = _mixer_pair(params)[1] @ _vector("u", u, NU)
    return np.asarray(w2, dtype=np.float64)


def rotor_speeds_from_inputs(u: npt.ArrayLike, params: QuadrotorParams) -> FloatArray:
    r"""Rotor speeds :math:`\omega = \sqrt{M^{-1}u}` (rad/s).

    Raises
    ------
    ProblemError
        If some :math:`\omega_i^2 < 0`: no rotor speeds produce ``u``.
    """
    w2 = rotor_speeds_squared_from_inputs(u, params)
    scale = float(np.abs(w2).max(initial=0.0))
    bad = np.flatnonzero(w2 < -1e-12 * max(scale, 1.0))
    if bad.size:
        i = int(bad[0])
        raise ProblemError(f"u: needs omega_{i + 1}^2 = {float(w2[i])!r} < 0; not producible")
    return np.sqrt(np.maximum(w2, 0.0))


# --------------------------------------------------------------------------- dynamics


def ode(x: Any, u: Any, p: Any, params: QuadrotorParams) -> Any:
    r"""Right-hand side :math:`\dot x = f(x, u, \pi)` of eqs. (1)-(2) as a CasADi expression.

    Parameters
    ----------
    x, u, p
        State (12), input (4) and runtime parameters ``[mass, disturbance]`` (2), CasADi
        ``SX``/``MX`` (or anything CasADi accepts).
    params
        Fixed parameters (inertia, g); ``params.mass`` is *not* used, ``p[0]`` is.
    """
    phi, theta, psi = x[3], x[4], x[5]
    pr, qr, rr = x[9], x[10], x[11]
    u1, tau_phi, tau_theta, tau_psi = u[0], u[1], u[2], u[3]
    mass, f_dist = p[0], p[1]
    g = params.gravity
    ixx, iyy, izz = params.inertia
    cphi, sphi = ca.cos(phi), ca.sin(phi)
    cth, sth, tth = ca.cos(theta), ca.sin(theta), ca.tan(theta)
    cpsi, spsi = ca.cos(psi), ca.sin(psi)
    # eq. (1); F_d is up, z is down
    ax = -(cpsi * sth * cphi + spsi * sphi) * u1 / mass
    ay = -(spsi * sth * cphi - cpsi * sphi) * u1 / mass
    az = -(cth * cphi) * u1 / mass + g - f_dist / mass
    # eq. (2) as Euler-angle kinematics W(phi, theta) and Euler's equation
    dphi = pr + sphi * tth * qr + cphi * tth * rr
    dtheta = cphi * qr - sphi * rr
    dpsi = (sphi * qr + cphi * rr) / cth
    dp = ((iyy - izz) * qr * rr + tau_phi) / ixx
    dq = ((izz - ixx) * pr * rr + tau_theta) / iyy
    dr = ((ixx - iyy) * pr * qr + tau_psi) / izz
    return ca.vertcat(x[6], x[7], x[8], dphi, dtheta, dpsi, ax, ay, az, dp, dq, dr)


@lru_cache(maxsize=16)
def dynamics_function(params: QuadrotorParams) -> Any:
    """CasADi ``Function`` ``f(x[12], u[4], p[2]) -> xdot[12]`` of :func:`ode`."""
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    return ca.Function(
        "quadrotor_ode", [x, u, p], [ode(x, u, p, params)], ["x", "u", "p"], ["xdot"]
    )


def dynamics(
    x: npt.ArrayLike,
    u: npt.ArrayLike,
    params: QuadrotorParams,
    *,
    mass: float | None = None,
    disturbance: float = 0.0,
) -> FloatArray:
    r"""Evaluate :math:`\dot x = f(x, u, [m, F_d])` numerically (no input limits)."""
    p = _runtime_params(params, mass, disturbance)
    xv, uv = _vector("x", x, NX), _vector("u", u, NU)
    f = dynamics_function(params)
    return np.asarray(f(xv, uv, p), dtype=np.float64).ravel()


def rk4_step_function(params: QuadrotorParams, substeps: int = 1) -> Any:
    r"""One CasADi ``Function`` ``(x, u, p, dt) -> x_next`` of classical RK4, ZOH input.

    .. math::

        k_1 = f(x_k),\; k_2 = f(x_k + \tfrac h2 k_1),\; k_3 = f(x_k + \tfrac h2 k_2),\;
        k_4 = f(x_k + h k_3),\quad x_{k+1} = x_k + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4)

    applied ``substeps`` times with :math:`h = \Delta t / \text{substeps}`. Local error
    :math:`O(h^5)`, global :math:`O(h^4)`.
    """
    if int(substeps) != substeps or substeps < 1:
        raise ProblemError(f"substeps: must be an integer >= 1, got {substeps!r}")
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    dt = ca.SX.sym("dt")
    f = dynamics_function(params)
    h = dt / int(substeps)
    xk = x
    for _ in range(int(substeps)):
        k1 = f(xk, u, p)
        k2 = f(xk + h / 2 * k1, u, p)
        k3 = f(xk + h / 2 * k2, u, p)
        k4 = f(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("quadrotor_rk4", [x, u, p, dt], [xk], ["x", "u", "p", "dt"], ["x_next"])


def cvodes_step_function(
    params: QuadrotorParams, *, abstol: float = 1e-13, reltol: float = 1e-12
) -> Any:
    r"""CasADi ``Function`` ``(x, u, p, dt) -> x_next`` integrating with SUNDIALS CVODES.

    The reference integrator (BDF with error control). Time is scaled to
    :math:`\tau = t/\Delta t \in [0, 1]`, :math:`dx/d\tau = \Delta t\, f(x, u, p)`, so
    one integrator object serves every :math:`\Delta t`.
    """
    _positive("abstol", abstol)
    _positive("reltol", reltol)
    x, w = ca.SX.sym("x", NX), ca.SX.sym("w", NU + NP + 1)
    u, p, dt = w[:NU], w[NU : NU + NP], w[NU + NP]
    dae = {"x": x, "p": w, "ode": dt * ode(x, u, p, params)}
    opts = {"abstol": abstol, "reltol": reltol, "max_num_steps": 100000}
    integ = ca.integrator("quadrotor_cvodes_core", "cvodes", dae, 0.0, 1.0, opts)
    X, U, P, DT = ca.MX.sym("x", NX), ca.MX.sym("u", NU), ca.MX.sym("p", NP), ca.MX.sym("dt")
    xf = integ(x0=X, p=ca.vertcat(U, P, DT))["xf"]
    return ca.Function("quadrotor_cvodes", [X, U, P, DT], [xf], ["x", "u", "p", "dt"], ["x_next"])


# --------------------------------------------------------------------------- trim, linearisation


def altitude(x: npt.ArrayLike) -> float:
    """Altitude :math:`h = -z` (m) of a state (z points down)."""
    return -float(_vector("x", x, NX)[IZ])


def hover_state(altitude: float = 0.0, *, yaw: float = 0.0) -> FloatArray:
    """Equilibrium state at altitude ``h`` (``z = -h``), level, at rest, heading ``yaw``."""
    x = np.zeros(NX)
    x[IZ] = -_finite("altitude", altitude)
    x[STATE_NAMES.index("psi")] = _finite("yaw", yaw)
    return x


def hover_input(
    params: QuadrotorParams, *, mass: float | None = None, disturbance: float = 0.0
) -> FloatArray:
    """Trim input at hover: :math:`u_1 = m g - F_d`, zero torques."""
    m = params.mass if mass is None else _positive("mass", mass)
    return np.array([m * params.gravity - _finite("disturbance", disturbance), 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Linearization:
    r"""Jacobian linearisation :math:`\delta\dot x = A\,\delta x + B\,\delta u` at a point.

    Attributes
    ----------
    A, B
        Continuous Jacobians :math:`\partial f/\partial x` (12, 12) and
        :math:`\partial f/\partial u` (12, 4).
    continuous
        ``control.StateSpace(A, B, I, 0)``: all 12 states as outputs.
    discrete
        ZOH discretisation at ``dt`` (``None`` if no ``dt`` was given).
    x_trim, u_trim, p_trim
        The point; ``p_trim = [mass, disturbance]``.
    residual
        :math:`f(x, u, \pi)` at the point; zero at an equilibrium.
    """

    A: FloatArray
    B: FloatArray
    continuous: control.StateSpace
    discrete: control.StateSpace | None
    x_trim: FloatArray
    u_trim: FloatArray
    p_trim: FloatArray
    residual: FloatArray


def linearize(
    params: QuadrotorParams,
    x_trim: npt.ArrayLike | None = None,
    u_trim: npt.ArrayLike | None = None,
    *,
    mass: float | None = None,
    disturbance: float = 0.0,
    dt: float | None = None,
) -> Linearization:
    r"""Linearise eqs. (1)-(2) by CasADi Jacobians (``casadi.jacobian``).

    Defaults to hover: level attitude at rest and :math:`u = [m g - F_d, 0, 0, 0]`. At hover
    the non-zero entries are the kinematic identities, :math:`\partial\ddot x/\partial\theta
    = -g`, :math:`\partial\ddot y/\partial\phi = g`, :math:`\partial\ddot z/\partial u_1 =
    -1/m` and :math:`\partial\dot\omega/\partial\tau = J^{-1}`.

    Parameters
    ----------
    params
        Plant parameters.
    x_trim, u_trim
        Linearisation point (defaults: :func:`hover_state`, :func:`hover_input`).
    mass, disturbance
        Runtime parameters at the point (defaults: ``params.mass``, 0).
    dt
        If given, also return the ZOH discretisation (``control.sample_system``).
    """
    p = _runtime_params(params, mass, disturbance)
    x0 = hover_state() if x_trim is None else _vector("x_trim", x_trim, NX)
    u0 = (
        hover_input(params, mass=p[0], disturbance=p[1])
        if u_trim is None
        else _vector("u_trim", u_trim, NU)
    )
    x, u, ps = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    f = ode(x, u, ps, params)
    jac = ca.Function("quadrotor_jac", [x, u, ps], [ca.jacobian(f, x), ca.jacobian(f, u), f])
    A_dm, B_dm, f_dm = jac(x0, u0, p)
    A, B = np.array(A_dm, dtype=np.float64), np.array(B_dm, dtype=np.float64)
    import control

    sys_c = control.ss(
        A,
        B,
        np.eye(NX),
        np.zeros((NX, NU)),
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(STATE_NAMES),
    )
    sys_d = None
    if dt is not None:
        sys_d = control.sample_system(sys_c, _positive("dt", dt), method="zoh")
    return Linearization(A, B, sys_c, sys_d, x0, u0, p, np.asarray(f_dm, dtype=np.float64).ravel())


def altitude_channel(
    params: QuadrotorParams, dt: float | None = None, *, mass: float | None = None
) -> control.StateSpace:
    r"""Linear altitude channel at hover, for PID tuning and DMC step models.

    .. math::

        \frac{d}{dt}\begin{bmatrix} h \\ \dot h \end{bmatrix} =
        \begin{bmatrix} 0 & 1 \\ 0 & 0 \end{bmatrix}
        \begin{bmatrix} h \\ \dot h \end{bmatrix} +
        \begin{bmatrix} 0 \\ 1/m \end{bmatrix} \delta u_1,\qquad y = h,

    with :math:`\delta u_1 = u_1 - m g` (N). A vertical force :math:`F_d` (up) enters exactly
    like :math:`\delta u_1`. Exact for the nonlinear plant at level attitude; with ``dt``
    the ZOH discretisation :math:`G(z) = \frac{\Delta t^2}{2m}\frac{z + 1}{(z - 1)^2}`.
    """
    m = params.mass if mass is None else _positive("mass", mass)
    import control

    sys = control.ss(
        [[0.0, 1.0], [0.0, 0.0]],
        [[0.0], [1.0 / m]],
        [[1.0, 0.0]],
        [[0.0]],
        states=["h", "hdot"],
        inputs=["du1"],
        outputs=["h"],
    )
    if dt is None:
        return sys
    return control.sample_system(sys, _positive("dt", dt), method="zoh")


def _runtime_params(params: QuadrotorParams, mass: float | None, disturbance: float) -> FloatArray:
    m = params.mass if mass is None else _positive("mass", mass)
    return np.array([m, _finite("disturbance", disturbance)])
