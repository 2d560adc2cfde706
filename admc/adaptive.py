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

import cmath
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ._validate import MAX_MAGNITUDE, boolean, instance, integer, optional, real
from .arx import MAX_STEP_SAMPLES, ARXModel, step_response_function
from .controller import DMC, PreparedModel
from .exceptions import AdmcError, ProblemError
from .history import DEFAULT_HISTORY_LENGTH, History
from .identification import excitation
from .problem import MAX_HORIZON, Constraints
from .rls import RLS

NOMINAL = "nominal"
DISTURBANCE = "disturbance"


def polynomial_roots(a: list[float]) -> np.ndarray:
    """Roots of :math:`z^n + a_1 z^{n-1} + \\dots + a_n` (the poles of :math:`A(z)`).

    Closed form for orders 1 and 2 (the paper's model; ``numpy.roots`` costs ~15 µs a call),
    ``numpy.roots`` above.
    """
    return np.array(_roots_list(list(a)), dtype=complex)


def _roots_list(a: list[float]) -> list[complex]:
    """:func:`polynomial_roots` as a list (the supervisor's per-sample path: no array)."""
    if len(a) == 0:
        return []
    if len(a) == 1:
        return [complex(-a[0])]
    if len(a) == 2:
        half = -0.5 * a[0]
        root = cmath.sqrt(half * half - a[1])
        return [half + root, half - root]
    return [complex(z) for z in np.roots(np.r_[1.0, a])]


def _hausdorff(p: list[complex], q: list[complex]) -> float:
    """:func:`pole_distance` on lists (the supervisor's per-sample path)."""
    if not p or not q:
        return 0.0 if len(p) == len(q) else math.inf
    worst = 0.0
    for a, b in ((p, q), (q, p)):
        for x in a:
            nearest = math.inf
            for z in b:
                dist = abs(x - z)
                if dist < nearest:
                    nearest = dist
            if nearest > worst or nearest != nearest:  # NaN propagates
                worst = nearest
    return worst


def pole_distance(poles: np.ndarray, reference: np.ndarray) -> float:
    """Hausdorff distance between two pole sets in the complex plane.

    .. math:: d = \\max\\big(\\max_i \\min_j |p_i - q_j|,\\; \\max_j \\min_i |p_i - q_j|\\big)

    Zero iff the sets coincide; invariant to ordering, so no pole matching is needed.
    """
    p = np.asarray(poles, dtype=complex).ravel().tolist()
    q = np.asarray(reference, dtype=complex).ravel().tolist()
    return _hausdorff(p, q)


@dataclass(frozen=True)
class SupervisorConfig:
    """The switching rule of the supervisor (Fig. 6).

    Switch to ``disturbance`` when the estimated poles stay farther than ``on_threshold`` from the
    nominal poles for ``confirm`` consecutive samples; switch back when they stay closer than
    ``off_threshold`` for ``confirm`` samples. Either switch is allowed only after ``dwell``
    samples in the current mode. ``off_threshold < on_threshold`` is the hysteresis band.
    ``warmup`` samples are ignored at start while the RLS converges from θ(0).

    ``gain_on`` / ``gain_off`` add a second signature, the relative deviation of the estimated
    DC gain :math:`\\hat B(1)/\\hat A(1)` from the reference's: leave when *either* signature
    crosses its ``on`` threshold, return when *both* are below their ``off`` thresholds. The
    defaults (``inf``) give the paper's pure pole rule; :data:`MEASURED_RULE` is the rule our
    measurements support (docs/adaptive.md: under a force disturbance the estimated poles barely
    move but the estimated gain collapses).
    """

    on_threshold: float = 0.05
    off_threshold: float = 0.02
    confirm: int = 5
    dwell: int = 40
    warmup: int = 80
    gain_on: float = math.inf
    gain_off: float = math.inf

    def __post_init__(self) -> None:
        for name in ("on_threshold", "off_threshold"):
            v = real(name, getattr(self, name), low=0.0, low_open=True)
            object.__setattr__(self, name, v)
        if self.off_threshold >= self.on_threshold:
            raise ProblemError(
                f"off_threshold: must be < on_threshold ({self.on_threshold}), "
                f"got {self.off_threshold}"
            )
        for name in ("gain_on", "gain_off"):
            v = real(name, getattr(self, name), low=0.0, low_open=True, allow_inf=True)
            object.__setattr__(self, name, v)
        if self.gain_off > self.gain_on or (
            math.isfinite(self.gain_on) and self.gain_off == self.gain_on
        ):
            raise ProblemError(f"gain_off: must be < gain_on ({self.gain_on}), got {self.gain_off}")
        for name in ("confirm", "dwell", "warmup"):
            low = 1 if name == "confirm" else 0
            object.__setattr__(self, name, integer(name, getattr(self, name), low=low))


#: The rule our measurements support: poles as the paper, plus the DC-gain signature.
MEASURED_RULE = SupervisorConfig(
    on_threshold=0.1, off_threshold=0.06, gain_on=0.5, gain_off=0.25, confirm=5, dwell=40
)


class _ModeSwitch:
    """The counting both supervisors share: a switch needs ``confirm`` consecutive samples that
    ask for it and ``dwell`` samples in the current mode; each switch is recorded."""

    mode: str
    k: int
    _in_mode: int
    _streak: int
    switches: list[tuple[int, str]]

    def _reset_counters(self) -> None:
        self.mode = NOMINAL
        self.k = 0
        self._in_mode = 0
        self._streak = 0
        self.switches = []

    def _confirm(self, leaving: bool, confirm: int, dwell: int) -> str:
        self._streak = self._streak + 1 if leaving else 0
        if self._streak >= confirm and self._in_mode >= dwell:
            self.mode = DISTURBANCE if self.mode == NOMINAL else NOMINAL
            self.switches.append((self.k - 1, self.mode))
            self._in_mode = 0
            self._streak = 0
        return self.mode


class Supervisor(_ModeSwitch):
    """Hysteresis-and-dwell mode switch on the pole distance (:func:`pole_distance`) and,
    optionally, the relative DC-gain deviation."""

    def __init__(
        self,
        nominal_poles: np.ndarray,
        config: SupervisorConfig | None = None,
        nominal_gain: float = 1.0,
    ) -> None:
        self.nominal_poles = np.asarray(nominal_poles, dtype=complex)
        if self.nominal_poles.ndim != 1 or not np.isfinite(self.nominal_poles).all():
            raise ProblemError("nominal_poles: must be a 1-d sequence of finite poles")
        self._nominal_list = self.nominal_poles.ravel().tolist()  # converted once
        self.nominal_gain = real("nominal_gain", nominal_gain, max_abs=MAX_MAGNITUDE)
        self.config = SupervisorConfig() if config is None else config
        instance("config", self.config, SupervisorConfig, "admc.SupervisorConfig or None")
        self.reset()

    def reset(self) -> None:
        """Back to nominal, counters cleared."""
        self._reset_counters()
        self.distance = 0.0
        self.gain_deviation = 0.0

    def update(self, poles: np.ndarray | list[complex] | None, gain: float | None = None) -> str:
        """Feed this sample's estimated poles and DC gain (``None``: no valid estimate).

        Returns the mode, ``"nominal"`` or ``"disturbance"``.
        """
        cfg = self.config
        self.k += 1
        if self.k <= cfg.warmup:  # neither confirm nor dwell counts during the warm-up
            self._streak = 0
            return self.mode
        self._in_mode += 1
        if poles is None:
            self._streak = 0
            return self.mode
        if type(poles) is not list:
            poles = np.asarray(poles, dtype=complex).ravel().tolist()
        self.distance = d = _hausdorff(poles, self._nominal_list)
        g = 0.0
        if gain is not None and self.nominal_gain:
            g = abs(gain - self.nominal_gain) / abs(self.nominal_gain)
        self.gain_deviation = g
        if self.mode == NOMINAL:
            leaving = d > cfg.on_threshold or g > cfg.gain_on
        else:
            leaving = d < cfg.off_threshold and g < cfg.gain_off
        return self._confirm(leaving, cfg.confirm, cfg.dwell)


class _SupervisedDMC:
    """What an adaptive controller wrapping a :class:`admc.DMC` and a supervisor exposes."""

    dmc: DMC
    supervisor: Any

    @property
    def last_status(self) -> Any:
        """The DMC's last status."""
        return self.dmc.last_status

    @property
    def last_fast_path(self) -> bool:
        """Whether the DMC took the fast path."""
        return self.dmc.last_fast_path

    @property
    def last_fallback(self) -> str | None:
        """The DMC's last fallback."""
        return self.dmc.last_fallback

    @property
    def switch_times(self) -> list[tuple[int, str]]:
        """Sample indices and the mode entered at each switch."""
        return list(self.supervisor.switches)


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

    def __init__(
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


# --------------------------------------------------------------------------- force-adaptive DMC


@dataclass(frozen=True)
class ForceSupervisorConfig:
    r"""The switching rule of :class:`ForceSupervisor`, in units of the observer's noise.

    The two competing models are the nominal one (no force, :math:`F = 0`) and the disturbance
    one (the force :math:`\hat F` the observer estimates, fed forward through
    :math:`\mathbf s^d`). For the linear-Gaussian observer the log-likelihood ratio of the two
    given the data is :math:`\tfrac12 z^2` with :math:`z = \hat F/\sigma_F` (the Wald statistic
    of :math:`F = 0`; :math:`\sigma_F` = :attr:`admc.observer.ForceObserver.force_std`), so the
    rule thresholds :math:`|z|`:

    - enter ``disturbance`` when :math:`|z| > z_{on}` and :math:`|\hat F| > F_{min}` for
      ``confirm`` consecutive samples;
    - return to ``nominal`` when :math:`|z| < z_{off}` (or :math:`|\hat F| < F_{min}/2`) for
      ``confirm`` consecutive samples;
    - no switch within ``dwell`` samples of the last one; the first ``warmup`` samples are
      ignored and count towards neither ``confirm`` nor ``dwell``.

    The defaults make a false switch on 2 cm noise a > 4.5σ excursion held for 4 samples.
    """

    z_on: float = 4.5
    z_off: float = 2.0
    min_force: float = 0.15
    confirm: int = 4
    dwell: int = 20
    warmup: int = 10

    def __post_init__(self) -> None:
        for name in ("z_on", "z_off", "min_force"):
            object.__setattr__(self, name, real(name, getattr(self, name), low=0.0))
        if not self.z_off < self.z_on:
            raise ProblemError(f"z_off: must be < z_on ({self.z_on}), got {self.z_off}")
        for name in ("confirm", "dwell", "warmup"):
            low = 1 if name == "confirm" else 0
            object.__setattr__(self, name, integer(name, getattr(self, name), low=low))


class ForceSupervisor(_ModeSwitch):
    """Hysteresis-confirm-dwell switch on the observer's force statistic
    (:class:`ForceSupervisorConfig`)."""

    def __init__(self, force_std: float, config: ForceSupervisorConfig | None = None) -> None:
        self.force_std = real("force_std", force_std, low=0.0, low_open=True)
        self.config = ForceSupervisorConfig() if config is None else config
        instance("supervisor", self.config, ForceSupervisorConfig, "ForceSupervisorConfig or None")
        self.reset()

    def reset(self) -> None:
        """Back to nominal, counters cleared."""
        self._reset_counters()
        self.statistic = 0.0

    def update(self, force: float) -> str:
        """Feed this sample's force estimate (N); returns the mode."""
        cfg = self.config
        self.k += 1
        if self.k <= cfg.warmup or not math.isfinite(force):
            self._streak = 0
            return self.mode
        self._in_mode += 1
        z = self.statistic = abs(force) / self.force_std
        if self.mode == NOMINAL:
            leaving = z > cfg.z_on and abs(force) > cfg.min_force
        else:
            leaving = z < cfg.z_off or abs(force) < 0.5 * cfg.min_force
        return self._confirm(leaving, cfg.confirm, cfg.dwell)


class ForceAdaptiveDMC(_SupervisedDMC):
    r"""ADMC that adapts the prediction to the disturbance (the default of :func:`admc.admc_loop`).

    A :class:`admc.DMC` on the nominal step-response model of the loop, a
    :class:`admc.observer.ForceObserver` estimating the vertical force from the altitude and the
    applied thrust, and a :class:`ForceSupervisor` that switches between the two models of the
    paper's scheme (§3.1, Fig. 6): ``nominal`` (eq. 19's correction alone) and ``disturbance``,
    where the estimated force enters the prediction through eq. (17)'s
    :math:`\mathbf s^d \Delta\hat d(k)` — "a single step response model for different
    disturbance influence": the loop's response to a unit force, the same for a gust, a payload
    (:math:`-\Delta m\, g`) or a thrust loss (:math:`-(1-\eta)u_1`).

    Parameters
    ----------
    nominal
        The step response :math:`\mathbf s^u` (array) of the loop.
    p, c, r, alpha, constraints, solver, n_model, u0, output_constraint, z0
        As :class:`admc.DMC`.
    disturbance_response, disturbance_output_response
        :math:`\mathbf s^d` of the output (and of the auxiliary output) to a unit force step.
    observer
        The :class:`admc.observer.ForceObserver`.
    supervisor
        :class:`ForceSupervisorConfig`.
    adapt
        ``False``: the observer and supervisor run for the record, nothing is fed forward.
    always
        Feed :math:`\hat F` forward on every sample, whatever the mode (for comparison).
    alpha_disturbance
        Eq. (16)'s :math:`\alpha` while in ``disturbance`` mode (default 0.7: back to the
        set-point faster than the nominal mode's 0.9, which is chosen for noise); ``None``
        keeps one :math:`\alpha`.
    deadband
        The level fed forward follows :math:`\hat F` only when they differ by more than this
        (N; default 0.2, about 2.6 σ of the estimate under 2 cm noise), so that the
        estimate's noise stays out of the prediction (docs/adaptive.md).
    """

    def __init__(
        self,
        nominal: np.ndarray,
        p: int,
        c: int,
        r: float,
        alpha: float = 0.0,
        constraints: Constraints | None = None,
        solver: str = "osqp",
        n_model: int | None = None,
        *,
        disturbance_response: np.ndarray,
        observer: Any,
        disturbance_output_response: np.ndarray | None = None,
        supervisor: ForceSupervisorConfig | None = None,
        adapt: bool = True,
        always: bool = False,
        alpha_disturbance: float | None = 0.7,
        deadband: float = 0.2,
        history_length: int = DEFAULT_HISTORY_LENGTH,
        **dmc_kwargs: Any,
    ) -> None:
        from .observer import ForceObserver

        if not isinstance(observer, ForceObserver):
            raise ProblemError(
                f"observer: expected admc.observer.ForceObserver, got {type(observer).__name__}"
            )
        self.dmc = DMC(
            nominal,
            p,
            c,
            r,
            alpha=alpha,
            constraints=constraints,
            solver=solver,
            n_model=n_model,
            disturbance_response=disturbance_response,
            disturbance_output_response=disturbance_output_response,
            **dmc_kwargs,
        )
        self.observer = observer
        self.alpha_nominal = self.dmc.alpha
        self.alpha_disturbance = (
            self.dmc.alpha
            if alpha_disturbance is None
            else real("alpha_disturbance", alpha_disturbance, low=0.0, high=1.0, high_open=True)
        )
        self.dmc.set_alpha(self.alpha_disturbance)
        self.dmc.set_alpha(self.alpha_nominal)
        self.supervisor = ForceSupervisor(observer.force_std, supervisor)
        self.deadband = real("deadband", deadband, low=0.0, max_abs=MAX_MAGNITUDE)
        self.adapt = boolean("adapt", adapt)
        self.always = boolean("always", always)
        self.p = self.dmc.p
        self.mode = NOMINAL
        self.history = History(
            history_length, {"mode": object, "force": np.float64, "statistic": np.float64}
        )

    def step(self, y: float, setpoint: Any) -> float:
        """One sample: estimate the force, supervise, feed forward, then the DMC step."""
        force = self.observer.update(y)
        mode = self.supervisor.update(force)
        active = self.adapt and (self.always or mode == DISTURBANCE)
        if self.adapt and mode != self.mode:
            self.dmc.set_alpha(
                self.alpha_disturbance if mode == DISTURBANCE else self.alpha_nominal
            )
        self.mode = mode
        target = force if active else 0.0
        # the level fed forward moves only when the estimate left the band around it: the
        # estimate's noise does not reach the prediction, a real change does
        if not active or abs(target - self.dmc.disturbance) > self.deadband:
            self.dmc.feed_forward(target)
        u = self.dmc.step(y, setpoint)
        self.history.record((mode, force, self.supervisor.statistic))
        return u

    def record_applied(self, u: float) -> None:
        """As :meth:`admc.DMC.record_applied` (the manipulated variable)."""
        self.dmc.record_applied(u)

    def record_output(self, thrust: float) -> None:
        """The applied thrust: to the observer and to the DMC's thrust prediction."""
        self.observer.record_applied(thrust)
        self.dmc.record_output(thrust)

    def trace_fields(self) -> dict[str, Any]:
        """This sample's mode, force estimate and statistic, for :class:`admc.Trace`."""
        mode, force, statistic = self.history._rows[self.history.row]  # type: ignore[misc]
        return {"mode": mode, "force_estimate": force, "statistic": statistic}


# --------------------------------------------------------------------------- the paper's scheme

#: Forces (N) of the offline simulations behind :func:`paper_disturbance_model`.
PAPER_DISTURBANCE_FORCES = (-1.0, -0.5, 0.5)


def paper_disturbance_model(dt: float = 0.025) -> ARXModel:
    r""" "A single step response model for different disturbance influence" (§1, §3.1), fixed
    offline from simulations of the RLS estimates under a set of disturbances.

    For each force in :data:`PAPER_DISTURBANCE_FORCES` (a step from 2 s to 10 s at hover), the
    ``rls`` ADMC with adaptation off (dither 2 cm, the identified reference) records
    :math:`\hat\theta`; the model is the ARX(2,1) of the mean :math:`\hat\theta` over
    4-10 s of all runs (the estimate after the transient, while the force lasts). Cached per
    ``dt``; docs/adaptive.md gives the model it produced.
    """
    return _paper_disturbance_model(real("dt", dt, low=0.0, low_open=True))


@lru_cache(maxsize=4)
def _paper_disturbance_model(dt: float) -> ARXModel:
    from .loops import admc_loop
    from .quadrotor import Quadrotor
    from .scenarios import Scenario
    from .simulate import simulate

    thetas = []
    for force in PAPER_DISTURBANCE_FORCES:
        scenario = Scenario(
            "paper-model", disturbance=force, t_dist=2.0, dist_duration=8.0, t_end=10.0
        )
        ctl = admc_loop(dt=dt, variant="rls", adapt=False, dither=0.02, supervisor=MEASURED_RULE)
        trace = simulate(Quadrotor(), ctl, scenario, dt=dt)
        theta = np.asarray(trace.extra["theta"])
        thetas.append(theta[trace.t >= 4.0])
    mean = np.concatenate(thetas).mean(axis=0)
    model = ARXModel.from_theta(mean, 2, 1, dt)
    if not (model.is_stable and model.dc_gain > 0):
        raise ProblemError(f"paper_disturbance_model: the mean estimate {mean} is not usable")
    return model
