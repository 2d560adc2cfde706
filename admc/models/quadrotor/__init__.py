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

The package: :mod:`~admc.models.quadrotor.params` (:class:`QuadrotorParams`, Table 1, the
layout), :mod:`~admc.models.quadrotor.equations` (eqs. (1)-(2), the rotor map, RK4, CVODES,
trim and :func:`linearize`), :mod:`~admc.models.quadrotor.plant` (the motor limits and
:class:`Quadrotor`) and :mod:`~admc.models.quadrotor.codegen` (the plant's step compiled to C).
"""

from .equations import (
    Linearization,
    altitude,
    altitude_channel,
    cvodes_step_function,
    dynamics,
    dynamics_function,
    hover_input,
    hover_state,
    inputs_from_rotor_speeds,
    inputs_from_rotor_speeds_squared,
    linearize,
    mixer_matrix,
    ode,
    rk4_step_function,
    rotor_speeds_from_inputs,
    rotor_speeds_squared_from_inputs,
)
from .params import (
    DEFAULT_INERTIA,
    INPUT_NAMES,
    IVZ,
    IZ,
    NP,
    NU,
    NX,
    PARAM_NAMES,
    STATE_NAMES,
    QuadrotorParams,
)
from .plant import (
    STEP_INPUT_NAMES,
    STEP_OUTPUT_NAMES,
    Quadrotor,
    codegen_enabled,
    limit_input,
    plant_step_function,
)

__all__ = [
    "DEFAULT_INERTIA",
    "INPUT_NAMES",
    "IVZ",
    "IZ",
    "NP",
    "NU",
    "NX",
    "PARAM_NAMES",
    "STATE_NAMES",
    "STEP_INPUT_NAMES",
    "STEP_OUTPUT_NAMES",
    "Linearization",
    "Quadrotor",
    "QuadrotorParams",
    "altitude",
    "altitude_channel",
    "codegen_enabled",
    "cvodes_step_function",
    "dynamics",
    "dynamics_function",
    "hover_input",
    "hover_state",
    "inputs_from_rotor_speeds",
    "inputs_from_rotor_speeds_squared",
    "limit_input",
    "linearize",
    "mixer_matrix",
    "ode",
    "plant_step_function",
    "rk4_step_function",
    "rotor_speeds_from_inputs",
    "rotor_speeds_squared_from_inputs",
]
