"""Short soaks (the full ones: ``admc soak``, docs/reliability.md): the loop contract over
thousands of samples of noise, jumps, disturbances, plant changes and bad measurements."""

from __future__ import annotations

import numpy as np
import pytest

from admc import ProblemError
from admc.apps.soak import SoakReport, soak_adaptive, soak_closed_loop
from admc.codegen.build import compiler


def test_adaptive_soak_keeps_the_contract() -> None:
    """10k samples: nothing raises, every input finite and in the box, P symmetric positive
    definite (numpy's eigvalsh) and under its trace bound, switches at least a dwell apart,
    memory flat once the history ring (500 rows here) is full."""
    report = soak_adaptive(10_000, seed=3, history_length=500)
    assert report.exceptions == 0, report.first_exception
    assert report.non_finite_inputs == 0 and report.outside_box == 0
    assert report.outside_envelope == 0
    assert report.min_eig_P > 0 and report.max_asym_P == 0.0
    assert report.max_trace_P <= report.trace_max
    assert report.min_switch_interval >= report.dwell
    assert report.notes["history_held"] == 500
    assert report.memory_growth_mb < 20.0
    assert report.ok


def test_closed_loop_soak_keeps_the_contract() -> None:
    report = soak_closed_loop(3_000, seed=5, history_length=200)
    assert report.exceptions == 0, report.first_exception
    assert report.non_finite_inputs == 0 and report.outside_box == 0
    assert report.outside_envelope == 0  # altitude within [0, 4] m: above the ground
    assert report.notes["lowest_altitude"] >= 0.0
    assert report.min_switch_interval >= report.dwell
    assert np.isfinite(report.notes["highest_altitude"])
    assert report.ok


def test_the_ground_is_in_the_closed_loop_contract() -> None:
    """The envelope starts at the ground (h >= 0 m); a soak that hovers at 0 m with 1 cm of
    noise must cross it (half of the noisy hover is below its set-point) and break it."""
    from admc.apps.soak import ENVELOPE

    assert ENVELOPE[0] == 0.0
    report = soak_closed_loop(1_000, seed=5, setpoints=(0.0, 0.0))
    assert report.notes["lowest_altitude"] < 0.0
    assert report.outside_envelope > 0 and not report.ok


@pytest.mark.parametrize("bad", [(2.0, 1.0), (-1.0, 2.0), (1.0, 9.0), (1.0,), [1.0, 2.0], "x"])
def test_soak_setpoints_are_validated(bad: object) -> None:
    with pytest.raises(ProblemError, match="setpoints"):
        soak_closed_loop(100, setpoints=bad)  # type: ignore[arg-type]


def test_a_broken_contract_is_reported() -> None:
    """The report's verdict can fail: a report with an exception or a short switch interval
    is not ok."""
    report = soak_adaptive(200, seed=0)
    assert report.ok
    report.exceptions = 1
    assert not report.ok
    report.exceptions, report.min_switch_interval = 0, report.dwell - 1
    assert not report.ok


@pytest.mark.parametrize("bad", [0, 5, -1, 1.5, True])
def test_soak_steps_are_validated(bad: object) -> None:
    with pytest.raises(ProblemError, match="steps"):
        soak_adaptive(bad)  # type: ignore[arg-type]


needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")


def _outputs(report: SoakReport) -> dict[str, object]:
    """What a soak reports, less its name, its wall time and its memory readings."""
    out = dict(vars(report))
    for key in ("loop", "seconds", "rss_after_warmup_mb", "rss_end_mb"):
        out.pop(key)
    return out


@needs_cc
@pytest.mark.parametrize("loop", ["adaptive", "closed"])
def test_a_soak_with_the_c_step_reports_what_the_python_step_does(loop: str) -> None:
    """``engine="c"``: the controllers' DMC step in generated C (within 1e-12 of the Python
    step, docs/codegen.md) gives the same counts, the same switches and the same extremes (to
    1e-9) over a short soak with every event kind; the verdict holds for both."""
    if loop == "adaptive":
        py, cc = (soak_adaptive(4_000, seed=3, engine=e) for e in ("python", "c"))
    else:
        py, cc = (soak_closed_loop(2_000, seed=5, engine=e) for e in ("python", "c"))
    assert cc.loop == py.loop + ", C step"
    a, b = _outputs(py), _outputs(cc)
    notes_a, notes_b = a.pop("notes"), b.pop("notes")
    assert notes_a.keys() == notes_b.keys()  # type: ignore[attr-defined]
    for key, value in [*a.items(), *notes_a.items()]:  # type: ignore[attr-defined]
        other = b[key] if key in b else notes_b[key]  # type: ignore[index]
        if isinstance(value, str):
            assert other == value, key
        else:
            assert other == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert py.ok and cc.ok


@pytest.mark.parametrize("bad", ["C", "cython", "", None, 1])
def test_soak_engine_is_validated(bad: object) -> None:
    with pytest.raises(ProblemError, match="engine"):
        soak_adaptive(100, engine=bad)  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match="engine"):
        soak_closed_loop(100, engine=bad)  # type: ignore[arg-type]


def test_soak_command_refuses_a_bad_engine(capsys: pytest.CaptureFixture[str]) -> None:
    from admc.apps.cli import main

    assert main(["soak", "--engine", "fortran", "--steps", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--engine" in err and "Traceback" not in err and len(err.splitlines()) == 1
