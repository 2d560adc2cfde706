"""Adaptive DMC (§3.1, §4, Figs 3-6): RLS on the ARX, step responses from the estimates, and a
supervisor that switches between the nominal and a disturbance step-response model.

Per sample :math:`k` the controller

1. updates the RLS estimate :math:`\\hat\\theta = [a_1, a_2, b_1]` of eqs (9)-(11) with
   :math:`\\varphi(k) = [-y(k-1), -y(k-2), u(k-1)]` (deviation variables around the first sample);
2. gives the supervisor the estimated poles; it compares them with the nominal model's poles and,
   with hysteresis and a minimum dwell time, decides the mode (Fig. 6);
3. in ``disturbance`` mode, evaluates the cached CasADi step-response Function at
   :math:`\\hat\\theta` (every ``refresh`` samples) and hands the result to :class:`admc.DMC`
   through :meth:`~admc.DMC.set_step_response` (the solver is kept) — unless the estimate is
   rejected; in ``nominal`` mode the nominal step response is used;
4. runs the DMC step.

An estimate is **rejected** (the last good model kept, :attr:`AdaptiveDMC.n_rejected` counted) if
it is non-finite, unstable (a pole on or outside the unit circle), has a non-positive DC gain, or
makes :math:`G^\\top G + rI` not positive definite.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validate import MAX_MAGNITUDE, boolean, instance, integer, optional, real
from ..dmc.controller import DMC, PreparedModel
from ..dmc.history import DEFAULT_HISTORY_LENGTH, History
from ..dmc.problem import MAX_HORIZON, Constraints
from ..estimation.rls import RLS
from ..exceptions import AdmcError, ProblemError
from ..models.arx import (
    MAX_STEP_SAMPLES,
    ARXModel,
    max_unrolled_samples,
    step_response_function,
)
from ..models.identification import excitation
from .modes import DISTURBANCE, NOMINAL, _SupervisedDMC
from .pole_supervisor import Supervisor, SupervisorConfig
from .poles import _roots_list


class AdaptiveDMC(_SupervisedDMC):
    """ADMC: :class:`admc.DMC` whose step-response model follows RLS estimates via a supervisor.

    Parameters
    ----------
    nominal
        The nominal ARX model (default the paper's, eqs 6-7); its order sets the RLS regressor.
    p, c, r, alpha, constraints, solver, u0
        As :class:`admc.DMC`.
    n_model
        Length of the step responses generated from the nominal model and from each estimate
        (default ``max(p + 1, 300)``); unlike :class:`admc.DMC`'s ``n_model`` it is not a
        truncation of a given response but the length evaluated.
    rls
        The estimator (default :meth:`admc.RLS.paper_arx`-like: λ = 0.97, ρ = 1e6, initial pole
        estimates 1, eqs 13-14), sized for ``nominal``'s orders.
    supervisor
        :class:`SupervisorConfig`.
    adapt
        False deactivates adaptation (the paper's "deactivated adaptation", §4): a plain DMC
        that still runs the estimator for the record.
    refresh
        Samples between re-evaluations of the step response in disturbance mode.
    reference
        The model whose poles and gain the supervisor compares the estimates with (default
        ``nominal``). Use a model of the real loop (e.g. :func:`admc.identify_plant`): the RLS
        converges to the real loop, not to the paper's.
    dither
        Amplitude of a PRBS added to the controller's output, the persistent excitation RLS needs
        (§3.1: the paper uses a PWM signal); 0 disables it.
    dither_hold
        Samples each PRBS bit is held.
    gain_bound
        An estimate whose DC gain :math:`\\hat B(1)/\\hat A(1)` differs from the reference's by
        more than this fraction is rejected (the loop's structural gain is 1, from the PID's
        integral action; default 0.5).
    min_excitation
        RLS is updated only when some entry of the regressor moved by more than this since
        the last sample (m); :attr:`n_unexcited` counts the skipped samples.
    disturbance_model
        The paper's scheme (§3.1): one fixed ARX used in ``disturbance`` mode instead of the
        running estimate (:func:`paper_disturbance_model`).
    history_length
        Samples kept in :attr:`history` (a ring buffer, so memory stays flat in a long flight;
        default 24,000 = 10 min at 40 Hz).

    Notes
    -----
    The dither is a known input: it goes into the prediction (:meth:`admc.DMC.add_known_input`),
    so the DMC does not fight it. A model swap re-predicts the free response from the input
    history (:meth:`admc.DMC.set_step_response`). A periodic refresh in ``disturbance`` mode
    is spread over two samples: the step response is evaluated and its matrices built
    (:meth:`admc.DMC.prepare_step_response`) on one, swapped in on the next; the switches
    themselves swap a model prepared at construction.
    """

    def __init__(  # ~130 lines: 20 validated options wired once; the checks read in order
        self,
        nominal: ARXModel | None = None,
        p: int = 20,
        c: int = 5,
        r: float = 0.01,
        alpha: float = 0.0,
        constraints: Constraints | None = None,
        solver: str = "osqp",
        n_model: int | None = None,
        *,
        u0: float = 0.0,
        rls: RLS | None = None,
        supervisor: SupervisorConfig | None = None,
        adapt: bool = True,
        refresh: int = 10,
        reference: ARXModel | None = None,
        dither: float = 0.0,
        dither_hold: int = 8,
        dither_seed: int = 0,
        gain_bound: float = 0.5,
        min_excitation: float = 1e-4,
        disturbance_model: ARXModel | None = None,
        history_length: int = DEFAULT_HISTORY_LENGTH,
        **dmc_kwargs: Any,
    ) -> None:
        self.nominal = ARXModel.paper() if nominal is None else nominal
        instance("nominal", self.nominal, ARXModel, "an admc.ARXModel or None")
        if not self.nominal.is_stable:
            raise ProblemError("nominal: the nominal model must be stable")
        p = integer("p", p, low=1, high=MAX_HORIZON)
        n_model = optional(integer, "n_model", n_model, low=p, high=MAX_STEP_SAMPLES)
        n = n_model or max(p + 1, 300)
        longest = max_unrolled_samples(self.nominal.na, self.nominal.nb)
        if n > longest:  # the RLS re-derives s^u from a CasADi function of this length
            field = "n_model" if n_model else "p"
            raise ProblemError(
                f"{field}: the adaptive step response is at most {longest} samples for an "
                f"ARX({self.nominal.na},{self.nominal.nb}) model, so n_model <= {longest} and "
                f"p < {longest}; got {field} = {n_model or p}"
            )
        if rls is not None:
            instance("rls", rls, RLS, "an admc.RLS or None")
        if supervisor is not None:
            instance("supervisor", supervisor, SupervisorConfig, "an admc.SupervisorConfig")
        for name, model in (("reference", reference), ("disturbance_model", disturbance_model)):
            if model is not None:
                instance(name, model, ARXModel, "an admc.ARXModel or None")
        u0 = real("u0", u0, max_abs=MAX_MAGNITUDE)
        dither = real("dither", dither, low=0.0, max_abs=MAX_MAGNITUDE)
        dither_hold = integer("dither_hold", dither_hold, low=1)
        dither_seed = integer("dither_seed", dither_seed, low=0)
        gain_bound = real("gain_bound", gain_bound, low=0.0, allow_inf=True)
        min_excitation = real("min_excitation", min_excitation, low=0.0, allow_inf=True)
        refresh = integer("refresh", refresh, low=1)
        adapt = boolean("adapt", adapt)
        self._s_nominal = self.nominal.step_response(n)
        self.dmc = DMC(
            self._s_nominal,
            p,
            c,
            r,
            alpha=alpha,
            constraints=constraints,
            solver=solver,
            u0=u0,
            **dmc_kwargs,
        )
        na, nb = self.nominal.na, self.nominal.nb
        self._na, self._nb = na, nb
        self._step_fn = step_response_function(na, nb, n)
        if rls is None:
            theta0 = np.r_[np.ones(na), np.zeros(nb)]  # "initial estimates = 1 for the poles"
            rls = RLS(na + nb, theta0=theta0)
        if rls.n_params != na + nb:
            raise ProblemError(
                f"rls: expected {na + nb} parameters for na={na}, nb={nb}, got {rls.n_params}"
            )
        self.rls = rls
        ref = reference or self.nominal
        self.reference = ref
        self.supervisor = Supervisor(ref.poles, supervisor, nominal_gain=ref.dc_gain)
        self.dither = dither
        self.gain_bound = float(gain_bound)
        self.min_excitation = float(min_excitation)
        self.n_unexcited = 0
        self._phi_prev: list[float] | None = None
        self._s_disturbance: np.ndarray | None = None
        if disturbance_model is not None:
            if not disturbance_model.is_stable:
                raise ProblemError("disturbance_model: expected a stable admc.ARXModel")
            self._s_disturbance = disturbance_model.step_response(n)
        self.disturbance_model = disturbance_model
        self._last_dither = 0.0
        self._last_output: float | None = float(u0)  # the input before the first step
        self._gain = math.nan
        self._coef_bound = [float(math.comb(na, i + 1)) for i in range(na)]
        self._nan_poles = [complex(math.nan, math.nan)] * na
        self._poles: list[complex] = _roots_list(self.rls.theta[:na].tolist())
        self._dither_seq = (
            excitation("prbs", 1 << 14, dither, max(1, int(dither_hold)), dither_seed)
            if dither
            else None
        )
        self.refresh = refresh
        self.adapt = bool(adapt)
        self.p = self.dmc.p
        self._u0 = float(u0)
        self._phi: list[float] | None = None  # the regressor, eq. (8), in deviation variables
        self._y0 = 0.0
        self.mode = NOMINAL
        self.n_rejected = 0
        self.n_model_updates = 0
        self._since_refresh = 0
        self.last_estimate_ok = False
        # the models swapped in on a switch, prepared once (no factorisation in the loop)
        self._prepared_nominal = self.dmc.prepare_step_response(self._s_nominal)
        self._prepared_disturbance = (
            None
            if self._s_disturbance is None
            else self.dmc.prepare_step_response(self._s_disturbance)
        )
        self._pending: PreparedModel | None = None  # a refresh prepared, swapped in next sample
        # the CasADi step response evaluated through preallocated buffers (no DM conversion)
        self._theta_in = np.zeros(na + nb)
        self._s_out = np.zeros(n)
        buf, self._eval_step = self._step_fn.buffer()
        buf.set_arg(0, memoryview(self._theta_in))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(self._s_out))  # type: ignore[call-arg, arg-type]
        self._step_buffer = buf  # keeps the buffer (and its views) alive
        self.history = History(
            history_length,
            {
                "mode": object,
                "theta": np.float64,
                "poles": np.complex128,
                "trace_P": np.float64,
                "distance": np.float64,
                "gain_deviation": np.float64,
            },
        )

    # controllers' interface ------------------------------------------------------------------
    def step(self, y: float, setpoint: Any) -> float:
        """One sample: estimate, supervise, maybe swap the model, then the DMC step."""
        y = float(y)
        finite = math.isfinite(y)
        poles = None
        if finite:
            phi = self._phi
            if phi is None:  # first sample: deviation variables around it, past at rest
                self._y0 = y
                phi = self._phi = [0.0] * (self._na + self._nb)
            prev = self._phi_prev
            threshold = self.min_excitation
            moved = threshold <= 0 or prev is None
            if not moved:
                assert prev is not None
                for a, b in zip(phi, prev, strict=True):
                    if abs(a - b) > threshold:
                        moved = True
                        break
            self._phi_prev = phi.copy()
            if moved:  # gate: no update on data that carries no information (a still hover)
                self.rls._step(phi, y - self._y0)
            else:
                self.n_unexcited += 1
            poles = self._valid_poles(self.rls._theta_list)
        mode = self.supervisor.update(poles, self._gain if poles is not None else None)
        if self.adapt:
            self._apply_mode(mode)
        u = self.dmc.step(y, setpoint)
        if self._dither_seq is not None:
            previous = self._last_dither
            u = self._dithered(u)
            # the dither is a known input: its effect goes into the prediction (s Δdither)
            self.dmc.add_known_input(self._last_dither - previous)
        if finite and self._phi is not None:  # φ(k+1) = [-y(k), -y(k-1), …, u(k), …]
            phi = self._phi
            na = self._na
            if na:
                phi[1:na] = phi[: na - 1]
                phi[0] = -(y - self._y0)
            if self._nb:
                phi[na + 1 :] = phi[na:-1]
                phi[na] = u - self._u0
        self._record()
        return u

    def _dithered(self, u: float) -> float:
        """Add this sample's PRBS dither, kept inside the input box and the move limits relative
        to the last *output* (so the dither never breaks the constraints the DMC honoured)."""
        assert self._dither_seq is not None
        cons = self.dmc.constraints
        d = float(self._dither_seq[self.dmc.n_steps % self._dither_seq.size])
        lo, hi = cons.u_min, cons.u_max
        if self._last_output is not None:
            lo = max(lo, self._last_output + cons.du_min)
            hi = min(hi, self._last_output + cons.du_max)
        out = min(max(u + d, lo), hi) if lo <= hi else u
        self._last_dither = out - u
        self._last_output = out
        return out

    def record_applied(self, u: float) -> None:
        """As :meth:`admc.DMC.record_applied`; ``u`` is what the plant got, dither included
        (the dither is taken out before the DMC's history is corrected)."""
        self.dmc.record_applied(float(u) - self._last_dither)
        self._last_output = float(u)

    def record_output(self, z: float) -> None:
        """As :meth:`admc.DMC.record_output` (the measured auxiliary output, e.g. thrust)."""
        self.dmc.record_output(z)

    # internals -------------------------------------------------------------------------------
    def _valid_poles(self, values: list[float]) -> list[complex] | None:
        """The estimate's poles if the estimate is usable (stable, positive gain near the
        reference's), else ``None``; also sets :attr:`last_estimate_ok` and the gain."""
        na = self._na
        a = values[:na]
        ok = True
        for i, v in enumerate(a):
            # a stable monic polynomial has |a_i| <= binom(na, i+1): anything larger (or
            # non-finite) is rejected before its roots are computed (they cannot overflow)
            if not abs(v) <= self._coef_bound[i]:
                ok = False
                break
        b_sum = 0.0
        for v in values[na:]:
            b_sum += v
        if not ok or not math.isfinite(b_sum):
            self.last_estimate_ok = False
            self._poles = self._nan_poles
            self._gain = math.nan
            return None
        poles = self._poles = _roots_list(a)
        a_sum = 1.0
        for v in a:
            a_sum += v
        self._gain = b_sum / a_sum if a_sum else math.inf
        ref_gain = self.supervisor.nominal_gain
        ok = a_sum != 0 and self._gain > 0
        if ok:
            for z in poles:
                if not abs(z) < 1.0:
                    ok = False
                    break
        if ok and ref_gain:
            ok = abs(self._gain / ref_gain - 1.0) <= self.gain_bound
        self.last_estimate_ok = ok
        return poles if ok else None

    def _swap(self, model: PreparedModel | np.ndarray) -> None:
        try:
            self.dmc.set_step_response(model)
            self.n_model_updates += 1
        except AdmcError:  # never raise inside the loop; the model stays as it was
            self.n_rejected += 1

    def _apply_mode(self, mode: str) -> None:
        if mode == NOMINAL:
            self._pending = None
            if self.mode != NOMINAL:
                self._swap(self._prepared_nominal)
            self.mode = NOMINAL
            return
        entering = self.mode != DISTURBANCE
        if self._prepared_disturbance is not None:  # the paper's scheme: one fixed model
            if entering:
                self._swap(self._prepared_disturbance)
            self.mode = DISTURBANCE
            return
        self._since_refresh += 1
        if self._pending is not None:  # prepared on the last sample: swap it in now
            pending, self._pending = self._pending, None
            self._swap(pending)
        elif (entering or self._since_refresh >= self.refresh) and self.last_estimate_ok:
            self._since_refresh = 0
            self._theta_in[:] = self.rls._theta_list
            self._eval_step()  # the CasADi step response into self._s_out
            try:
                # the buffer is float64 of the model's length: straight to the checks that
                # matter in the loop (finite, bounded, G'G + rI positive definite)
                prepared = self.dmc._prepare(self._s_out.copy())
            except AdmcError:  # non-finite, or G'G + rI not positive definite
                self.n_rejected += 1
            else:
                if entering:  # the switch itself is not delayed
                    self._swap(prepared)
                else:
                    self._pending = prepared
        self.mode = DISTURBANCE

    def _record(self) -> None:
        sup = self.supervisor
        rls = self.rls
        self.history.record(
            (
                self.mode,
                rls._theta_list,
                self._poles,
                rls._trace,
                sup.distance,
                sup.gain_deviation,
            )
        )

    # inspection ------------------------------------------------------------------------------
    def trace_fields(self) -> dict[str, Any]:
        """This sample's mode, θ, poles, tr P and pole distance, for :class:`admc.Trace`."""
        mode, theta, poles, trace_p, distance, gain_deviation = self.history._rows[self.history.row]  # type: ignore[misc]
        return {
            "mode": mode,
            "theta": np.array(theta),
            "poles": np.array(poles, dtype=complex),
            "trace_P": trace_p,
            "pole_distance": distance,
            "gain_deviation": gain_deviation,
        }
