"""``admc export`` / admc.sim.export.export and the C example program (examples/).

The example, built with the system compiler from the exported folder, flies the exported
controller against the exported CasADi plant in C only; its trace is checked against
``admc.simulate`` of the Python controller on the same scenario (the independent reference).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from admc.apps.cli import main
from admc.codegen.build import compiler
from admc.codegen.exceptions import ExportError
from admc.models.quadrotor import Quadrotor
from admc.sim.export import export
from admc.sim.loops import admc_loop, dmc_loop
from admc.sim.scenarios import SCENARIOS
from admc.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "codegen_closed_loop.c"


def _build_example(folder: Path, out: Path, cc: str) -> None:
    sources = [str(p) for p in sorted(folder.glob("admc_*.c"))]
    sources += [str(folder / "quadrotor_plant.c")]
    sources += [str(p) for p in sorted((folder / "daqp" / "src").glob("*.c"))]
    # -O1: a faster build for the test (no optimisation level reassociates floating point)
    cmd = [cc, "-std=c99", "-O1", "-ffp-contract=off", "-D_POSIX_C_SOURCE=199309L"]
    cmd += [f"-I{folder}", f"-I{folder / 'daqp' / 'include'}", "-include", "admc_arena.h"]
    cmd += [str(EXAMPLE), *sources, "-lm", "-o", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)


@pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")
def test_the_c_example_flies_the_python_trace(tmp_path: Path) -> None:
    folder = tmp_path / "controller"
    result = export(dmc_loop(sigma_y=0.02), folder, plant=True)
    names = {p.name for p in result.files}
    assert {"admc_sizes.h", "admc_data.c", "admc_controller.h", "Makefile", "README.md"} <= names
    assert {"quadrotor_plant.c", "quadrotor_params.h", "LICENSE"} <= names
    exe = tmp_path / "closed_loop"
    _build_example(folder, exe, compiler() or "cc")
    run = subprocess.run([str(exe), "600"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    trace = np.loadtxt(run.stdout.splitlines()[1:], delimiter=",")
    ref = simulate(Quadrotor(), dmc_loop(sigma_y=0.02), SCENARIOS["step"], seed=1)
    assert SCENARIOS["step"].noise_std == 0.0 and trace.shape == (len(ref), 6)
    for j, column in ((2, "altitude"), (3, "command"), (4, "thrust_cmd"), (5, "thrust")):
        np.testing.assert_allclose(trace[:, j], getattr(ref, column), rtol=0, atol=1e-9)
    assert ref.altitude[-1] == pytest.approx(2.0, abs=0.01)  # it did fly the step
    assert "controller step: median" in run.stderr and "sizeof(admc_cascade)" in run.stderr


@pytest.mark.skipif(
    compiler() is None or shutil.which("nm") is None, reason="no C compiler or no nm here"
)
def test_the_compiled_controller_needs_no_heap_and_nothing_beyond_libm() -> None:
    """The undefined symbols of the built library (DAQP included): the C library's memory
    functions and libm only, no malloc/calloc/free, no stdio; and ``clock_gettime``, the clock
    of ``admc_run`` (simulate's whole run in C, admc_run.c: in this library, not exported)."""
    from admc.codegen.build import library
    from admc.dmc.c_engine import dmc_data

    path = library(dmc_data(dmc_loop().outer).sizes)
    assert path is not None
    cmd = ["nm", "-D", "--undefined-only", str(path)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    names = {line.split()[-1].split("@")[0] for line in out.stdout.splitlines() if line.strip()}
    names = {n for n in names if not n.startswith("_")}  # the loader's weak hooks
    allowed = {"memcpy", "memmove", "memset", "pow", "sqrt", "fmax", "fmin", "fabs", "exp", "log"}
    assert names and names <= allowed | {"clock_gettime"}, names - allowed


@pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")
def test_the_c_example_flies_the_python_admc_trace(tmp_path: Path) -> None:
    """The default ADMC exported, adaptation included: on the noise-free step the measured
    noise re-designs the filter down the ladder (in C, in the exported library) as the
    Python ADMC does; the traces agree to the DMC's rounding."""
    folder = tmp_path / "controller"
    result = export(admc_loop(sigma_y=0.02), folder, plant=True)
    assert "#define ADMC_HAS_ADAPT 1" in (folder / "admc_controller.h").read_text()
    assert "admc_cascade_adapt_configure" in (folder / "admc_data.c").read_text()
    assert {p.name for p in result.files} >= {"admc_adapt.c", "admc_adapt.h"}
    exe = tmp_path / "closed_loop"
    _build_example(folder, exe, compiler() or "cc")
    run = subprocess.run([str(exe), "600"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    trace = np.loadtxt(run.stdout.splitlines()[1:], delimiter=",")
    loop = admc_loop(sigma_y=0.02)
    ref = simulate(Quadrotor(), loop, SCENARIOS["step"], seed=1)
    assert loop.adaptation.n_redesign > 0  # the C library had a filter to design
    for j, column in ((2, "altitude"), (3, "command"), (4, "thrust_cmd"), (5, "thrust")):
        np.testing.assert_allclose(trace[:, j], getattr(ref, column), rtol=0, atol=1e-9)
    assert ref.altitude[-1] == pytest.approx(2.0, abs=0.01)


def test_what_cannot_be_exported_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    with pytest.raises(ExportError, match=r"^outer: ForceAdaptiveDMC"):
        export(admc_loop(variant="force"), folder)
    with pytest.raises(ExportError, match=r"^solver: "):
        export(dmc_loop(solver="osqp"), folder)
    assert not folder.exists()
    folder.mkdir()
    (folder / "mine.txt").write_text("keep")
    with pytest.raises(ExportError, match=r"^folder: .* not empty"):
        export(dmc_loop(), folder)
    assert [p.name for p in folder.iterdir()] == ["mine.txt"]


def test_the_cli_exports_and_refuses_in_one_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "pid"
    assert main(["export", str(out), "--controller", "pid"]) == 0
    assert (out / "admc_data.c").exists() and not (out / "quadrotor_plant.c").exists()
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert main(["export", str(bad), "--solver", "osqp"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("admc export: solver: ")
    assert not bad.exists()
    assert main(["export", str(out)]) == 2  # not empty
    assert "not empty" in capsys.readouterr().err
    assert main(["export", str(bad), "--controller", "pid", "--p", "5"]) == 2
    assert not bad.exists()
    capsys.readouterr()
    adaptive = tmp_path / "admc"
    assert main(["export", str(adaptive), "--controller", "admc", "--sigma-y", "0.01"]) == 0
    text = (adaptive / "admc_data.c").read_text()
    assert "admc_cascade_adapt_configure" in text and "adapt_values" in text
