"""Studies: a TOML declaration, a runner that writes rows as they finish and resumes.

A study file (``studies/*.toml``) names the controller, the scenarios, fixed settings and a grid:

.. code-block:: toml

    name = "dmc_tuning"
    controller = "dmc"            # "pid", "dmc" or "admc" (admc.loops factories)
    scenarios = ["step", "disturbance"]
    seed = 1
    [fixed]
    solver = "daqp"
    [grid]
    p = [5, 20, 60]
    r = [0.01, 1.0]
    climb_rate = [2.0, 0.5]       # m/s, converted to the command's move limit
    # margins = true              # add the cascade's gain/phase margins to every row

With ``margins = true`` each DMC/ADMC row also gets the stability margins of its controller on
the linear loop (:func:`admc.linear.cascade_margins`): ``outer_gm_db``, ``outer_pm_deg``,
``sensor_pm_deg``, ``spectral_radius`` — so a tuning is judged on robustness, not only on IAE.

Every grid point × scenario is one closed-loop run (:func:`admc.simulate`) whose metrics become
one row. Rows are appended to the CSV as runs finish (``concurrent.futures`` processes, one per
core by default), so an interrupted study loses at most the runs in flight, and a second call
skips the rows already written. Given a Dask scheduler's address, the runs go to that
cluster instead.
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .exceptions import ProblemError
from .interrupt import deferred_sigint, ignore_sigint

CONTROLLERS = ("pid", "dmc", "admc")


@dataclass(frozen=True)
class Study:
    """A parsed, validated study declaration."""

    name: str
    controller: str
    scenarios: tuple[str, ...]
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)
    seed: int = 1
    dt: float = 0.025
    margins: bool = False

    def __post_init__(self) -> None:
        from .scenarios import SCENARIOS

        if self.controller not in CONTROLLERS:
            raise ProblemError(f"controller: must be one of {CONTROLLERS}, got {self.controller!r}")
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if not self.scenarios or unknown:
            raise ProblemError(f"scenarios: unknown {unknown} (known: {sorted(SCENARIOS)})")
        for key, values in self.grid.items():
            if not isinstance(values, tuple) or not values:
                raise ProblemError(f"grid.{key}: needs a non-empty list of values")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ProblemError(f"dt: must be finite and > 0, got {self.dt!r}")

    def points(self) -> Iterator[dict[str, Any]]:
        """Every grid point × scenario, as the keyword arguments of one run."""
        keys = sorted(self.grid)
        for values in itertools.product(*(self.grid[k] for k in keys)):
            for scenario in self.scenarios:
                yield {"scenario": scenario, **dict(zip(keys, values, strict=True))}


def load_study(path: str | Path) -> Study:
    """Read and validate a study TOML file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ProblemError(f"study: cannot read {path}: {err}") from err
    try:
        return Study(
            name=str(data.get("name", path.stem)),
            controller=str(data["controller"]),
            scenarios=tuple(data["scenarios"]),
            grid={
                k: tuple(v) if isinstance(v, list) else v for k, v in data.get("grid", {}).items()
            },
            fixed=dict(data.get("fixed", {})),
            seed=int(data.get("seed", 1)),
            dt=float(data.get("dt", 0.025)),
            margins=bool(data.get("margins", False)),
        )
    except KeyError as err:
        raise ProblemError(f"{err.args[0]}: missing in {path}") from err
    except ProblemError:
        raise
    except (TypeError, ValueError, AttributeError) as err:  # e.g. seed = "x", grid = 3
        raise ProblemError(f"study: malformed {path}: {err}") from err


def _key(point: dict[str, Any]) -> str:
    return "|".join(f"{k}={point[k]!r}" for k in sorted(point))


def run_point(study: Study, point: dict[str, Any]) -> dict[str, Any]:
    """One closed-loop run; returns plain data (picklable) for the row."""
    from .quadrotor import Quadrotor
    from .scenarios import SCENARIOS
    from .simulate import simulate

    ctl, settings = _controller(study, point)
    dt = study.dt
    scenario = SCENARIOS[point["scenario"]]
    tr = simulate(Quadrotor(), ctl, scenario, dt=dt, seed=study.seed)
    margins: dict[str, float] = {}
    if study.margins and study.controller != "pid":
        margins = _margins_of(ctl, repr(sorted((k, repr(v)) for k, v in settings.items())))
    t_dist = scenario.t_dist if scenario.disturbance else None
    metrics = tr.metrics(t_dist=t_dist)
    metrics.setdefault("recovery_time", math.nan)  # one schema for every scenario's rows
    metrics.setdefault("peak_deviation", math.nan)
    return {"key": _key(point), **point, **metrics, **margins}


_MARGINS_CACHE: dict[str, dict[str, float]] = {}


def _margins_of(ctl: Any, settings_key: str) -> dict[str, float]:
    """The cascade's margins (cached per settings in this process: every scenario of a grid
    point has the same controller)."""
    if settings_key not in _MARGINS_CACHE:
        from .linear import cascade_margins

        m = cascade_margins(ctl, n_freq=200)
        _MARGINS_CACHE[settings_key] = {
            "outer_gm_db": m.outer.gain_margin_db,
            "outer_pm_deg": m.outer.phase_margin,
            "sensor_pm_deg": m.sensor.phase_margin,
            "spectral_radius": m.spectral_radius,
        }
    return _MARGINS_CACHE[settings_key]


def check_settings(study: Study) -> None:
    """Build the controller of the first grid point: an unknown setting name in ``grid`` or
    ``fixed`` raises :class:`ProblemError` naming it, before any run starts."""
    import re

    point = next(study.points())
    try:
        _controller(study, point)
    except TypeError as err:
        found = re.search(r"unexpected keyword argument '(\w+)'", str(err))
        if found is None:
            raise ProblemError(f"study {study.name}: bad settings ({err})") from err
        key = found.group(1)
        where = f"grid.{key}" if key in study.grid else f"fixed.{key}"
        raise ProblemError(f"{where}: not a setting of the {study.controller} controller") from err


def _controller(study: Study, point: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    from .loops import admc_loop, dmc_loop, pid_loop
    from .problem import Constraints

    settings = {**study.fixed, **{k: v for k, v in point.items() if k != "scenario"}}
    dt = study.dt
    if study.controller == "pid":
        return pid_loop(dt, **settings), settings
    rate = settings.pop("climb_rate", None)
    if rate is not None:
        settings["constraints"] = Constraints(0.0, 20.0, -rate * dt, rate * dt)
    return (dmc_loop if study.controller == "dmc" else admc_loop)(dt=dt, **settings), settings


def run_study(
    study: Study,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Run every point not yet in ``out`` (CSV), appending rows as they finish.

    Parameters
    ----------
    workers
        Local processes (default: one per core); 1 runs in this process.
    scheduler
        Address of a Dask scheduler (``tcp://host:8786``): the runs go to that cluster instead
        (``pip install "admc[cluster]"``; the workers need admc installed too). Every run is
        submitted with ``pure=False`` so that identical-looking calls are never merged
        (PITFALLS: Dask's default ``pure=True`` would run one and return it for all).
    progress
        ``progress(done, total)`` after each row is written (runs of this call only).
    """
    import pandas as pd

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done: set[str] = set()
    if out.exists() and out.stat().st_size:
        done = set(pd.read_csv(out, usecols=["key"])["key"])
    todo = [pt for pt in study.points() if _key(pt) not in done]
    columns: list[str] | None = None
    if out.exists() and out.stat().st_size:
        columns = list(pd.read_csv(out, nrows=0).columns)

    n_done = 0

    def write(row: dict[str, Any]) -> None:
        nonlocal columns, n_done
        frame = pd.DataFrame([row])
        with deferred_sigint():  # a Ctrl-C waits for the whole line
            if columns is None:  # the first row fixes the schema; later rows follow it
                columns = list(frame.columns)
                frame.to_csv(out, mode="a", header=True, index=False)
            else:
                frame.reindex(columns=columns).to_csv(out, mode="a", header=False, index=False)
        n_done += 1
        if progress is not None:
            progress(n_done, len(todo))

    n = workers or os.cpu_count() or 1
    if scheduler is not None:
        try:
            from distributed import Client
            from distributed import as_completed as dask_completed
        except ImportError as err:
            raise ProblemError(
                'scheduler: needs dask.distributed (pip install "admc[cluster]")'
            ) from err
        with Client(scheduler) as client:
            dask_futures = [client.submit(run_point, study, pt, pure=False) for pt in todo]
            for fut in dask_completed(dask_futures):
                write(fut.result())
    elif n == 1 or len(todo) <= 1:
        for pt in todo:
            write(run_point(study, pt))
    else:
        pool = ProcessPoolExecutor(max_workers=n, initializer=ignore_sigint)
        try:
            futures = [pool.submit(run_point, study, pt) for pt in todo]
            for fut in as_completed(futures):
                write(fut.result())
        except BaseException:  # Ctrl-C or a failed run: drop the queue, keep the rows written
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    return pd.read_csv(out)
