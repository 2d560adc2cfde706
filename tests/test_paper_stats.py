"""The statistics behind docs/adaptive.md: summaries against hand computation, the seed runs'
supervisor record against the scenario's known event, and the cascades' PID tuning."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest


def _runs() -> pd.DataFrame:
    rows = []
    iae = {"DMC": [1.0, 2.0, 3.0, 4.0], "ADMC": [0.5, 1.0, 3.0, 2.0]}
    for name, values in iae.items():
        for seed, v in enumerate(values):
            rows.append(
                {
                    "noise": 0.0,
                    "case": "disturbance",
                    "controller": name,
                    "seed": seed,
                    "iae": v,
                    "altitude_std": 0.1 * v,
                    "thrust_tv": 10.0 * v,
                    "switches": seed,
                    "false_switches": 1 if seed == 3 else 0,
                    "detection_delay": 0.1 * (seed + 1),
                    "return_time": math.nan,
                }
            )
    return pd.DataFrame(rows)


def test_summary_matches_hand_computation() -> None:
    from admc.apps.paper import summarize_statistics

    out = summarize_statistics(_runs()).set_index("controller")
    a = out.loc["ADMC"]
    assert a.iae_median == pytest.approx(1.5)  # median of 0.5, 1, 2, 3
    assert a.iae_p10 == pytest.approx(np.quantile([0.5, 1.0, 3.0, 2.0], 0.1))
    # paired per seed: 0.5/1, 1/2, 3/3, 2/4 -> median 0.5, worst 1.0
    assert a.ratio_to_dmc_median == pytest.approx(0.5)
    assert a.ratio_to_dmc_worst == pytest.approx(1.0)
    assert a.worst_vs_dmc_worst == pytest.approx(3.0 / 4.0)
    assert a.iae_max_over_min == pytest.approx(6.0)
    assert a.switches_max == 3 and a.false_switches_total == 1
    assert a.detection_delay_max == pytest.approx(0.4)
    assert out.loc["DMC"].ratio_to_dmc_median == pytest.approx(1.0)


def test_deterministic_baseline_is_broadcast_to_every_seed() -> None:
    """A DMC run once (nothing random in it) is the baseline of every ADMC seed."""
    from admc.apps.paper import summarize_statistics

    runs = _runs()
    runs = runs[~((runs.controller == "DMC") & (runs.seed > 0))]
    a = summarize_statistics(runs).set_index("controller").loc["ADMC"]
    assert a.ratio_to_dmc_median == pytest.approx(np.median([0.5, 1.0, 3.0, 2.0]))


def test_seed_run_records_the_supervisor_against_the_known_force() -> None:
    """The 1 N step force of the `disturbance` case acts from 2 s to 10 s (its definition):
    the force-variant ADMC run's delays are measured from those instants, and it makes no false
    switch."""
    from admc.apps.paper import _stat_run
    from admc.sim.scenarios import SCENARIOS

    sc = SCENARIOS["disturbance"]
    row = _stat_run(("disturbance", "ADMC-force", 0, 0.025, 0.0))
    assert row["switches"] == 2 and row["false_switches"] == 0
    assert 0.0 < row["detection_delay"] <= 0.5
    assert 0.0 < row["return_time"] <= 1.5
    assert sc.t_dist == 2.0 and sc.dist_duration == 8.0
    quiet = _stat_run(("hover", "ADMC-force", 3, 0.025, 0.0))
    assert quiet["switches"] == 0 and math.isnan(quiet["detection_delay"])


def test_pid_tuning_reaches_the_loop_model() -> None:
    """dmc_loop(pid_tuning=...) builds its PID with those gains and its model from that PID:
    the model's poles are those of python-control's closed loop of the same gains."""
    import control

    from admc.models.pid import altitude_closed_loop, tune_altitude_pid
    from admc.models.quadrotor import QuadrotorParams
    from admc.sim.loops import dmc_loop

    ctl = dmc_loop(pid_tuning={"n_filter": 10.0})
    gains = tune_altitude_pid(None, 0.025, n_filter=10.0)
    assert ctl.inner.gains == gains
    ref = np.sort_complex(control.poles(altitude_closed_loop(gains, QuadrotorParams())))
    n = 400
    assert ctl.outer.step_response_.size <= n
    _, y = control.step_response(
        altitude_closed_loop(gains, QuadrotorParams()), T=np.arange(n + 1) * 0.025
    )
    s = ctl.outer.step_response_  # truncated where the model has settled
    ref_s = np.asarray(y, dtype=np.float64).ravel()[1 : s.size + 1]
    np.testing.assert_allclose(s, ref_s, rtol=0, atol=1e-9)
    assert ref.size == 4
