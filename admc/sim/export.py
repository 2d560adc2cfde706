"""``admc export`` / :func:`export`: a configured cascade as a self-contained C99 library.

Reads the controller into the C data (:func:`admc.sim.c_cascade.cascade_parts`: the DMC with
its prepared model, the PID, the Kalman filter; :func:`admc.sim.c_cascade.adapt_data`: the
default ADMC's adaptation, which designs its refreshed filters in C), checks everything (a
part with no C path, sizes above the limits, a folder that is not empty) and only then writes
the folder (:func:`admc.codegen.export.write_library`), with the quadrotor's step generated
by CasADi beside it when ``plant`` is given. docs/codegen.md.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._validate import boolean
from ..codegen.exceptions import ExportError
from ..codegen.export import build_command, write_library
from ..models.quadrotor import QuadrotorParams
from .c_cascade import _sizes, adapt_data, cascade_parts
from .cascade import Cascade


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote: the folder, its files and the one-line build command."""

    folder: Path
    files: tuple[Path, ...]
    build_command: str


def plant_source(params: QuadrotorParams | None = None) -> tuple[str, str, dict[str, float]]:
    """The quadrotor's RK4 step as CasADi C (``quadrotor_plant.c``, ``quadrotor_plant.h``) and the
    numbers a closed-loop program needs (mass, gravity, maximum thrust)."""
    import casadi as ca

    from ..models.quadrotor.plant import plant_step_function

    p = params or QuadrotorParams()
    f = plant_step_function(p)
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("quadrotor_plant.c", {"with_header": True})
        gen.add(f)
        gen.generate(tmp + "/")
        src = (Path(tmp) / "quadrotor_plant.c").read_text()
        header = (Path(tmp) / "quadrotor_plant.h").read_text()
    numbers = {"mass": p.mass, "gravity": p.gravity, "max_thrust": p.max_thrust}
    return src, header, numbers


def export(
    controller: Any,
    folder: str | Path,
    *,
    plant: QuadrotorParams | bool = False,
    overwrite: bool = False,
) -> ExportResult:
    """Write ``controller`` (a :class:`admc.sim.cascade.Cascade` of a DAQP DMC, the PID and
    the Kalman filter, as :func:`admc.dmc_loop` builds, with the default ADMC's adaptation,
    as :func:`admc.admc_loop` builds; or a PID) as a C99 library folder.

    Parameters
    ----------
    controller
        The configured controller; its configuration and prepared model are exported, its
        state starts reset.
    folder
        Created if missing; it must be empty unless ``overwrite``.
    plant
        ``True`` or :class:`admc.QuadrotorParams`: also write the plant's step (CasADi C).
    overwrite
        Write into a folder that is not empty (files of the same names are replaced).

    Raises
    ------
    ExportError
        A part with no C path (``solver``, another ``adaptation``, …) or sizes above the limits,
        named, before anything is written.
    ProblemError
        ``folder`` is a file, or not empty without ``overwrite``.
    """
    overwrite = boolean("overwrite", overwrite)
    adapt = None
    if isinstance(controller, Cascade) and controller.adaptation is not None:
        adapt = adapt_data(controller.adaptation, controller.estimator, controller.inner)
    dmc, pid, kalman, filter_pid, _name = cascade_parts(controller, adaptation=adapt is not None)
    params = plant if isinstance(plant, QuadrotorParams) else QuadrotorParams()
    if not isinstance(plant, QuadrotorParams):
        plant = boolean("plant", plant)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise ExportError(f"folder: {str(out)!r} is a file")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ExportError(f"folder: {str(out)!r} is not empty (overwrite=True, or --overwrite)")
    plant_c = plant_source(params) if plant is not False else None
    dt = pid.gains[3]
    files = write_library(out, dmc, pid, kalman, filter_pid, float(dt), _sizes(dmc), plant_c, adapt)
    return ExportResult(out, tuple(files), build_command())
