r"""The simulated quadrotor: the motor limits and :class:`Quadrotor`, its fixed-step plant.

:func:`limit_input` applies the motor limits; :func:`plant_step_function` is the limits,
the rotor efficiency and RK4 of eqs. (1)-(2) as one CasADi function, which
:class:`Quadrotor` calls (compiled to C by :mod:`admc.models.quadrotor.codegen` when it can).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Literal

import casadi as ca
import numpy as np
import numpy.typing as npt

from ..._validate import choice, integer
from ...exceptions import ProblemError, SolverError
from . import codegen as _codegen
from .equations import (
    _mixer_pair,
    altitude,
    cvodes_step_function,
    hover_state,
    rk4_step_function,
)
from .params import (
    INPUT_NAMES,
    IVZ,
    IZ,
    NU,
    NX,
    FloatArray,
    QuadrotorParams,
    _finite,
    _positive,
    _vector,
)

# --------------------------------------------------------------------------- motor limits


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
    generate C for (:mod:`admc.models.quadrotor.codegen`).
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
    (:mod:`admc.models.quadrotor.codegen`, ``backend == "c"``) and otherwise run by CasADi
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
        self._library: Any = None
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
            self._library = _codegen.library_of(kernel) if self.backend == "c" else None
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
    def step_library(self) -> Any:
        """The file of the generated C library :meth:`step` calls (its function
        ``admc_quadrotor_plant``), or ``None`` (CasADi's evaluation, CVODES)."""
        return self._library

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


def _efficiency(value: float) -> float:
    v = _positive("thrust_efficiency", value)
    if v > 1.0:
        raise ProblemError(f"thrust_efficiency: must lie in (0, 1], got {v!r}")
    return v
