"""The adaptive benchmark's per-run metrics on a signal whose values are known by hand, and the
plan's pairing (every controller on every case, noise level and seed)."""

from __future__ import annotations

import types

import numpy as np
import pytest

from admc.apps.bench.cases import CONTROLLERS, plan, run_metrics
from admc.models.quadrotor import QuadrotorParams
from admc.sim.scenarios import SCENARIOS


def _trace(t, h, sp, thrust):
    dt = float(t[1] - t[0])
    iae = float(np.sum(np.abs(h - sp)) * dt)
    return types.SimpleNamespace(
        t=t, altitude=h, setpoint=sp, thrust=thrust, dt=dt, metrics=lambda: {"iae": iae}
    )


def test_metrics_of_a_known_excursion() -> None:
    """Hold at 1 m; from the payload's onset (2 s) the altitude is 0.1 m low for 1 s, then 0.03 m
    low for 1 s, then back; the thrust sits on T_max for the first half second after 4 s."""
    sc = SCENARIOS["payload"]
    dt = 0.025
    t = np.arange(800) * dt
    sp = np.ones_like(t)
    h = sp.copy()
    h[(t >= 2.0) & (t < 3.0)] -= 0.1
    h[(t >= 3.0) & (t < 4.0)] -= 0.03
    t_max = QuadrotorParams().max_thrust
    thrust = np.full_like(t, 5.0)
    thrust[(t >= 4.0) & (t < 4.5)] = t_max
    m = run_metrics(_trace(t, h, sp, thrust), sc, 0.0)
    assert m["peak"] == pytest.approx(0.1, abs=1e-12)
    assert m["back_5cm"] == pytest.approx(1.0, abs=1e-9)  # last sample outside: 2.975 s
    assert m["back_2cm"] == pytest.approx(2.0, abs=1e-9)
    late = t >= 4.0
    assert m["limit_share"] == pytest.approx(20 / late.sum(), abs=1e-12)
    assert m["oscillating"] == 0.0
    assert m["iae"] == pytest.approx(0.1 * 1.0 + 0.03 * 1.0, rel=1e-9)


def test_a_sustained_oscillation_is_flagged() -> None:
    sc = SCENARIOS["hover"]
    t = np.arange(1200) * 0.025
    sp = np.ones_like(t)
    h = sp + 0.05 * np.sin(2 * np.pi * t)  # std 0.035 m > 3·0.005 + 0.01
    m = run_metrics(_trace(t, h, sp, np.full_like(t, 5.0)), sc, 0.005)
    assert m["oscillating"] == 1.0


def test_the_plan_pairs_every_controller_on_every_run() -> None:
    runs = plan(3, cases=["hover", "disturbance"])
    by_point: dict[tuple, set] = {}
    for case, noise, seed, ctl in runs:
        by_point.setdefault((case, noise, seed), set()).add(ctl)
    assert all(ctls == set(CONTROLLERS) for ctls in by_point.values())
    # noise-free deterministic cases once, noisy ones once per seed
    assert {k for k in by_point if k[1] == 0.0} == {("hover", 0.0, 0), ("disturbance", 0.0, 0)}
    assert sum(1 for k in by_point if k[1] == 0.02) == 2 * 3


@pytest.mark.parametrize(
    ("case", "noise", "controller"),
    [
        ("bias_step", 0.01, "ADMC"),
        ("drift", 0.02, "DMC+filter"),
        ("payload80", 0.02, "oracle"),
        ("payload80", 0.0, "ADMC"),  # two switches
        ("drift", 0.0, "ADMC"),  # switches and faults
    ],
)
def test_a_row_flown_in_c_is_the_python_row(case: str, noise: float, controller: str) -> None:
    """``engine="c"`` (``admc bench cases --engine c``): a controller with a C path gives the
    Python engine's row to rounding, its switches and faults counted on the trace as the
    controller counts them; the oracle, which has none, is flown in Python."""
    from admc.apps.bench.cases import NUMERIC_FIELDS, run_one
    from admc.codegen.build import compiler

    if compiler() is None:
        pytest.skip("no C compiler on this machine: the C engine cannot be built")
    a, b = run_one(case, noise, 0, controller), run_one(case, noise, 0, controller, engine="c")
    assert a["status"] == b["status"] == "ok"
    for field in NUMERIC_FIELDS:
        if field in a and field not in ("seed", "noise"):
            assert b[field] == pytest.approx(a[field], rel=1e-9, abs=1e-12), field
    assert (a["switches"] > 0) == ((case, noise) in (("payload80", 0.0), ("drift", 0.0)))
