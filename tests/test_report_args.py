"""``write_report``'s own argument checks: each bad argument is a ProblemError (an InputTypeError,
also a TypeError, for a wrong type) naming it, raised before any work — the output folder is
not even created."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from admc import ProblemError
from admc.apps.report import write_report
from admc.exceptions import InputTypeError


@pytest.mark.parametrize(
    ("kwargs", "name", "kind"),
    [
        ({"studies": "x.csv"}, "studies", InputTypeError),  # would iterate its characters
        ({"studies": Path("x.csv")}, "studies", InputTypeError),
        ({"studies": [3]}, "studies", InputTypeError),
        ({"bench_steps": 0}, "bench_steps", ProblemError),
        ({"bench_steps": "5"}, "bench_steps", InputTypeError),
        ({"bench_steps": 5.0}, "bench_steps", InputTypeError),
        ({"bench_steps": True}, "bench_steps", InputTypeError),
        ({"stat_cases": ["nope"]}, "stat_cases", ProblemError),  # was a KeyError in a worker
        ({"stat_cases": "step"}, "stat_cases", InputTypeError),
        ({"stat_cases": []}, "stat_cases", ProblemError),
        ({"t_end_fine": math.nan}, "t_end_fine", ProblemError),
        ({"t_end_fine": -1.0}, "t_end_fine", ProblemError),
        ({"t_end_fine": "6"}, "t_end_fine", InputTypeError),
        ({"workers": 0}, "workers", ProblemError),
        ({"workers": 1.5}, "workers", InputTypeError),
        ({"seeds": 0}, "seeds", ProblemError),
        ({"trace_seed": -1}, "trace_seed", ProblemError),
        ({"progress": "print"}, "progress", InputTypeError),
        ({"bench_horizons": ((5, 10),)}, "bench_horizons", ProblemError),
        ({"bench_horizons": (5, 5)}, "bench_horizons", InputTypeError),
        ({"bench_horizons": ()}, "bench_horizons", ProblemError),
        ({"heatmap_p": (0, 5)}, "heatmap_p", ProblemError),
        ({"heatmap_r": (0.1, math.inf)}, "heatmap_r", ProblemError),
        ({"heatmap_r": ()}, "heatmap_r", ProblemError),
        ({"margins_n_freq": 1}, "margins_n_freq", ProblemError),
        ({"margins": "no"}, "margins", InputTypeError),
    ],
)
def test_a_bad_argument_names_itself_before_any_work(
    tmp_path: Path, kwargs: dict[str, Any], name: str, kind: type[Exception]
) -> None:
    out = tmp_path / "report"
    with pytest.raises(kind, match=f"^{name}"):
        write_report(out, **kwargs)
    assert not out.exists()  # nothing was done


@pytest.mark.parametrize("out", [123, None, b"bytes", ""])
def test_a_bad_out_names_out(out: Any) -> None:
    with pytest.raises(ProblemError, match=r"^out"):
        write_report(out)


def test_type_errors_are_also_type_errors(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        write_report(tmp_path / "r", bench_steps="5")
    with pytest.raises(ValueError):
        write_report(tmp_path / "r", workers=0)
