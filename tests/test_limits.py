"""Declared size limits (issue 18; docs/api.md, "Size limits").

Each size that sets the work of a call has a limit: at the limit the call is accepted (where
that is cheap to show), one beyond it is a ``ProblemError`` naming the field and the limit,
raised before anything is sized by the value. "Before anything is sized" is checked by memory,
not by time (tracemalloc's peak during the refused call: a 10**6-sample model would take
8 MB, the refusal takes a few kB); no verdict here depends on the machine's speed.
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc import Constraints, DMCProblem, OutputConstraint, ProblemError
from admc._validate import MAX_CONTROL_HORIZON, MAX_HORIZON, MAX_MODEL_LENGTH
from admc.models import linear
from admc.models.arx import MAX_UNROLLED, ARXModel, max_unrolled_samples, step_response_function
from admc.models.pid import altitude_pid
from admc.sim.loops import admc_loop, dmc_loop

GAINS = altitude_pid(None, 0.025).gains
#: A refused call allocates less than this (a model at the limits would take megabytes).
SMALL = 1_000_000


def refused(call: Callable[[], Any], field: str, limit: int) -> str:
    """``call()`` raises a ProblemError whose message starts with ``field`` and states
    ``limit``, allocating less than :data:`SMALL` bytes on the way (measured on a second
    call: the first may import modules and fill caches)."""
    with pytest.raises(ProblemError):
        call()
    tracemalloc.start()
    try:
        with pytest.raises(ProblemError) as info:
            call()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert message.startswith(f"{field}:"), message
    assert str(limit) in message, message
    assert peak < SMALL, f"{peak} bytes allocated before refusing: {message}"
    return message


def first_order(n: int) -> np.ndarray:
    """s(k) of y(k) = 0.5 y(k-1) + u(k-1) by its closed form, 2 (1 - 0.5^k), k = 1..n."""
    k = np.arange(1, n + 1)
    return 2.0 * (1.0 - 0.5**k)


# ------------------------------------------------------------------- the limits' values


def test_the_limits_are_the_documented_numbers() -> None:
    # docs/api.md states these; a change must change the docs too
    assert (MAX_HORIZON, MAX_CONTROL_HORIZON, MAX_MODEL_LENGTH) == (10_000, 200, 100_000)
    assert admc.dmc.problem.MAX_HORIZON == MAX_HORIZON
    assert linear.MAX_FORCE_SAMPLES == 10_000 and linear.MAX_LINEARISED_SAMPLES == 400
    assert linear.MAX_FAST_SAMPLES == 1000
    assert MAX_UNROLLED == 30_000
    assert max_unrolled_samples(2, 1) == 10_000 and max_unrolled_samples(4, 4) == 3_750


# ------------------------------------------------------------------- p and c


def test_p_at_the_limit_is_accepted_and_beyond_refused() -> None:
    s = first_order(MAX_HORIZON + 1)
    problem = DMCProblem(s, MAX_HORIZON, 1, 0.1, 0.0, np.zeros(MAX_HORIZON), 1.0, 0.0)
    assert problem.p == MAX_HORIZON
    refused(
        lambda: DMCProblem(s, MAX_HORIZON + 1, 1, 0.1, 0.0, np.zeros(3), 1.0, 0.0),
        "p",
        MAX_HORIZON,
    )


def test_c_at_the_limit_is_accepted_and_beyond_refused() -> None:
    c = MAX_CONTROL_HORIZON
    s = first_order(c)
    problem = DMCProblem(s, c, c, 0.1, 0.0, np.zeros(c), 1.0, 0.0)
    assert problem.G.shape == (c, c)
    refused(lambda: DMCProblem(s, c + 1, c + 1, 0.1, 0.0, np.zeros(3), 1.0, 0.0), "c", c)
    refused(lambda: admc.DMC(s, c + 1, c + 1, 0.1), "c", c)


@pytest.mark.parametrize("p", [MAX_HORIZON + 1, 10**6 + 1, 2**63, 10**400])
def test_huge_p_refused_before_any_work(p: int) -> None:
    s = first_order(10)
    refused(lambda: admc.DMC(s, p, 1, 0.1), "p", MAX_HORIZON)
    refused(lambda: dmc_loop(p=p), "p", MAX_HORIZON)
    for variant in ("physical", "force", "rls", "paper"):
        refused(lambda v=variant: admc_loop(variant=v, p=p), "p", MAX_HORIZON)


@settings(max_examples=25)
@given(st.integers(min_value=MAX_HORIZON + 1, max_value=2**80))
def test_any_p_beyond_the_limit_is_refused(p: int) -> None:
    with pytest.raises(ProblemError, match=rf"^p: .*<= {MAX_HORIZON}"):
        dmc_loop(p=p)


@settings(max_examples=25)
@given(st.integers(min_value=MAX_CONTROL_HORIZON + 1, max_value=2**80))
def test_any_c_beyond_the_limit_is_refused(c: int) -> None:
    with pytest.raises(ProblemError, match=rf"^c: .*<= {MAX_CONTROL_HORIZON}"):
        admc_loop(c=c, p=MAX_HORIZON)


def test_numpy_integers_count_as_integers() -> None:
    # docs/api.md: numpy integers are integers; the limit applies to them as to int
    ctl = dmc_loop(p=np.int64(12), c=np.int32(3), n_model=np.int16(300))
    assert (ctl.outer.p, ctl.outer.c) == (12, 3)
    refused(lambda: dmc_loop(p=np.int64(MAX_HORIZON + 1)), "p", MAX_HORIZON)
    sd, sdz = linear.force_responses(GAINS, n=np.int64(400))
    ref_d, ref_dz = linear.force_responses(GAINS, n=400)
    np.testing.assert_array_equal(sd, ref_d)
    np.testing.assert_array_equal(sdz, ref_dz)


# ------------------------------------------------------------------- model length


def test_step_response_at_the_limit_matches_its_closed_form() -> None:
    model = ARXModel((-0.5,), (1.0,), 0.025)
    s = model.step_response(MAX_MODEL_LENGTH)
    np.testing.assert_allclose(s, first_order(MAX_MODEL_LENGTH), rtol=1e-13, atol=0)
    refused(lambda: model.step_response(MAX_MODEL_LENGTH + 1), "n", MAX_MODEL_LENGTH)


def test_a_model_longer_than_the_limit_is_refused_before_conversion() -> None:
    too_long = [1.0] * (MAX_MODEL_LENGTH + 1)  # made before the call: not counted
    refused(lambda: admc.DMC(too_long, 5, 2, 0.1), "step_response", MAX_MODEL_LENGTH)
    refused(
        lambda: DMCProblem(too_long, 5, 2, 0.1, 0.0, np.zeros(5), 1.0, 0.0),
        "step_response",
        MAX_MODEL_LENGTH,
    )
    refused(lambda: OutputConstraint(too_long), "step_response", MAX_MODEL_LENGTH)
    s = first_order(50)
    refused(
        lambda: admc.DMC(s, 5, 2, 0.1, disturbance_response=too_long),
        "disturbance_response",
        MAX_MODEL_LENGTH,
    )


def test_n_model_at_and_beyond_the_limit() -> None:
    ctl = dmc_loop(n_model=MAX_MODEL_LENGTH, thrust_limits=False)
    assert ctl.outer._s_ext.size >= MAX_MODEL_LENGTH
    refused(lambda: dmc_loop(n_model=MAX_MODEL_LENGTH + 1), "n_model", MAX_MODEL_LENGTH)
    refused(lambda: dmc_loop(n_model=2**63), "n_model", MAX_MODEL_LENGTH)
    refused(lambda: admc_loop(n_model=MAX_MODEL_LENGTH + 1), "n_model", MAX_MODEL_LENGTH)
    refused(lambda: admc_loop(variant="force", n_model=10_001), "n_model", 10_000)
    # the RLS variants unroll the model symbolically: bounded by its order
    refused(lambda: admc_loop(variant="rls", n_model=10_001), "n_model", 10_000)
    refused(lambda: admc_loop(variant="rls", model="loop", n_model=3_751), "n_model", 3_750)


def test_step_response_function_bounded_by_its_unrolled_operations() -> None:
    refused(lambda: step_response_function(4, 4, 3_751), "n", 3_750)
    refused(lambda: step_response_function(1000, 1000, 16), "n", 15)
    f = step_response_function(0, 1, 5)  # FIR: b1 from the first sample on
    np.testing.assert_array_equal(f([2.0]).full().ravel(), [2.0] * 5)


def test_output_constraint_horizon_limit() -> None:
    assert OutputConstraint([1.0], horizon=MAX_HORIZON).horizon == MAX_HORIZON
    refused(lambda: OutputConstraint([1.0], horizon=MAX_HORIZON + 1), "horizon", MAX_HORIZON)
    refused(lambda: OutputConstraint([1.0], horizon=10**9), "horizon", MAX_HORIZON)


def test_force_responses_limit() -> None:
    refused(lambda: linear.force_responses(GAINS, n=10**6), "n", linear.MAX_FORCE_SAMPLES)
    sd, sdz = linear.force_responses(GAINS, n=2)
    assert sd.size == 2 and sdz.size == 2 and sdz[0] == 0.0


def test_reference_trajectory_length_limit() -> None:
    refused(
        lambda: admc.reference_trajectory(0.0, [1.0] * (MAX_HORIZON + 1), 0.5),
        "setpoint",
        MAX_HORIZON,
    )


def test_cascade_margins_refuses_a_model_it_cannot_linearise_in_time() -> None:
    ctl = dmc_loop(n_model=linear.MAX_LINEARISED_SAMPLES + 1, thrust_limits=False)
    refused(
        lambda: linear.cascade_margins(ctl, method="interconnect"),
        "cascade",
        linear.MAX_LINEARISED_SAMPLES,
    )
    longer = dmc_loop(n_model=linear.MAX_FAST_SAMPLES + 1, thrust_limits=False)
    refused(lambda: linear.cascade_margins(longer), "cascade", linear.MAX_FAST_SAMPLES)
    default = dmc_loop()
    refused(lambda: linear.cascade_margins(default, n_freq=10**9), "n_freq", 100_000)


def test_unbounded_constraints_are_not_a_size() -> None:
    # the loop builders' limits leave the paper's own sizes alone (p = c = 5)
    ctl = dmc_loop(p=5, c=5, constraints=Constraints())
    assert (ctl.outer.p, ctl.outer.c) == (5, 5)


def test_the_number_of_seeds_is_bounded() -> None:
    from admc._validate import MAX_SEEDS
    from admc.apps.bench.cases import plan
    from admc.apps.paper.seeds import seed_statistics

    refused(lambda: plan(MAX_SEEDS + 1), "seeds", MAX_SEEDS)
    refused(lambda: seed_statistics(seeds=10**9), "seeds", MAX_SEEDS)
    # a numpy integer is a count like an int: the same plan, row for row
    assert plan(np.int64(2)) == plan(2)


def test_a_long_p_leaves_room_for_the_variants_model() -> None:
    # without n_model the variants take p + 1 samples: p must leave room within their limit
    refused(lambda: admc_loop(variant="force", p=MAX_HORIZON), "p", linear.MAX_FORCE_SAMPLES)
    refused(lambda: admc_loop(variant="rls", model="loop", p=3_750), "p", 3_750)


def test_adaptive_dmc_built_directly_names_p_or_n_model() -> None:
    # the paper's ARX(2,1) unrolls n (na + nb) = 3 n operations: at most MAX_UNROLLED // 3
    from admc.adaptive import AdaptiveDMC

    longest = MAX_UNROLLED // 3
    assert max_unrolled_samples(2, 1) == longest
    refused(lambda: AdaptiveDMC(p=longest), "p", longest)
    refused(lambda: AdaptiveDMC(p=20, n_model=longest + 1), "n_model", longest)
