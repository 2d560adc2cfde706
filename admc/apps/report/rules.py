"""The verdict rules of the report (docs/report.md, "Verdict rules"): pure functions of the
numbers a section's table shows, each returning one of three levels.

Every verdict of the report is one of :data:`LEVELS`, drawn in three colours: it *holds*, it
holds *partly*, or it *does not hold*. A section computes its table, then passes the same
numbers to one of these rules; nothing here knows a figure or a controller, so each rule is
tested on synthetic numbers whose answer is known (tests/test_report_rules.py).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

HOLDS = "holds"
PARTLY = "partly"
FAILS = "does not hold"
#: The three levels of a verdict, best first.
LEVELS = (HOLDS, PARTLY, FAILS)
#: "Clearly lower": at least this fraction below the other value (:func:`lower`).
MARGIN = 0.1
#: A loop "fails" at a sampling time when its late swing exceeds this share of the step.
SWING_SHARE = 0.1


def _value(x: float) -> float:
    """A measured value for a comparison: NaN (not measured, never reached) counts as +inf."""
    v = float(x)
    return math.inf if math.isnan(v) else v


def all_of(checks: Sequence[bool]) -> str:
    """Holds if every check passes, does not hold if none does, partly otherwise.

    An empty list of checks judges nothing: :data:`FAILS` (no evidence is not a pass).
    """
    passed = sum(bool(c) for c in checks)
    if checks and passed == len(checks):
        return HOLDS
    return FAILS if passed == 0 else PARTLY


def lower(a: float, b: float, margin: float = MARGIN) -> str:
    """Is ``a`` lower than ``b`` (an error, a time)? Holds if ``a ≤ (1 − margin)·b``, partly if
    ``a`` is below ``b`` by less than that, does not hold if ``a ≥ b``. NaN counts as +inf."""
    va, vb = _value(a), _value(b)
    if va >= vb:
        return FAILS
    return HOLDS if va <= (1.0 - margin) * vb else PARTLY


def faster_chain(times: Sequence[float], tie: float = 0.0) -> str:
    """``times[0] < times[1] < …``: each adjacent pair compared, a pair within ``tie`` (or both
    never, NaN/inf) is not "faster"; :func:`all_of` the pairs."""
    vals = [_value(t) for t in times]
    pairs = [b - a > tie if math.isfinite(a) else False for a, b in itertools.pairwise(vals)]
    return all_of(pairs)


def ratio_target(ratio: float, target: float) -> str:
    """A ratio against a target below 1 (e.g. ADMC/DMC IAE ≤ 0.5): holds at or below the target,
    partly between the target and 1 (better, target missed), does not hold at 1 or above."""
    r = _value(ratio)
    if r <= target:
        return HOLDS
    return PARTLY if r < 1.0 else FAILS


def converges_slower(fast: Mapping[str, float], slow: Mapping[str, float]) -> str:
    """Figs 4-5: each parameter's time from which it stays within the band (inf: never), for the
    run claimed faster (``fast``) and the one claimed slower (``slow``).

    Holds if every parameter of both runs stays within the band and the slow run's time is
    at least the fast run's for each; does not hold if no parameter of either run does; partly
    otherwise (some converge, or they converge in the other order)."""
    names = list(fast)
    settled = [math.isfinite(_value(fast[n])) for n in names]
    settled += [math.isfinite(_value(slow[n])) for n in names]
    if not any(settled):
        return FAILS
    ordered = all(_value(slow[n]) >= _value(fast[n]) for n in names)
    return HOLDS if all(settled) and ordered else PARTLY


def loop_fails(late_swing: float, step: float, share: float = SWING_SHARE) -> bool:
    """A closed loop that does not work: its largest |h − h_sp| over the end of the run (the
    late swing) above ``share`` of the step, or not measured (NaN: the run failed)."""
    return not (_value(late_swing) <= share * abs(step))


def stable_with_margins(
    spectral_radius: float, phase_margin_deg: float, gain_margin_db: float
) -> str:
    """A linear loop: does not hold if unstable (spectral radius ≥ 1, or a phase margin ≤ 0°),
    holds with phase margin ≥ 45° and gain margin ≥ 6 dB, partly if stable with less."""
    rho, pm, gm = _value(spectral_radius), float(phase_margin_deg), float(gain_margin_db)
    if not rho < 1.0 or not pm > 0.0:
        return FAILS
    return HOLDS if pm >= 45.0 and gm >= 6.0 else PARTLY
