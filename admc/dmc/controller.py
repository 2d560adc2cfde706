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
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import toeplitz
from scipy.linalg.lapack import dposv as _dposv

import solvers
from solvers import Status

from .._validate import boolean, instance, integer, optional, real, settings, vector
from ..exceptions import ProblemError, SolverError
from .problem import (
    MAX_HORIZON,
    Constraints,
    DMCProblem,
    OutputConstraint,
    reference_trajectory,
)
from .qp import clip_moves, constraint_bounds, constraint_matrix
from .solve import (
    CLOSED_FORM_TOL,
    CLOSED_FORMS,
    ClosedFormStatus,
    check_solver_name,
    resolve_solver,
    translate_errors,
)

#: Measurements and set-points at or beyond this magnitude (or NaN) are not acted on: the input
#: is held and :attr:`DMC.n_invalid` counts them. Below it no step can overflow float64.
MAX_MAGNITUDE = 1e100

#: A max_iter/time_limit iterate is used if it violates no bound by more than this.
ITERATE_TOL = 1e-6

#: Fallback names, in the order they are tried when the QP gives no usable solution.
FALLBACKS = ("shifted-plan", "clipped-closed-form", "hold")


def _first_difference(z: np.ndarray, z_prev: float) -> np.ndarray:
    """:math:`z(k+i) - z(k+i-1)` for ``i = 0 … h-1``, with :math:`z(k-1)` = ``z_prev``."""
    dz = z.copy()
    dz[1:] -= z[:-1]
    dz[0] -= z_prev
    return dz


@dataclass(frozen=True, eq=False)
class PreparedModel:
    r"""A validated step-response model with its matrices, ready to swap into a :class:`DMC`
    (:meth:`DMC.prepare_step_response`).

    Attributes
    ----------
    s
        :math:`s(1) \dots s(N)`.
    s_ext
        :math:`\mathbf s` extended (settled) to the free response's length.
    G, Gt, neg_Gt
        The dynamic matrix of eq. (19), its transpose and negated transpose.
    H
        The closed-form gain of eq. (20).
    P
        The QP Hessian :math:`G^\top G + rI` (positive definite: its Cholesky succeeded).
    """

    owner: object
    s: np.ndarray
    s_ext: np.ndarray
    G: np.ndarray
    Gt: np.ndarray
    neg_Gt: np.ndarray
    H: np.ndarray
    P: np.ndarray


class DMC:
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
    ) -> None:
        constraints = Constraints() if constraints is None else constraints
        instance("constraints", constraints, Constraints, "admc.Constraints or None")
        if output_constraint is not None:
            instance("output_constraint", output_constraint, OutputConstraint, "OutputConstraint")
        u0 = real("u0", u0, max_abs=MAX_MAGNITUDE)
        p = integer("p", p, high=MAX_HORIZON)  # before any array is sized by them
        c = integer("c", c, high=MAX_HORIZON)
        s_full = vector("step_response", step_response, min_length=1, max_abs=MAX_MAGNITUDE)
        instance("solver", solver, str, "a solver name (str)")
        fast_path = boolean("fast_path", fast_path)
        solver_settings = settings("solver_settings", solver_settings)
        if p < 1:
            raise ProblemError(f"p, c: need 1 <= c <= p <= len(step_response); got p={p}")
        if n_model is not None:
            n_model = integer("n_model", n_model)
            if not p <= n_model <= s_full.size:
                raise ProblemError(
                    f"n_model: need p <= n_model <= len(step_response); got n_model={n_model}, "
                    f"p={p}, len={s_full.size}"
                )
            s_full = s_full[: int(n_model)]
        # DMCProblem validates every field once; the loop then only checks finiteness.
        proto = DMCProblem(s_full, p, c, r, 0.0, np.zeros(p), 0.0, u0, alpha, constraints)
        check_solver_name(solver)
        solver = resolve_solver(solver)
        self.p, self.c, self.r, self.alpha = proto.p, proto.c, proto.r, proto.alpha
        self.constraints = constraints
        self.solver = solver
        self.fast_path = bool(fast_path)
        self._n = proto.step_response.size
        self._bounded = not constraints.is_unbounded or output_constraint is not None
        self._alpha_pow = proto.alpha ** np.arange(1, proto.p + 1)
        self._u0 = float(u0)
        self._A = constraint_matrix(self.c)
        # feasibility test in absolute terms: rows w = A du (+ u_prev on thrust rows) must lie in
        # [mid - half, mid + half]; infinite bounds are clipped to 1e30 so mid, half stay finite
        big = 1e30
        lo = np.clip(
            np.r_[np.full(self.c, constraints.u_min), np.full(self.c, constraints.du_min)],
            -big,
            big,
        )
        hi = np.clip(
            np.r_[np.full(self.c, constraints.u_max), np.full(self.c, constraints.du_max)],
            -big,
            big,
        )
        self._mid = 0.5 * (lo + hi)
        self._half = 0.5 * (hi - lo)
        self._e = np.empty(self.p)
        self._py_check = self.c <= 16  # below this a Python loop beats numpy's call overhead
        self._set_model(np.array(proto.step_response))
        self._oc = output_constraint
        if output_constraint is not None:
            self._setup_output_constraint(output_constraint, z0)
        self._d = 0.0
        self._sd = self._disturbance_vector(
            "disturbance_response", disturbance_response, self._s_ext.size
        )
        self._sdz = None
        if output_constraint is not None:
            self._sdz = self._disturbance_vector(
                "disturbance_output_response", disturbance_output_response, self._zg.size
            )
        self._backend: solvers.Solver | None = None
        if solver not in CLOSED_FORMS:
            lower, upper = constraint_bounds(constraints, self._u0, self.c)
            if self._oc is not None:
                self._A = np.vstack([self._A, self._Az])
                lower, upper = np.r_[lower, self._zl], np.r_[upper, self._zu]
                self._lower, self._upper = lower, upper
                self._bind_output_views()
                self._output_bounds()
            with translate_errors():
                try:
                    self._backend = solvers.get_solver(solver, **solver_settings)
                except solvers.ProblemError as err:  # name the field: solver_settings
                    raise ProblemError(f"solver_settings: {err}") from err
                try:
                    qp = solvers.QP(self._P, np.zeros(self.c), self._A, lower, upper)
                    self._backend.setup(qp)
                except solvers.ProblemError as err:  # validated data the backend refuses
                    raise ProblemError(
                        f"solver: {solver!r} refuses this model ({err}); try another backend "
                        "or rescale the step response"
                    ) from err
            self._lower, self._upper = lower, upper
            self._lower_u, self._upper_u = lower[: self.c], upper[: self.c]
            self._t = np.empty(lower.size)
        self._all_rows = self._backend is not None and self._oc is not None
        self._bounds_step = -1
        self.reset(u=self._u0)

    # -- auxiliary output (e.g. thrust) ------------------------------------------------------
    def _setup_output_constraint(self, oc: OutputConstraint, z0: float) -> None:
        z0 = real("z0", z0, max_abs=MAX_MAGNITUDE)
        h = oc.horizon or self.c
        g = oc.step_response
        m = max(g.size, h + 1)
        self._zg = np.r_[g, np.full(m - g.size, g[-1])]
        Gz = np.asarray(toeplitz(self._zg[:h], np.zeros(self.c)), dtype=np.float64)
        rows = [Gz]
        self._z_rate = oc.n_rows == 2
        if self._z_rate:  # z(k+i) - z(k+i-1): the first row differs from the measured z(k-1)
            R = Gz.copy()
            R[1:] -= Gz[:-1]
            rows.append(R)
        self._Az = np.vstack(rows)
        self._Gz = Gz
        self._zh = h
        self._z_init = z0
        self._zl = np.empty(self._Az.shape[0])
        self._zu = np.empty(self._Az.shape[0])
        self._z0 = np.full(m, z0)
        self._ztmp = np.empty(m)
        self._z_meas: float | None = None

    def _z_free(self) -> tuple[np.ndarray, float]:
        r"""Free response :math:`z^{free}(k \dots k+h-1)` and :math:`z(k-1)`, feedback-corrected."""
        z0 = self._z0
        if self._z_meas is None:
            return z0[1 : self._zh + 1], float(z0[0])
        corr = self._z_meas - z0[0]
        return z0[1 : self._zh + 1] + corr, self._z_meas

    def _bind_output_views(self) -> None:
        """Views into the QP bounds and the auxiliary free response, so that the per-sample
        bounds are written by a few ufuncs with ``out=`` and no temporaries."""
        h, k = self._zh, 2 * self.c
        self._zv = self._z0[1 : h + 1]  # z0 is only ever changed in place
        self._zf_buf = np.empty(h)
        self._dz_buf = np.empty(h)
        self._lz, self._uz = self._lower[k : k + h], self._upper[k : k + h]
        self._lr, self._ur = self._lower[k + h : k + 2 * h], self._upper[k + h : k + 2 * h]

    def _output_bounds(self) -> None:
        r"""The auxiliary rows' bounds (after the 2c box rows) in ``self._lower``/``_upper``:
        :math:`z_{min} - z^{free}` and, with rate rows, the same for its first difference."""
        oc = self._oc
        assert oc is not None
        zf = self._zf_buf
        z0 = self._z0
        if self._z_meas is None:
            np.copyto(zf, self._zv)
            z_prev = float(z0[0])
        else:
            np.add(self._zv, self._z_meas - z0[0], out=zf)
            z_prev = self._z_meas
        np.subtract(oc.lower, zf, out=self._lz)
        np.subtract(oc.upper, zf, out=self._uz)
        if self._z_rate:
            dz = self._dz_buf
            np.subtract(zf[1:], zf[:-1], out=dz[1:])
            dz[0] = zf[0] - z_prev
            np.subtract(oc.rate_lower, dz, out=self._lr)
            np.subtract(oc.rate_upper, dz, out=self._ur)

    def _output_violation(self, du: np.ndarray) -> float:
        oc = self._oc
        assert oc is not None
        zf, z_prev = self._z_free()
        z = self._Gz @ du
        z += zf
        worst = max(0.0, oc.lower - z.min(), z.max() - oc.upper)
        if self._z_rate:
            dz = _first_difference(z, z_prev)
            worst = max(worst, oc.rate_lower - dz.min(), dz.max() - oc.rate_upper)
        return float(worst)

    def record_output(self, z: float) -> None:
        """The auxiliary output measured this sample (e.g. the thrust the motors applied).

        Its difference from the model's prediction corrects the auxiliary free response, as
        eq. (19)'s :math:`y(k) - f(k|k)` does for the output. Non-finite values are ignored.
        """
        z = float(z)
        if self._oc is not None and math.isfinite(z):
            self._z_meas = z

    # -- disturbance and known inputs (eq. 17) ------------------------------------------------
    @staticmethod
    def _disturbance_vector(name: str, value: np.ndarray | None, m: int) -> np.ndarray | None:
        if value is None:
            return None
        v = vector(name, value, min_length=1, max_abs=MAX_MAGNITUDE)
        # sd(1..) lands on y0[1..]: y0[i] += sd(i) Δd; y0[0] (now) is not changed
        out = np.zeros(m)
        n = min(v.size, m - 1)
        out[1 : n + 1] = v[:n]
        out[n + 1 :] = v[n - 1] if n < v.size else v[-1]
        return out

    def set_alpha(self, alpha: float) -> None:
        """Change eq. (16)'s reference-trajectory factor, ``0 <= alpha < 1`` (no QP data
        depends on it)."""
        a = real("alpha", alpha, low=0.0, high=1.0, high_open=True)
        self.alpha = a
        self._alpha_pow = a ** np.arange(1, self.p + 1)

    @property
    def disturbance(self) -> float:
        """The disturbance level :math:`d` last given to :meth:`feed_forward` (0 at reset)."""
        return self._d

    def feed_forward(self, d: float) -> None:
        r"""Tell the controller the disturbance level :math:`d(k)` before this sample's
        :meth:`step` (eq. 17's present term).

        The prediction gets :math:`\mathbf s^d\,\Delta d(k)` with
        :math:`\Delta d(k) = d(k) - d(k-1)`: :math:`y^0(k+i) \mathrel{+}= s^d(i)\Delta d(k)`. Needs
        ``disturbance_response``; non-finite or huge values are ignored (nothing raises in
        the loop).
        """
        if self._sd is None:
            return
        d = float(d)
        if not abs(d) < MAX_MAGNITUDE:
            return
        delta = d - self._d
        if delta:
            self._y0 += self._sd * delta
            if self._sdz is not None:
                self._z0 += self._sdz * delta
            self._d = d

    def add_known_input(self, delta: float) -> None:
        r"""An input change the controller did not choose but the plant gets (e.g. a dither),
        applied from this sample on: the prediction gets :math:`\mathbf s\,\delta` (and the
        auxiliary output :math:`\mathbf g\,\delta`), as a move would, but :attr:`u_prev` (the
        controller's own input) is unchanged. Call it after :meth:`step`."""
        delta = float(delta)
        if not (abs(delta) < MAX_MAGNITUDE) or not delta:
            return
        tmp = self._tmp
        np.multiply(self._s_ext, delta, out=tmp)
        self._y0 += tmp
        if self._oc is not None:
            ztmp = self._ztmp
            np.multiply(self._zg, delta, out=ztmp)
            self._z0 += ztmp
        self._hist[self._hpos] += delta

    # -- model -----------------------------------------------------------------------------
    def prepare_step_response(self, step_response: np.ndarray) -> PreparedModel:
        r"""Validate a step response and build its matrices, without changing the controller.

        Pure: returns a :class:`PreparedModel` (:math:`\mathbf s`, :math:`G`, :math:`H` of
        eq. 20 and the QP Hessian :math:`G^\top G + rI`) that :meth:`set_step_response` swaps
        in with no further factorisation. The adaptive controllers prepare a model on one
        sample and swap it in on the next, so no single sample pays for both.

        Raises
        ------
        ProblemError
            Too short, non-finite or too large values, or :math:`G^\top G + rI` not positive
            definite (its Cholesky factorisation fails).
        """
        if isinstance(step_response, PreparedModel):
            if step_response.owner is not self._model_key:
                raise ProblemError("step_response: prepared for another controller")
            return step_response
        s = vector("step_response", step_response, min_length=self._n, max_abs=MAX_MAGNITUDE)
        return self._prepare(np.array(s[: self._n], dtype=np.float64))

    def _prepare(self, s: np.ndarray) -> PreparedModel:
        if not float(np.abs(s).max()) < MAX_MAGNITUDE:  # NaN fails too; G'G cannot overflow
            raise ProblemError(
                f"step_response: needs finite values below {MAX_MAGNITUDE:g} in magnitude"
            )
        s_ext = np.empty(self._m)
        s_ext[: s.size] = s
        s_ext[s.size :] = s[-1]
        self._s0[1:] = s[: self.p]
        G = self._s0[self._g_index]  # G_ij = s(i - j + 1), 0 above the diagonal (eq. 19)
        Gt = np.ascontiguousarray(G.T)
        P = Gt @ G
        P.flat[:: self.c + 1] += self.r
        # H = (G'G + rI)^-1 G' (eq. 20) by Cholesky (LAPACK dposv): its success proves the QP
        # Hessian positive definite, so no eigen-check is needed downstream
        _, H, info = _dposv(P, Gt)
        if info != 0 or not math.isfinite(float(np.abs(H).max())):
            raise ProblemError(
                "step_response: G'G + rI is not positive definite (r = 0 needs G of full "
                "column rank)"
            )
        s.setflags(write=False)
        return PreparedModel(self._model_key, s, s_ext, G, Gt, -Gt, H, P)

    def _set_model(self, s: np.ndarray) -> None:
        # free-response vector covers k ... k+M-1 with M >= p+1; beyond N the response is settled
        self._m = max(self._n, self.p + 1)
        self._model_key = object()  # identifies this controller's prepared models
        self._s0 = np.zeros(self.p + 1)
        i, j = np.indices((self.p, self.c))
        self._g_index = np.where(i >= j, i - j + 1, 0)
        self._install(self._prepare(np.array(s, dtype=np.float64)))

    def _install(self, model: PreparedModel) -> None:
        self.step_response_ = model.s
        self._s_ext = model.s_ext
        self._G, self._Gt, self._neg_Gt = model.G, model.Gt, model.neg_Gt
        self._H, self._P = model.H, model.P
        self._model = model

    def set_step_response(
        self, step_response: np.ndarray | PreparedModel, *, repredict: bool = True
    ) -> None:
        r"""Swap in a new step-response model of the same length, keeping the solver.

        ``step_response`` is an array (at least as long as the current model; the rest is
        ignored) or a :class:`PreparedModel` from :meth:`prepare_step_response`. The QP
        Hessian is updated in place (same sparsity), so no solver is rebuilt. With
        ``repredict`` (default) the part of the free response due to the inputs already applied
        is predicted again with the new model from the input history (the last :math:`N`
        moves and the sum of older ones, which the truncated model treats as settled):

        .. math:: y^0(k+i) \mathrel{+}= \sum_{j \ge 0}
            \big(s_{new}(i+j+1) - s_{old}(i+j+1)\big)\,\Delta u(k-1-j)

        so every past move is predicted by one model, not by the models in force when each
        was made; the disturbance term and eq. (19)'s correction are kept. ``repredict=False``
        keeps the free response as it is.

        Raises
        ------
        ProblemError
            Wrong length, non-finite values, or :math:`G^\top G + rI` not positive definite.
        """
        try:
            model = self.prepare_step_response(step_response)  # type: ignore[arg-type]
        except ProblemError as err:
            raise ProblemError(f"step_response: rejected ({err})") from err
        old = self._model
        if self._backend is not None:
            try:
                with translate_errors():
                    # P is positive definite by construction (its Cholesky succeeded)
                    self._backend.update_trusted_hessian(model.P)
            except ProblemError as err:
                raise ProblemError(f"step_response: rejected ({err})") from err
            except SolverError:
                # a native update failure leaves the backend unusable: rebuild it on the old model
                self._rebuild_backend()
                raise
        self._install(model)
        if repredict:
            self._y0 += self._input_part(model.s_ext - old.s_ext)

    def _input_part(self, s_ext: np.ndarray) -> np.ndarray:
        r"""The free response's part due to the applied inputs, predicted with ``s_ext``.

        :math:`\sum_{j=0}^{n-1} s_{ext}(\min(i + j, M - 1))\,\Delta u(k-1-j)` plus the settled
        sum of older moves: one correlation of the padded model with the history.
        """
        m = s_ext.size
        hist = self._hist  # a ring: hist[self._hpos] is the change applied at k-1
        n = hist.size
        pos = self._hpos
        newest_first = np.concatenate((hist[pos::-1], hist[:pos:-1]))
        padded = np.empty(m + n - 1)
        padded[:m] = s_ext
        padded[m:] = s_ext[-1]
        out = np.correlate(padded, newest_first, "valid")
        out += s_ext[-1] * self._hist_old
        return out

    def _rebuild_backend(self) -> None:
        """Set the backend up again on the current model and bounds (after a native failure)."""
        assert self._backend is not None
        with translate_errors():
            self._backend.setup(
                solvers.QP(self._P, np.zeros(self.c), self._A, self._lower, self._upper)
            )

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
            if self._oc is not None:
                worst = max(worst, self._output_violation(du))
            return worst
        w = self._A[: 2 * self.c] @ du
        w[: self.c] += self.u_prev
        w -= self._mid
        np.abs(w, out=w)
        w -= self._half
        worst_np = max(0.0, float(w.max()))
        if self._oc is not None:
            worst_np = max(worst_np, self._output_violation(du))
        return worst_np

    @property
    def G(self) -> np.ndarray:
        """The current dynamic matrix (eq. 19)."""
        return self._G

    @property
    def H(self) -> np.ndarray:
        """The current closed-form gain (eq. 20)."""
        return self._H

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
        if self._oc is not None:
            self._z0[:] = self._z_init
            self._z_meas = None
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

    @property
    def free_response(self) -> np.ndarray:
        """Model-only prediction :math:`y^0(k) \\dots y^0(k+M-1)` from the applied moves."""
        return self._y0.copy()

    def record_applied(self, u: float) -> None:
        """Tell the controller the input the plant really applied at the last step.

        Use it when an actuator saturates or overrides the command: the move history then
        matches the plant, so the free response cannot wind up.
        """
        u = float(u)
        if not math.isfinite(u):
            return
        correction = u - self.u_prev
        if correction:
            self._y0 += self._s_ext * correction
            self._hist[self._hpos] += correction
            if self._oc is not None:
                self._z0 += self._zg * correction
            self.u_prev = u

    # -- the loop --------------------------------------------------------------------------
    def _reference(self, y: float, setpoint: Any) -> np.ndarray | None:
        if isinstance(setpoint, float | int):
            sp = float(setpoint)
            if not abs(sp) < MAX_MAGNITUDE:  # NaN fails too
                return None
            if self.alpha == 0.0:
                return np.full(self.p, sp)
            return self._alpha_pow * y + (1.0 - self._alpha_pow) * sp
        sp_arr = np.asarray(setpoint, dtype=np.float64)
        if sp_arr.ndim == 0:
            return self._reference(y, float(sp_arr))
        if sp_arr.shape != (self.p,):
            raise ProblemError(
                f"setpoint: expected a scalar or shape ({self.p},), got {sp_arr.shape}"
            )
        if not np.abs(sp_arr).max() < MAX_MAGNITUDE:  # NaN fails too
            return None
        return reference_trajectory(y, sp_arr, self.alpha)  # eq. (16)

    def step(self, y: float, setpoint: Any) -> float:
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
        if self._oc is not None:
            self._output_bounds()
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
        self.n_fallbacks += 1
        cons = self.constraints
        shifted = np.r_[self._plan[1:], 0.0]
        if np.isfinite(shifted).all() and self._violation(shifted) <= ITERATE_TOL:
            self.last_fallback = FALLBACKS[0]
            return shifted
        if np.isfinite(du_unc).all():
            self.last_fallback = FALLBACKS[1]
            return clip_moves(du_unc, cons, self.u_prev)
        self.last_fallback = FALLBACKS[2]
        return np.zeros(self.c)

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
        if self._oc is not None:
            z0 = self._z0
            if self._z_meas is not None:  # fold the correction in before shifting
                z0 += self._z_meas - z0[0]
                self._z_meas = None
            z0[:-1] = z0[1:]
            if move:
                ztmp = self._ztmp
                np.multiply(self._zg, move, out=ztmp)
                z0 += ztmp
        self.u_prev += move

    @property
    def plan(self) -> np.ndarray:
        """The last planned move sequence :math:`\\Delta u(k) \\dots \\Delta u(k+c-1)`."""
        return self._plan.copy()
