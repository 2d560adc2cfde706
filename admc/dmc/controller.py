"""The receding-horizon DMC controller: free response, one warm-started QP, fallbacks.

At each sample :math:`k` the controller

1. corrects its model-only free response with the measured output, eq. (19):
   :math:`f(k+i|k) = y^0(k+i) + \\big(y(k) - y^0(k)\\big)`;
2. forms :math:`\\mathbf e = \\mathbf y^{ref} - \\mathbf f` with eq. (16) and the unconstrained
   moves :math:`H\\mathbf e` of eq. (20);
3. if those satisfy every bound they are the QP optimum (fast path); otherwise it updates
   :math:`q = -G^\\top\\mathbf e` and the thrust bounds in the warm-started solver and solves;
4. applies the first move and records the move it *applied* (after clipping or a fallback),
   shifting the free response by :math:`\\mathbf s\\,\\Delta u(k)`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import solvers
from solvers import Status

from .._validate import fit_preview, optional, real
from ..exceptions import AdmcError, InputTypeError, ProblemError
from .auxiliary import AuxiliaryOutput
from .construct import check_arguments, make_backend
from .fallbacks import FALLBACKS, ITERATE_TOL, fallback_moves
from .known_inputs import KnownInputs, disturbance_vector
from .prepared import ModelPreparer, ModelSwap, PreparedModel
from .problem import Constraints, OutputConstraint, _reference_trajectory
from .qp import box_center_radius, clip_moves, constraint_bounds, constraint_matrix
from .solve import CLOSED_FORM_TOL, CLOSED_FORMS, ClosedFormStatus

__all__ = ["DMC", "FALLBACKS", "ITERATE_TOL", "MAX_MAGNITUDE", "PreparedModel"]

#: Measurements and set-points at or beyond this magnitude (or NaN) are not acted on: the input
#: is held and :attr:`DMC.n_invalid` counts them. Below it no step can overflow float64.
MAX_MAGNITUDE = 1e100
#: ``engine=`` names besides ``"python"`` -> the :class:`DMC` subclass that runs them
#: (``"c"``: :class:`admc.dmc.c_engine.CDMC`, registered when :mod:`admc.dmc` is imported).
ENGINES: dict[str, type] = {}


class DMC(ModelSwap, KnownInputs):
    """Dynamic Matrix Control with thrust and slew constraints, eqs (15)-(20).

    Parameters
    ----------
    step_response
        :math:`s(1) \\dots s(N)` of the (stable) plant; ``step_response[0]`` is :math:`s(1)`.
    p, c
        Prediction and control horizons, ``1 <= c <= p <= n_model``.
    r
        Move-suppression weight of eq. (15).
    alpha
        Reference-trajectory factor of eq. (16), ``0 <= alpha < 1``.
    constraints
        Thrust and slew :class:`Constraints`.
    solver
        A :mod:`solvers` backend name (default OSQP), ``"auto"`` (DAQP if installed, else
        OSQP — :func:`admc.dmc.solve.resolve_solver`; what :func:`admc.dmc_loop` uses: an active-set
        method is 2-100x faster on this dense QP) or ``"closed-form"`` /
        ``"closed-form-clipped"``.
    n_model
        Length of the truncated step-response model used for the free response (default: all
        of ``step_response``); beyond it the response is taken as settled at :math:`s(N)`.
    u0
        The input applied before the first step (for example the hover command).
    fast_path
        Skip the solver when :math:`H\\mathbf e` is feasible (it is then the QP optimum).
    solver_settings
        Backend settings, e.g. ``{"eps_abs": 1e-7}``.
    output_constraint
        Bounds on an auxiliary output and its rate (:class:`admc.OutputConstraint`), added to the
        QP as rows :math:`G_z\\Delta\\mathbf u`; e.g. the thrust a PID will ask for when the
        manipulated variable is its altitude command. Tell the controller the measured value
        each sample with :meth:`record_output`. The closed forms ignore it.
    z0
        The auxiliary output's value before the first step (e.g. the hover thrust).
    disturbance_response
        :math:`s^d(1) \\dots s^d(N_d)`, the output's response to a unit step of a measured or
        estimated disturbance :math:`d` (eq. 17's :math:`\\mathbf s^d`); beyond its length it is
        taken as settled. With it, :meth:`feed_forward` puts :math:`\\mathbf s^d \\Delta d(k)` into
        the prediction. Default: none (eq. 19's correction alone).
    disturbance_output_response
        The same for the auxiliary output of ``output_constraint`` (e.g. the thrust the PID
        spends on the disturbance); default zeros.

    Notes
    -----
    :meth:`step` never raises for a failed solve. When the QP gives no usable solution
    (infeasible, an iteration limit without a feasible iterate, a non-finite result) it tries,
    in order, the previous plan shifted by one sample, the clipped closed form, and holding the
    input; :attr:`last_fallback` names the one used and :attr:`n_fallbacks` counts them. A
    non-finite ``y`` or ``setpoint`` holds the input and is counted in :attr:`n_invalid`.
    """

    engine = "python"
    _refused_scale: float  # set_output_scale: the last scale the backend refused (NaN: none)

    def __new__(cls, *args: Any, engine: str = "python", **kwargs: Any) -> DMC:
        if engine == "python" or cls is not DMC:
            return super().__new__(cls)
        if not isinstance(engine, str) or engine not in ENGINES:
            raise ProblemError(f"engine: expected 'python' or 'c', got {engine!r}")
        return super().__new__(ENGINES[engine])

    def __init__(
        self,
        step_response: np.ndarray,
        p: int,
        c: int,
        r: float,
        alpha: float = 0.0,
        constraints: Constraints | None = None,
        solver: str = "osqp",
        n_model: int | None = None,
        *,
        u0: float = 0.0,
        fast_path: bool = True,
        solver_settings: dict[str, Any] | None = None,
        output_constraint: OutputConstraint | None = None,
        z0: float = 0.0,
        disturbance_response: np.ndarray | None = None,
        disturbance_output_response: np.ndarray | None = None,
        engine: str = "python",
    ) -> None:
        if engine != type(self).engine:  # a subclass of DMC has no C engine: never ignored
            raise ProblemError(
                f"engine: {engine!r} is not available for {type(self).__name__} (only "
                "admc.DMC itself has engine='c')"
            )
        args = check_arguments(
            step_response,
            p,
            c,
            r,
            alpha,
            constraints,
            solver,
            n_model,
            u0,
            fast_path,
            solver_settings,
            output_constraint,
        )
        proto, constraints, solver = args.proto, args.constraints, args.solver
        self.p, self.c, self.r, self.alpha = proto.p, proto.c, proto.r, proto.alpha
        self.constraints = constraints
        self.solver = solver
        self.fast_path = bool(args.fast_path)
        self._n = proto.step_response.size
        self._bounded = not constraints.is_unbounded or output_constraint is not None
        self._alpha_pow = proto.alpha ** np.arange(1, proto.p + 1)
        self._u0 = float(args.u0)
        self._A = constraint_matrix(self.c)
        self._mid, self._half = box_center_radius(constraints, self.c)  # for _violation
        self._e = np.empty(self.p)
        self._py_check = self.c <= 16  # below this a Python loop beats numpy's call overhead
        self._preparer = ModelPreparer(self._n, self.p, self.c, self.r)
        self._install(self._preparer.build(np.array(proto.step_response, dtype=np.float64)))
        self._oc = output_constraint
        self._aux: AuxiliaryOutput | None = None
        if output_constraint is not None:
            self._aux = AuxiliaryOutput(output_constraint, z0, self.c)
        self._d = 0.0
        self._sd = disturbance_vector(
            "disturbance_response", disturbance_response, self._s_ext.size
        )
        if self._aux is not None:
            self._aux.sd = disturbance_vector(
                "disturbance_output_response", disturbance_output_response, self._aux.g.size
            )
        self._backend: solvers.Solver | None = None
        if solver not in CLOSED_FORMS:
            lower, upper = constraint_bounds(constraints, self._u0, self.c)
            if self._aux is not None:
                self._A = np.vstack([self._A, self._aux.A])
                lower, upper = np.r_[lower, self._aux.lower], np.r_[upper, self._aux.upper]
                self._aux.bind(lower, upper, 2 * self.c)
                self._aux.write_bounds()
            self._backend = make_backend(
                solver, args.solver_settings, self._P, self._A, lower, upper
            )
            self._lower, self._upper = lower, upper
            self._lower_u, self._upper_u = lower[: self.c], upper[: self.c]
            self._t = np.empty(lower.size)
        self._all_rows = self._backend is not None and self._oc is not None
        self._bounds_step = -1
        self.reset(u=self._u0)

    # -- auxiliary output (e.g. thrust; admc.dmc.auxiliary) ------------------------------------
    def _z_free(self) -> tuple[np.ndarray, float]:
        r"""Free response :math:`z^{free}(k \dots k+h-1)` and :math:`z(k-1)`, feedback-corrected."""
        assert self._aux is not None
        return self._aux.free()

    @property
    def output_scale(self) -> float:
        """The factor :meth:`set_output_scale` set on the auxiliary output's rows (1 without
        one)."""
        return 1.0 if self._aux is None else self._aux.scale

    def _output_scale_wanted(self, scale: float) -> bool:
        """Whether :meth:`set_output_scale` has anything to do for ``scale``: an auxiliary
        output, a finite positive scale, not the one in use, not the one last refused (a
        refused scale is not retried on every sample)."""
        scale = float(scale)
        return (
            self._aux is not None
            and 0.0 < scale < MAX_MAGNITUDE
            and scale != self._aux.scale
            and scale != self._refused_scale
        )

    def set_output_scale(self, scale: float) -> None:
        r"""The auxiliary output's step response :math:`\mathbf g` times ``scale`` (> 0) from
        now on: its QP rows :math:`G_z` updated in place in the backend. An inner loop whose
        gains an adaptation scaled by :math:`s` asks for :math:`s` times the thrust per unit
        command (:func:`admc.models.pid.command_to_thrust` is proportional to the PID's gains
        when the loop :math:`C_y G` is unchanged: :class:`admc.adaptive.PhysicalAdaptation`'s
        :math:`\hat M/m_0`). Called inside the loop, so nothing raises: a non-positive or
        non-finite ``scale`` is ignored; a backend that refuses the new rows keeps the old
        ones (counted in :attr:`n_output_scale_rejected`, and that scale not tried again
        until another is asked for)."""
        aux = self._aux
        if aux is None or not self._output_scale_wanted(scale):
            return
        scale = float(scale)
        old = aux.scale
        aux.set_scale(scale)
        if self._backend is None:  # the closed forms check the rows through aux itself
            return
        k = 2 * self.c
        self._A[k:] = aux.A
        try:
            self._backend.update(A=self._A)
        except solvers.QPError:  # refused (nothing changed) or failed natively
            aux.set_scale(old)
            self._A[k:] = aux.A
            self.n_output_scale_rejected += 1
            self._refused_scale = scale
            try:
                self._rebuild_backend()
            except (AdmcError, solvers.QPError):  # the next solve fails and falls back, counted
                pass

    def record_output(self, z: float) -> None:
        """The auxiliary output measured this sample (e.g. the thrust the motors applied).

        Its difference from the model's prediction corrects the auxiliary free response, as
        eq. (19)'s :math:`y(k) - f(k|k)` does for the output. Non-finite values are ignored.
        """
        z = float(z)
        if self._aux is not None and math.isfinite(z):
            self._aux.z_meas = z

    def set_alpha(self, alpha: float) -> None:
        """Change eq. (16)'s reference-trajectory factor, ``0 <= alpha < 1`` (no QP data
        depends on it)."""
        a = real("alpha", alpha, low=0.0, high=1.0, high_open=True)
        self.alpha = a
        self._alpha_pow = a ** np.arange(1, self.p + 1)

    def _violation(self, du: np.ndarray) -> float:
        """Largest bound violation of ``du`` from the current input (cheap: a few numpy calls).

        Same value as :func:`admc.dmc.qp.violation` up to rounding, for bounds below 1e30.
        """
        if not math.isfinite(du.dot(du)) and not np.isfinite(du).all():
            return math.inf  # NaN would compare as feasible below (max(0.0, nan) == 0.0)
        if self._all_rows:
            # with an auxiliary output every row of the QP is tested at once: l <= A du <= u
            # with this sample's bounds (which the QP then reuses)
            if self._bounds_step != self.n_steps:
                self._step_bounds()
            w = self._A @ du
            t = self._t
            np.subtract(self._lower, w, out=t)
            worst = float(t.max())
            np.subtract(w, self._upper, out=t)
            return max(0.0, worst, float(t.max()))
        if self._py_check:
            cons = self.constraints
            u_min, u_max, du_min, du_max = cons.u_min, cons.u_max, cons.du_min, cons.du_max
            u = self.u_prev
            worst = 0.0
            for d in du.tolist():
                u += d
                worst = max(worst, du_min - d, d - du_max, u_min - u, u - u_max)
            if self._aux is not None:
                worst = max(worst, self._aux.violation(du))
            return worst
        w = self._A[: 2 * self.c] @ du
        w[: self.c] += self.u_prev
        w -= self._mid
        np.abs(w, out=w)
        w -= self._half
        worst_np = max(0.0, float(w.max()))
        if self._aux is not None:
            worst_np = max(worst_np, self._aux.violation(du))
        return worst_np

    # -- state -----------------------------------------------------------------------------
    def reset(self, y: float | None = None, u: float | None = None) -> None:
        """Forget the past: the plant is taken at rest at output ``y`` (default: the next
        measurement) with input ``u`` (default: ``u0``)."""
        y = optional(real, "y", y, max_abs=MAX_MAGNITUDE)
        u = optional(real, "u", u, max_abs=MAX_MAGNITUDE)
        self.u_prev = self._u0 if u is None else u
        self._y0 = np.zeros(self._s_ext.size)
        self._y0_ahead = self._y0[1 : self.p + 1]  # y0(k+1 … k+p), a view (y0 changes in place)
        self._tmp = np.empty(self._s_ext.size)
        self._started = y is not None
        if y is not None:
            self._y0[:] = float(y)
        self._plan = np.zeros(self.c)
        self._hist = np.zeros(self._s_ext.size)  # applied input changes, a ring buffer
        self._hpos = self._hist.size - 1  # where the latest change is (the next goes to 0)
        self._hist_old = 0.0  # sum of the changes older than the history
        self._d = 0.0
        if self._aux is not None:
            self._aux.reset()
        self.last_status: Status | ClosedFormStatus | str = "reset"
        self.last_fallback: str | None = None
        self.last_fast_path = False
        self.last_iterations = 0
        self.n_steps = 0
        self._bounds_step = -1  # the sample whose QP bounds are in self._lower/_upper
        self.n_solves = 0
        self.n_fast_path = 0
        self.n_fallbacks = 0
        self.n_invalid = 0
        self.n_output_scale_rejected = 0
        self._refused_scale = math.nan

    @property
    def free_response(self) -> np.ndarray:
        """Model-only prediction :math:`y^0(k) \\dots y^0(k+M-1)` from the applied moves."""
        return self._y0.copy()

    # -- the loop --------------------------------------------------------------------------
    def _reference(self, y: float, setpoint: Any) -> np.ndarray | None:
        if isinstance(setpoint, float | int):
            sp = float(setpoint)
            if not abs(sp) < MAX_MAGNITUDE:  # NaN fails too
                return None
            if self.alpha == 0.0:
                return np.full(self.p, sp)
            return self._alpha_pow * y + (1.0 - self._alpha_pow) * sp
        try:
            sp_arr = np.asarray(setpoint, dtype=np.float64)
        except (TypeError, ValueError) as err:  # a string, a ragged list, an object
            raise InputTypeError(
                f"setpoint: expected a number or {self.p} numbers, got {type(setpoint).__name__}"
            ) from err
        if sp_arr.ndim == 0:
            return self._reference(y, float(sp_arr))
        sp_arr = fit_preview(sp_arr, self.p)
        if not np.abs(sp_arr).max() < MAX_MAGNITUDE:  # NaN fails too
            return None
        return _reference_trajectory(y, sp_arr, self.alpha)  # eq. (16)

    def step(self, y: float, setpoint: Any) -> float:  # ~100 lines: the hot path, kept flat
        """One sample: take the measured output and set-point, return the input to apply now.

        Parameters
        ----------
        y
            Measured output :math:`y(k)`.
        setpoint
            :math:`y^{sp}`: a scalar, or the ``p`` future values :math:`y^{sp}(k+1 \\dots k+p)`.

        Returns
        -------
        float
            :math:`u(k) = u(k-1) + \\Delta u(k)`.
        """
        # One sample in one flat body (`admc bench solve` times it; each call saved counts):
        # e = y_ref - f, f(k+i|k) = y0(k+i) + (y(k) - y0(k)) (eqs 16, 19); du = H e (eq. 20);
        # the QP of eq. (15) only when du breaks a bound; u(k) = u(k-1) + du(0), clipped.
        self.n_steps += 1
        y = float(y)
        y0 = self._y0
        e = self._e
        tp = type(setpoint)
        if tp is not float and (tp is np.float64 or tp is int or tp is np.float32):
            setpoint = float(setpoint)  # numpy scalars and ints take the fast path too
            tp = float
        if tp is float and abs(y) < MAX_MAGNITUDE and abs(setpoint) < MAX_MAGNITUDE:
            # scalar set-point: e = y_ref - y0[1:p+1] - (y - y0[0]) in as few numpy calls as
            # possible; y_ref(k+i) = sp + α^i (y - sp) is eq. (16) solved for a constant y_sp
            if not self._started:
                self._start(y)
            shift = setpoint - (y - y0[0])
            if self.alpha == 0.0:
                np.subtract(shift, self._y0_ahead, out=e)
            else:
                np.multiply(self._alpha_pow, y - setpoint, out=e)
                e += shift
                e -= self._y0_ahead
        else:
            y_ref = self._reference(y, setpoint) if abs(y) < MAX_MAGNITUDE else None
            if y_ref is None:
                self.n_invalid += 1
                self.last_status = "invalid_input"
                self.last_fallback = "hold"
                self._apply(0.0)
                return self.u_prev
            if not self._started:
                self._start(y)
            with np.errstate(over="ignore", invalid="ignore"):  # checked just below
                np.subtract(y_ref, self._y0_ahead, out=e)
                e -= y - y0[0]
            if not np.isfinite(e).all():  # overflow (|y - sp| ~ 1e308): nothing to act on
                self.n_invalid += 1
                self.last_status = "invalid_input"
                self.last_fallback = "hold"
                self._apply(0.0)
                return self.u_prev
        du = self._H @ e
        self.last_fallback = None
        self.last_iterations = 0
        if not math.isfinite(du.dot(du)) and not np.isfinite(du).all():
            # finite but overflowing data (|y - sp| ~ 1e308): no move can be computed from it
            self.n_invalid += 1
            self.last_status = "invalid_input"
            self._plan = self._fallback(du)
            self._apply(float(self._plan[0]))
            return self.u_prev
        cons = self.constraints
        if self.solver == "closed-form" or not self._bounded:
            # eq. (20) as it is: honest about a bound it breaks (admc.dmc.solve.ClosedFormStatus)
            self.last_status = (
                ClosedFormStatus.UNCONSTRAINED_VIOLATES
                if self._bounded and self._violation(du) > CLOSED_FORM_TOL
                else Status.OPTIMAL
            )
            self.last_fast_path = True
        elif self.solver == "closed-form-clipped":
            clipped = self._violation(du) > CLOSED_FORM_TOL
            du = clip_moves(du, cons, self.u_prev)
            self.last_status = ClosedFormStatus.INFEASIBLE_CLIPPED if clipped else Status.OPTIMAL
            self.last_fast_path = True
        elif self.fast_path and self._violation(du) == 0.0:
            self.last_status = Status.OPTIMAL
            self.last_fast_path = True
            self.n_fast_path += 1
        else:
            du = self._solve_qp(e, du)
        self._plan = du
        move = du[0]
        if self._bounded and self.solver != "closed-form":
            # remove solver-tolerance violations from the move actually applied
            lo = max(cons.du_min, cons.u_min - self.u_prev)
            hi = min(cons.du_max, cons.u_max - self.u_prev)
            move = min(max(move, lo), hi) if lo <= hi else clip_moves(du[:1], cons, self.u_prev)[0]
        if not math.isfinite(move):  # cannot happen with the guards above; never apply it
            move = 0.0
            self.last_fallback = FALLBACKS[2]
        self._apply(float(move))
        return self.u_prev

    def _step_bounds(self) -> None:
        """This sample's QP bounds: the thrust rows from u(k-1), the auxiliary rows from the
        auxiliary free response."""
        cons = self.constraints
        self._lower_u.fill(cons.u_min - self.u_prev)  # views of the thrust rows' bounds
        self._upper_u.fill(cons.u_max - self.u_prev)
        if self._aux is not None:
            self._aux.write_bounds()
        self._bounds_step = self.n_steps

    def _solve_qp(self, e: np.ndarray, du_unc: np.ndarray) -> np.ndarray:
        backend = self._backend
        assert backend is not None  # closed forms never reach here
        if self._bounds_step != self.n_steps:
            self._step_bounds()
        self.last_fast_path = False
        self.n_solves += 1
        q = self._neg_Gt @ e
        if not math.isfinite(q.dot(q)) and not np.isfinite(q).all():
            self.last_status = Status.ERROR
            return self._fallback(du_unc)
        try:  # the data is valid by construction: bounds from validated Constraints
            x, status, iterations = backend.solve_trusted(q, self._lower, self._upper)
        except solvers.QPError:  # never raise inside the loop
            self.last_status = Status.ERROR
            return self._fallback(du_unc)
        self.last_status = status
        self.last_iterations = iterations
        if x is not None and (
            status.is_optimal
            or (
                status in (Status.MAX_ITER, Status.TIME_LIMIT) and self._violation(x) <= ITERATE_TOL
            )
        ):
            return np.asarray(x, dtype=np.float64)
        return self._fallback(du_unc)

    def _fallback(self, du_unc: np.ndarray) -> np.ndarray:
        """The first fallback that applies (:func:`admc.dmc.fallbacks.fallback_moves`), counted."""
        self.n_fallbacks += 1
        du, self.last_fallback = fallback_moves(
            self._plan, du_unc, self._violation, self.constraints, self.u_prev, self.c
        )
        return du

    def _start(self, y: float) -> None:
        """First measurement: the plant at rest at ``y``, plus any disturbance already fed."""
        self._y0[:] = y
        if self._d and self._sd is not None:
            self._y0 += self._sd * self._d
        self._started = True

    def _apply(self, move: float) -> None:
        y0 = self._y0
        y0[:-1] = y0[1:]
        if move:
            tmp = self._tmp
            np.multiply(self._s_ext, move, out=tmp)
            y0 += tmp
        # O(1) in the loop: the oldest change leaves the ring into the settled sum
        pos = self._hpos + 1 if self._hpos + 1 < self._hist.size else 0
        self._hist_old += self._hist[pos]
        self._hist[pos] = move
        self._hpos = pos
        aux = self._aux
        if aux is not None:  # the auxiliary free response, shifted the same way (inline: hot)
            z0 = aux.z0
            if aux.z_meas is not None:  # fold the correction in before shifting
                z0 += aux.z_meas - z0[0]
                aux.z_meas = None
            z0[:-1] = z0[1:]
            if move:
                ztmp = aux.tmp
                np.multiply(aux.g, move, out=ztmp)
                z0 += ztmp
        self.u_prev += move

    @property
    def plan(self) -> np.ndarray:
        """The last planned move sequence :math:`\\Delta u(k) \\dots \\Delta u(k+c-1)`."""
        return self._plan.copy()
