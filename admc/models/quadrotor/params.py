"""Parameters of the quadrotor of §2.1: Table 1, the state/input layout and shared checks.

:class:`QuadrotorParams` holds Table 1 plus the assumptions of docs/plant.md; the names and
indices fix the order of state, input and runtime parameters everywhere in
:mod:`admc.models.quadrotor`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..._validate import MAX_MAGNITUDE, MIN_POSITIVE, real, vector
from ...exceptions import ProblemError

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


def _vector(name: str, value: npt.ArrayLike, n: int) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: cannot be read as a float64 array ({err})") from err
    if arr.shape != (n,):
        raise ProblemError(f"{name}: expected {n} values, got shape {np.shape(value)}")
    return arr


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: must be a real number, got {value!r}") from err
    if not math.isfinite(v):
        raise ProblemError(f"{name}: must be finite, got {v!r}")
    return v
