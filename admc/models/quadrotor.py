r"""Nonlinear quadrotor plant of §2.1 in CasADi: eqs. (1)-(2) with Table 1.

State, input and runtime parameters (in this order everywhere):

.. math::

    x = [x, y, z, \phi, \theta, \psi, \dot x, \dot y, \dot z, p, q, r], \qquad
    u = [u_1, \tau_\phi, \tau_\theta, \tau_\psi], \qquad
    \pi = [m, F_d].

Frames as in the paper: earth frame with :math:`z` pointing **down**, body frame
forward-right-down, ZYX Euler angles. Altitude is :math:`h = -z`. The translational
dynamics are eq. (1) plus an external vertical force :math:`F_d` (N, positive **up**):

.. math::

    \ddot x &= -(c\psi s\theta c\phi + s\psi s\phi)\,u_1/m \\
    \ddot y &= -(s\psi s\theta c\phi - c\psi s\phi)\,u_1/m \\
    \ddot z &= -c\theta c\phi\,u_1/m + g - F_d/m
    \quad\Longleftrightarrow\quad \ddot h = c\theta c\phi\,u_1/m - g + F_d/m .

Eq. (2) is read as the Newton-Euler form it is the derivative of: Euler's equation for the
body rates :math:`\omega = [p, q, r]` and the Euler-angle kinematics with the matrix
:math:`W` of eq. (2),

.. math::

    J\dot\omega = \tau - \omega \times J\omega, \qquad
    [\dot\phi, \dot\theta, \dot\psi]^\top = W(\phi, \theta)\,\omega, \qquad
    W = \begin{bmatrix} 1 & s\phi t\theta & c\phi t\theta \\ 0 & c\phi & -s\phi \\
        0 & s\phi/c\theta & c\phi/c\theta \end{bmatrix},

with :math:`J = \mathrm{diag}(I_{xx}, I_{yy}, I_{zz})`. See ``docs/plant.md`` for the
reading of the garbled eq. (2), the rotor map and every assumption the paper leaves open.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Literal

import casadi as ca
import numpy as np
import numpy.typing as npt

from .._validate import MAX_MAGNITUDE, MIN_POSITIVE, choice, integer, real, vector
from ..exceptions import ProblemError, SolverError
from . import codegen as _codegen

if TYPE_CHECKING:  # python-control costs ~1.7 s to import: only linearize() needs it
    import control

FloatArray = npt.NDArray[np.float64]

STATE_NAMES: tuple[str, ...] = (
    "x",
    "y",
    "z",
    "phi",
    "theta",
    "psi",
    "vx",
    "vy",
    "vz",
    "p",
    "q",
    "r",
)
INPUT_NAMES: tuple[str, ...] = ("u1", "tau_phi", "tau_theta", "tau_psi")
#: Runtime parameters of every CasADi function: mass (kg) and vertical force (N, positive up).
PARAM_NAMES: tuple[str, ...] = ("mass", "disturbance")

NX = len(STATE_NAMES)
NU = len(INPUT_NAMES)
NP = len(PARAM_NAMES)
#: Index of ``z`` (down) in the state; altitude is ``-x[IZ]``.
IZ = STATE_NAMES.index("z")
IVZ = STATE_NAMES.index("vz")

#: Inertia from the mass budget in docs/plant.md (point-mass rotors, rod arms, box hub).
DEFAULT_INERTIA: tuple[float, float, float] = (5.4e-3, 5.4e-3, 1.08e-2)


def _positive(name: str, value: float, *, allow_inf: bool = False) -> float:
    return real(name, value, low=MIN_POSITIVE, allow_inf=allow_inf, max_abs=MAX_MAGNITUDE)


@dataclass(frozen=True)
class QuadrotorParams:
    r"""Physical parameters of the quadrotor (Table 1 plus the assumptions of docs/plant.md).

    Parameters
    ----------
    mass
        Nominal mass :math:`m` (kg), Table 1: 0.55. The CasADi functions take the mass as a
        runtime parameter; this value is the default and fixes the motor limits.
    arm_length
        Rotor arm (centre to rotor axis) :math:`l` (m), Table 1 "rotor wheelbase": 0.23.
    drag_factor
        Yaw-torque factor :math:`d` (N m s²), Table 1: 7.5e-3.
    thrust_factor
        Thrust factor :math:`b` (N s²), Table 1: 3.13e-3; rotor thrust is :math:`b\omega_i^2`.
    gravity
        :math:`g` (m/s²): 9.81.
    inertia
        :math:`(I_{xx}, I_{yy}, I_{zz})` (kg m²), principal axes = body axes. Not in the paper;
        the default is the mass-budget estimate of docs/plant.md. Must satisfy the triangle
        inequalities of a real body (e.g. :math:`I_{zz} \le I_{xx} + I_{yy}`).
    thrust_to_weight
        :math:`T_{max} / (m g)` with the nominal mass; must exceed 1 to hover. Default 2.
    thrust_slew_rate
        Largest :math:`|\dot u_1|` (N/s) the motors deliver; ``inf`` disables the limit.
        Default 40 N/s (0 to :math:`T_{max}` in 0.27 s, 1 N per 25 ms sample).

    Raises
    ------
    ProblemError
        Naming the field, for any non-finite, non-positive or inconsistent value.
    """

    mass: float = 0.55
    arm_length: float = 0.23
    drag_factor: float = 7.5e-3
    thrust_factor: float = 3.13e-3
    gravity: float = 9.81
    inertia: tuple[float, float, float] = field(default=DEFAULT_INERTIA)
    thrust_to_weight: float = 2.0
    thrust_slew_rate: float = 40.0

    def __post_init__(self) -> None:
        for name in ("mass", "arm_length", "drag_factor", "thrust_factor", "gravity"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        inertia = vector("inertia", self.inertia, length=3, max_abs=MAX_MAGNITUDE)
        ixx, iyy, izz = (_positive(f"inertia[{i}]", float(v)) for i, v in enumerate(inertia))
        tol = 1e-12 * (ixx + iyy + izz)
        for a, b, c, name in (
            (ixx, iyy, izz, "Izz"),
            (iyy, izz, ixx, "Ixx"),
            (izz, ixx, iyy, "Iyy"),
        ):
            if c > a + b + tol:
                raise ProblemError(
                    f"inertia: {name} = {c!r} exceeds the sum of the other two ({a + b!r}); "
                    "no rigid body has these principal moments"
                )
        object.__setattr__(self, "inertia", (ixx, iyy, izz))
        ttw = _positive("thrust_to_weight", self.thrust_to_weight)
        if ttw <= 1.0:
            raise ProblemError(f"thrust_to_weight: must exceed 1 to hover, got {ttw!r}")
        object.__setattr__(self, "thrust_to_weight", ttw)
        object.__setattr__(
            self,
            "thrust_slew_rate",
            _positive("thrust_slew_rate", self.thrust_slew_rate, allow_inf=True),
        )

    @property
    def hover_thrust(self) -> float:
        """:math:`m g` (N) at the nominal mass."""
        return self.mass * self.gravity

    @property
    def max_thrust(self) -> float:
        r""":math:`T_{max} = (T/W)\, m g` (N), fixed by the motors (nominal mass)."""
        return self.thrust_to_weight * self.mass * self.gravity

    @property
    def max_rotor_speed(self) -> float:
        r""":math:`\omega_{max} = \sqrt{T_{max} / (4 b)}` (rad/s)."""
        return math.sqrt(self.max_thrust / (4.0 * self.thrust_factor))

    @property
    def hover_rotor_speed(self) -> float:
        r""":math:`\sqrt{m g / (4 b)}` (rad/s) at the nominal mass."""
        return math.sqrt(self.hover_thrust / (4.0 * self.thrust_factor))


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


def limit_input(
    u_cmd: npt.ArrayLike, previous_thrust: float, dt: float, params: QuadrotorParams
) -> tuple[FloatArray, FloatArray]:
    r"""Apply the motor limits to a commanded input, as the plant does before integrating.

    In order: clamp :math:`u_1` to :math:`[0, T_{max}]`; limit its change to
    :math:`|u_1 - u_1^{prev}| \le \dot T_{max}\,\Delta t`; map to rotors with
    :math:`M^{-1}` (computed once per ``params``) and clip each :math:`\omega_i^2` to
    :math:`[0, \omega_{max}^2]`; map back as

    .. math::

        u = u_{lim} + M\,(\mathrm{clip}(\omega^2) - \omega^2) \;(= M\,\mathrm{clip}(\omega^2)),

    which is bitwise :math:`u_{lim}` when no rotor is clipped. With zero torques the clip acts
    at most by rounding at :math:`T_{max}`, so :math:`u_1` is the clamped, slew-limited
    command; with large torques the per-rotor clip shares the headroom. :class:`Quadrotor`
    evaluates the same formula inside its compiled step.

    Parameters
    ----------
    u_cmd
        Commanded ``[u1, tau_phi, tau_theta, tau_psi]``, or a scalar thrust (zero torques).
    previous_thrust
        Thrust applied in the previous sample (N).
    dt
        Sample time (s).
    params
        Plant parameters.

    Returns
    -------
    applied, omega_sq
        Applied input (4,) and squared rotor speeds (4,).
    """
    u = _command(u_cmd)
    h = _positive("dt", dt)
    prev = _finite("previous_thrust", previous_thrust)
    u1 = min(max(float(u[0]), 0.0), params.max_thrust)
    rate = params.thrust_slew_rate * h
    u[0] = min(max(u1, prev - rate), prev + rate)
    m, m_inv = _mixer_pair(params)
    w2 = m_inv @ u
    w2_clipped = np.clip(w2, 0.0, params.max_rotor_speed**2)
    # u + M (clip(w2) - w2) rather than M clip(w2): bitwise u when no rotor is clipped
    return u + m @ (w2_clipped - w2), w2_clipped


def _limit_expr(u_cmd: Any, previous_thrust: Any, dt: Any, params: QuadrotorParams) -> Any:
    """:func:`limit_input` as CasADi expressions: ``(applied, omega_sq)``."""
    u1 = ca.fmin(ca.fmax(u_cmd[0], 0.0), params.max_thrust)
    if math.isfinite(params.thrust_slew_rate):  # an infinite rate is no limit (and no inf in C)
        rate = params.thrust_slew_rate * dt
        u1 = ca.fmin(ca.fmax(u1, previous_thrust - rate), previous_thrust + rate)
    u = ca.vertcat(u1, u_cmd[1], u_cmd[2], u_cmd[3])
    m, m_inv = _mixer_pair(params)
    w2 = ca.mtimes(ca.DM(m_inv), u)
    w2_clipped = ca.fmin(ca.fmax(w2, 0.0), params.max_rotor_speed**2)
    return u + ca.mtimes(ca.DM(m), w2_clipped - w2), w2_clipped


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


#: Layout of the second input ``w`` of :func:`plant_step_function`.
STEP_INPUT_NAMES: tuple[str, ...] = (
    *INPUT_NAMES,
    "previous_thrust",
    "mass",
    "disturbance",
    "thrust_efficiency",
    "dt",
)
#: Layout of the second output ``aux`` of :func:`plant_step_function`.
STEP_OUTPUT_NAMES: tuple[str, ...] = (
    *INPUT_NAMES,
    "omega1_sq",
    "omega2_sq",
    "omega3_sq",
    "omega4_sq",
)
_W_U1, _W_PREV, _W_MASS, _W_DIST, _W_ETA, _W_DT = (
    STEP_INPUT_NAMES.index(name)
    for name in ("u1", "previous_thrust", "mass", "disturbance", "thrust_efficiency", "dt")
)


@lru_cache(maxsize=16)
def plant_step_function(params: QuadrotorParams, substeps: int = 1) -> Any:
    r"""All of :meth:`Quadrotor.step` (RK4) as one CasADi ``SX`` ``Function``.

    ``(x[12], w[9]) -> (x_next[12], aux[8])`` with
    ``w = [u_cmd (4), previous_thrust, mass, disturbance, thrust_efficiency, dt]``
    (:data:`STEP_INPUT_NAMES`) and ``aux = [applied (4), omega_sq (4)]``: the motor limits
    of :func:`limit_input`, the efficiency
    :math:`u_{eff} = [\eta u_1, \eta\tau_\phi, \eta\tau_\theta, \tau_\psi]` and
    :func:`rk4_step_function` on :math:`u_{eff}`, in one expression graph that CasADi can
    generate C for (:mod:`admc.models.codegen`).
    """
    rk4 = rk4_step_function(params, substeps)
    x, w = ca.SX.sym("x", NX), ca.SX.sym("w", len(STEP_INPUT_NAMES))
    applied, w2 = _limit_expr(w[0:NU], w[_W_PREV], w[_W_DT], params)
    eta = w[_W_ETA]
    u_eff = ca.vertcat(eta * applied[0], eta * applied[1], eta * applied[2], applied[3])
    x_next = rk4(x, u_eff, ca.vertcat(w[_W_MASS], w[_W_DIST]), w[_W_DT])
    return ca.Function(
        "admc_quadrotor_plant",
        [x, w],
        [x_next, ca.vertcat(applied, w2)],
        ["x", "w"],
        ["x_next", "aux"],
    )


@lru_cache(maxsize=16)
def _plant_kernel(params: QuadrotorParams, substeps: int, compile_c: bool) -> tuple[Any, str]:
    """The step function to call and its kind: ``"c"`` (generated, compiled) or ``"casadi"``."""
    f = plant_step_function(params, substeps)
    if compile_c:
        lib = _codegen.compiled(f)
        if lib is not None:
            return lib, "c"
    return f, "casadi"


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


# --------------------------------------------------------------------------- plant object


class Quadrotor:
    r"""The simulated quadrotor: state, motor limits, fixed-step integration.

    ``step`` limits the commanded input exactly as :func:`limit_input` (thrust saturation to
    :math:`[0, T_{max}]`, slew rate, rotor speeds in :math:`[0, \omega_{max}]`), keeps the
    result in ``last_applied`` and integrates eqs. (1)-(2) over ``dt`` with that input held.

    A rotor efficiency :math:`\eta \in (0, 1]` (:meth:`set_thrust_efficiency`; 1 after
    :meth:`reset` unless given) models rotors that lose thrust in flight (a damaged propeller,
    a sagging battery): each rotor produces :math:`\eta\, b\,\omega_i^2` instead of
    :math:`b\,\omega_i^2`, so the input integrated is

    .. math::

        u_{eff} = [\eta\, u_1,\; \eta\, \tau_\phi,\; \eta\, \tau_\theta,\; \tau_\psi]

    with :math:`u` the limited input. The roll and pitch torques are thrust differences and
    scale with :math:`\eta`; the yaw torque is the rotors' drag, :math:`d\,\omega^2`, taken
    as unchanged. ``last_applied`` stays :math:`u`, what the motors were commanded after the
    limits (all a flight controller knows), not the force produced.

    With RK4 the limits, :math:`u_{eff}` and the integration are one CasADi function
    (:func:`plant_step_function`), compiled to C when a C compiler is at hand
    (:mod:`admc.models.codegen`, ``backend == "c"``) and otherwise run by CasADi
    (``backend == "casadi"``); both are called through ``Function.buffer()`` on arrays the
    plant owns, so a step allocates almost nothing.

    Parameters
    ----------
    params
        Plant parameters (default: Table 1 and docs/plant.md).
    integrator
        ``"rk4"`` (one CasADi function, fast) or ``"cvodes"`` (reference).
    substeps
        RK4 sub-steps per ``step``.
    codegen
        With RK4, use the generated C when it can be built (the default); ``False`` keeps
        CasADi's own evaluation. Either computes the same numbers (to rounding).
    """

    def __init__(
        self,
        params: QuadrotorParams | None = None,
        *,
        integrator: Literal["rk4", "cvodes"] = "rk4",
        substeps: int = 1,
        codegen: bool = True,
    ) -> None:
        self.params = QuadrotorParams() if params is None else params
        if not isinstance(self.params, QuadrotorParams):
            raise ProblemError(f"params: expected QuadrotorParams, got {type(params).__name__}")
        choice("integrator", integrator, ("rk4", "cvodes"))
        substeps = integer("substeps", substeps, low=1, high=10**6)
        self.integrator = integrator
        # the plant's own arrays; the step functions read and write them in place
        self._w = np.zeros(len(STEP_INPUT_NAMES))
        self._aux = np.zeros(len(STEP_OUTPUT_NAMES))
        self._xs = (np.zeros(NX), np.zeros(NX))
        self._phase = 0
        self._x = self._xs[0]
        self._torques = False  # some torque in _w is non-zero
        self._cvodes: Any = None
        self._triggers: tuple[Any, ...] = ()
        if integrator == "rk4":
            kernel, self.backend = _plant_kernel(
                self.params, int(substeps), bool(codegen) and codegen_enabled()
            )
            # ping-pong: trigger i reads state i and writes state 1 - i (no copy per step)
            buffers = []
            for i in (0, 1):
                buf, trigger = kernel.buffer()
                buf.set_arg(0, _view(self._xs[i]))
                buf.set_arg(1, _view(self._w))
                buf.set_res(0, _view(self._xs[1 - i]))
                buf.set_res(1, _view(self._aux))
                buffers.append((buf, trigger))
            self._buffers = buffers  # keeps the buffers alive with the arrays they point to
            self._triggers = (buffers[0][1], buffers[1][1])
        else:
            self._cvodes = cvodes_step_function(self.params)
            self.backend = "cvodes"
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(
        self,
        altitude: float = 0.0,
        *,
        state: npt.ArrayLike | None = None,
        mass: float | None = None,
        thrust_efficiency: float = 1.0,
    ) -> FloatArray:
        r"""Hover at ``altitude`` (or start at ``state``), nominal mass unless ``mass`` is given.

        The rotor efficiency is ``thrust_efficiency`` (default 1). The slew limiter starts
        from the hover thrust :math:`m g / \eta` of that mass and efficiency, clamped to
        :math:`[0, T_{max}]`. Returns a copy of the state.
        """
        eta = _efficiency(thrust_efficiency)
        m = self.params.mass if mass is None else _positive("mass", mass)
        x = hover_state(altitude) if state is None else _vector("state", state, NX)
        if not np.isfinite(x).all():
            raise ProblemError("state: contains non-finite values")
        self.set_mass(m)
        self.set_thrust_efficiency(eta)
        self._x[:] = x
        u1 = min(m * self.params.gravity / eta, self.params.max_thrust)
        self._aux[:NU] = (u1, 0.0, 0.0, 0.0)
        self._aux[NU:] = np.maximum(_mixer_pair(self.params)[1] @ self._aux[:NU], 0.0)
        self.last_disturbance = 0.0
        self.time = 0.0
        return self.state

    @property
    def state(self) -> FloatArray:
        """Copy of the current state (order :data:`STATE_NAMES`)."""
        return self._x.copy()

    @property
    def last_applied(self) -> FloatArray:
        """Copy of the input applied in the last step (after the limits, before :math:`\\eta`)."""
        return self._aux[:NU].copy()

    @property
    def last_thrust(self) -> float:
        """``last_applied[0]``, the thrust applied in the last step (N), as a float."""
        return float(self._aux[0])

    @property
    def last_rotor_speeds(self) -> FloatArray:
        r"""Rotor speeds :math:`\omega_i` (rad/s) of the last step."""
        return np.sqrt(self._aux[NU:])

    @property
    def mass(self) -> float:
        """Current mass (kg)."""
        return self._mass

    def set_mass(self, mass: float) -> None:
        """Change the mass mid-flight (payload); motor limits stay those of ``params``."""
        self._mass = _positive("mass", mass)
        self._w[_W_MASS] = self._mass

    @property
    def thrust_efficiency(self) -> float:
        r"""Current rotor efficiency :math:`\eta` (1: every rotor gives its full thrust)."""
        return self._eta

    def set_thrust_efficiency(self, eta: float) -> None:
        r"""Change the rotor efficiency :math:`\eta \in (0, 1]` mid-flight (thrust loss).

        Raises
        ------
        ProblemError
            If :math:`\eta` is not a real number in :math:`(0, 1]`.
        """
        v = _efficiency(eta)
        self._eta = v
        self._w[_W_ETA] = v

    def altitude(self, x: npt.ArrayLike | None = None) -> float:
        """Altitude :math:`h = -z` of ``x`` (default: the current state)."""
        return -float(self._x[IZ]) if x is None else altitude(x)

    @property
    def climb_rate(self) -> float:
        r""":math:`\dot h = -\dot z` (m/s)."""
        return -float(self._x[IVZ])

    # -- simulation ----------------------------------------------------------------------
    def step(self, u_cmd: npt.ArrayLike, dt: float, disturbance: float = 0.0) -> FloatArray:
        """Apply the motor limits to ``u_cmd``, integrate over ``dt``, return the new state.

        Parameters
        ----------
        u_cmd
            ``[u1, tau_phi, tau_theta, tau_psi]`` or a scalar thrust ``u1`` (zero torques).
        dt
            Step length (s), > 0.
        disturbance
            External vertical force :math:`F_d` (N, positive up), held over the step.

        The motors apply the limited input :math:`u` (kept in ``last_applied``); the rotors
        produce :math:`u_{eff}` (class docstring), which is what is integrated.

        Raises
        ------
        ProblemError
            Naming ``u_cmd``, ``dt`` or ``disturbance``, before anything changes.
        SolverError
            If CVODES gives up.
        """
        w = self._w
        # the hot path: a float or int thrust; checks by comparison (NaN fails every one)
        if isinstance(u_cmd, float | int):
            u1 = float(u_cmd)
            if not -math.inf < u1 < math.inf:
                raise ProblemError(f"u_cmd: contains non-finite values {[u1, 0.0, 0.0, 0.0]}")
            if self._torques:
                w[1:NU] = 0.0
                self._torques = False
            w[_W_U1] = u1
        else:
            u = _command(u_cmd)
            w[:NU] = u
            self._torques = True
        try:
            h = float(dt)
        except (TypeError, ValueError):
            h = math.nan
        if not 0.0 < h < math.inf:
            h = _positive("dt", dt)  # raises, naming dt
        try:
            d = float(disturbance)
        except (TypeError, ValueError):
            d = math.nan
        if not -math.inf < d < math.inf:
            d = _finite("disturbance", disturbance)  # raises, naming disturbance
        w[_W_PREV] = self._aux[0]
        w[_W_DIST] = d
        w[_W_DT] = h
        if self._cvodes is None:
            phase = self._phase
            self._triggers[phase]()
            self._phase = phase = 1 - phase
            self._x = self._xs[phase]
        else:
            self._cvodes_step()
        self.last_disturbance = d
        self.time += h
        return self._x.copy()

    def _cvodes_step(self) -> None:
        w = self._w
        applied, w2 = limit_input(w[:NU], float(w[_W_PREV]), float(w[_W_DT]), self.params)
        eta = self._eta
        u_eff = applied * np.array([eta, eta, eta, 1.0])
        p = np.array([w[_W_MASS], w[_W_DIST]])
        try:
            x_next = self._cvodes(self._x, u_eff, p, w[_W_DT])
        except RuntimeError as err:  # CVODES gives up (e.g. a diverging state)
            raise SolverError(f"{self.integrator} integration failed at t = {self.time}") from err
        self._x[:] = np.asarray(x_next, dtype=np.float64).ravel()
        self._aux[:NU] = applied
        self._aux[NU:] = w2


def codegen_enabled() -> bool:
    """Whether :class:`Quadrotor` may use generated C (``ADMC_CODEGEN`` not ``0``/``off``)."""
    return _codegen.enabled()


# --------------------------------------------------------------------------- helpers


def _view(arr: FloatArray) -> memoryview:
    # numpy arrays export the buffer protocol; numpy's stubs do not say so to mypy
    return memoryview(arr)  # type: ignore[arg-type]


def _vector(name: str, value: npt.ArrayLike, n: int) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: cannot be read as a float64 array ({err})") from err
    if arr.shape != (n,):
        raise ProblemError(f"{name}: expected {n} values, got shape {np.shape(value)}")
    return arr


def _command(u_cmd: npt.ArrayLike) -> FloatArray:
    try:
        arr = np.array(u_cmd, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"u_cmd: cannot be read as a float64 array ({err})") from err
    if arr.shape == (1,):
        arr = np.array([arr[0], 0.0, 0.0, 0.0])
    if arr.shape != (NU,):
        raise ProblemError(f"u_cmd: expected a thrust or {NU} values, got shape {np.shape(u_cmd)}")
    if not np.isfinite(arr).all():
        raise ProblemError(f"u_cmd: contains non-finite values {arr.tolist()}")
    return arr


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: must be a real number, got {value!r}") from err
    if not math.isfinite(v):
        raise ProblemError(f"{name}: must be finite, got {v!r}")
    return v


def _efficiency(value: float) -> float:
    v = _positive("thrust_efficiency", value)
    if v > 1.0:
        raise ProblemError(f"thrust_efficiency: must lie in (0, 1], got {v!r}")
    return v


def _runtime_params(params: QuadrotorParams, mass: float | None, disturbance: float) -> FloatArray:
    m = params.mass if mass is None else _positive("mass", mass)
    return np.array([m, _finite("disturbance", disturbance)])
