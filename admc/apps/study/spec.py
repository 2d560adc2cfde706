"""A study's declaration: the TOML file, its validation, its runs and their identity.

Everything here is checked before the first simulation: the file's shape (every key and type,
with admc's :class:`~admc.ProblemError` naming the field); the setting names (against the
signatures of the :mod:`admc.sim.loops` factories) and every grid point's controller (built once,
or rejected with the point, the value and the reason) are checked by :mod:`.settings`.
docs/studies.md has the format.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...exceptions import InputTypeError, ProblemError

CONTROLLERS = ("pid", "dmc", "admc")

#: TOML integers are 64-bit; Python's ``tomllib`` reads any size. Larger ones are rejected.
INT_LIMIT = 2**63 - 1
#: The most runs one study may declare (grid points × scenarios × replicates): at the 40 runs/s
#: of ``admc study bench`` on two cores, about 40 minutes; a larger sweep is several studies.
MAX_RUNS = 100_000
#: The largest study file read (bytes): a declaration, not data.
MAX_FILE_BYTES = 1_000_000
#: Hex digits of a study's definition hash (:attr:`Study.definition`).
DEFINITION_DIGITS = 12
#: Settings the study itself consumes (not passed to the controller factory).
STUDY_SETTINGS = {
    "dt": "sampling time of this run (s); overrides the study's dt",
    "t_end": "duration of this run (s); overrides the scenario's and the study's t_end",
    "climb_rate": "dmc/admc: the altitude command's rate limit (m/s), converted to constraints",
}
#: Top-level keys of a study file and what they mean (docs/studies.md).
TOP_KEYS = {
    "name": "the study's name; the default result file is results/<name>.csv",
    "description": "free text",
    "controller": "pid, dmc or admc (the admc.sim.loops factories)",
    "scenarios": "names of admc.SCENARIOS",
    "seed": "the study's seed: replicate i runs with SeedSequence(seed).spawn(replicates)[i]",
    "replicates": "runs per grid point and scenario, each with its own seed (default 1)",
    "dt": "sampling time (s, default 0.025)",
    "t_end": "duration of every run (s; default: each scenario's)",
    "time_limit": "wall-clock limit per run (s); a longer run becomes a 'timeout' row",
    "envelope": "|altitude| above this (m) ends a run as 'diverged' (default 1000)",
    "margins": "add the cascade's gain/phase margins to every dmc/admc row",
    "fixed": "a table of settings shared by every run",
    "grid": "a table of lists: every combination is one grid point",
}


def _where(path: str | Path | None) -> str:
    return f" in {path}" if path is not None else ""


def _check_value(where: str, value: Any) -> Any:
    """A setting's value: a TOML scalar (int within 64 bits, float, string, bool)."""
    if isinstance(value, bool | str):
        return value
    if isinstance(value, np.integer | np.floating) and not isinstance(value, np.bool_):
        value = value.item()  # numpy scalars from Python callers: plain int / float
    if isinstance(value, int):
        if abs(value) > INT_LIMIT:
            raise ProblemError(f"{where}: integer {_short(value)} is outside ±(2**63 - 1)")
        return value
    if isinstance(value, float):
        if math.isnan(value):
            raise ProblemError(f"{where}: nan is not a setting value")
        return value
    raise ProblemError(f"{where}: expected a number, string or boolean, got {type(value).__name__}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:18]}...{text[-8:]} ({len(text)} digits)"


def _flatten(where: str, table: Any, prefix: str = "") -> dict[str, Any]:
    """``{"supervisor": {"z_on": 3}}`` -> ``{"supervisor.z_on": 3}`` (a table's sub-tables)."""
    if not isinstance(table, Mapping):
        raise ProblemError(f"{where}: expected a table, got {type(table).__name__}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if not isinstance(key, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
            raise ProblemError(f"{where}: bad setting name {key!r}")
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(f"{where}.{key}", value, f"{name}."))
        else:
            out[name] = value
    return out


def _optional_real(where: str, value: Any) -> float | None:
    return None if value is None else _real(where, value)


def _real(where: str, value: Any, *, low: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ProblemError(f"{where}: expected a number, got {_short(value)}")
    try:
        out = float(value)
    except OverflowError:
        raise ProblemError(f"{where}: {_short(value)} is too large") from None
    if not (math.isfinite(out) and out > low):
        raise ProblemError(f"{where}: must be finite and > {low:g}, got {_short(value)}")
    return out


def _integer(where: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ProblemError(f"{where}: expected an integer, got {_short(value)}")
    if not low <= int(value) <= high:
        raise ProblemError(f"{where}: must be an integer in {low}..{high}, got {_short(value)}")
    return int(value)


@dataclass(frozen=True)
class Run:
    """One closed-loop run of a study: plain, picklable data (sent to the workers)."""

    key: str
    study: str
    definition: str
    controller: str
    scenario: str
    replicate: int
    seed: int
    run_seed: int
    dither_seed: int
    dt: float
    t_end: float | None
    settings: tuple[tuple[str, Any], ...]
    margins: bool
    time_limit: float | None
    envelope: float
    version: str

    def identity(self) -> dict[str, Any]:
        """The row's identity columns (everything the key hashes, spelled out)."""
        return {
            "key": self.key,
            "study": self.study,
            "definition": self.definition,
            "controller": self.controller,
            "scenario": self.scenario,
            "replicate": self.replicate,
            "seed": self.seed,
            "run_seed": self.run_seed,
            "dither_seed": self.dither_seed,
            "dt": self.dt,
            "t_end": self.t_end,
            "time_limit": self.time_limit,
            "envelope": self.envelope,
            "version": self.version,
            **{k: v for k, v in self.settings if k not in ("dt", "t_end")},
        }


@dataclass(frozen=True)
class Study:
    """A parsed, validated study declaration (docs/studies.md).

    Parameters
    ----------
    name
        Letters, digits, ``_ . -``; the default result file is ``results/<name>.csv``.
    controller
        ``"pid"``, ``"dmc"`` or ``"admc"`` (:func:`admc.sim.loops.pid_loop`, ``dmc_loop``,
        ``admc_loop``).
    scenarios
        Names of :data:`admc.SCENARIOS`, each run at every grid point.
    grid
        Setting name -> the values to sweep; every combination is one grid point. Dotted names
        (``supervisor.z_on``, a TOML sub-table) are fields of a mapping setting.
    fixed
        Settings shared by every run.
    seed
        The study's seed (0 .. 2**63 - 1); replicate ``i`` gets
        ``numpy.random.SeedSequence(seed).spawn(replicates)[i]``.
    dt
        Sampling time (s); a ``dt`` setting in ``grid`` or ``fixed`` overrides it.
    margins
        Add the cascade's margins to every dmc/admc row (:func:`admc.linear.cascade_margins`).
    replicates
        Runs per grid point and scenario.
    time_limit
        Wall-clock seconds per run; ``None`` for none.
    envelope
        A run whose altitude leaves ``|h| <= envelope`` (or is not finite) is ``diverged``.
    t_end
        Duration of every run (s); ``None``: each scenario's own.
    description
        Free text.
    """

    name: str
    controller: str
    scenarios: tuple[str, ...]
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)
    seed: int = 1
    dt: float = 0.025
    margins: bool = False
    replicates: int = 1
    time_limit: float | None = None
    envelope: float = 1000.0
    t_end: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        from ...sim.scenarios import SCENARIOS

        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,100}", self.name):
            raise ProblemError(f"name: letters, digits and _ . - only, got {_short(self.name)}")
        if self.controller not in CONTROLLERS:
            raise ProblemError(f"controller: must be one of {CONTROLLERS}, got {self.controller!r}")
        if isinstance(self.scenarios, str) or not isinstance(self.scenarios, tuple | list):
            raise ProblemError(f"scenarios: expected a list of names, got {_short(self.scenarios)}")
        unknown = [s for s in self.scenarios if not isinstance(s, str) or s not in SCENARIOS]
        if not self.scenarios or unknown:
            raise ProblemError(f"scenarios: unknown {unknown} (known: {sorted(SCENARIOS)})")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ProblemError(f"scenarios: listed twice in {list(self.scenarios)}")
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        if not isinstance(self.grid, Mapping):
            raise ProblemError(f"grid: expected a table, got {type(self.grid).__name__}")
        if not isinstance(self.fixed, Mapping):
            raise ProblemError(f"fixed: expected a table, got {type(self.fixed).__name__}")
        grid: dict[str, tuple[Any, ...]] = {}
        flat = _flatten("grid", self.grid)
        n_points = 1
        for key, values in flat.items():  # the size first: refused before any value is read
            if isinstance(values, str) or not isinstance(values, tuple | list) or not values:
                raise ProblemError(f"grid.{key}: needs a non-empty list of values")
            n_points *= len(values)
            if n_points > MAX_RUNS:
                raise ProblemError(
                    f"grid.{key}: the grid has more than {MAX_RUNS} points (at most {MAX_RUNS} "
                    "runs a study)"
                )
        for key, values in flat.items():
            checked = tuple(_check_value(f"grid.{key}", v) for v in values)
            seen: dict[Any, Any] = {}
            for v in checked:
                if _same(v) in seen:
                    same = seen[_same(v)]
                    raise ProblemError(
                        f"grid.{key}: {same!r} and {v!r} are the same value listed twice "
                        "(identical runs); give each value once"
                    )
                seen[_same(v)] = v
            grid[key] = checked
        fixed = {k: _check_value(f"fixed.{k}", v) for k, v in _flatten("fixed", self.fixed).items()}
        both = sorted(set(grid) & set(fixed))
        if both:
            raise ProblemError(f"grid.{both[0]}: also in fixed; give a setting in one place")
        from .schema import reserved_columns

        for key in [*grid, *fixed]:
            if key in reserved_columns(self) and key not in STUDY_SETTINGS:
                where = "grid" if key in grid else "fixed"
                raise ProblemError(f"{where}.{key}: a result column's name, not a setting")
            head = key.split(".")[0]
            clash = [k for k in [*grid, *fixed] if k == head and k != key]
            if clash:
                raise ProblemError(f"{key}: {head} is given both whole and by field")
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "seed", _integer("seed", self.seed, 0, INT_LIMIT))
        object.__setattr__(self, "dt", _real("dt", self.dt))
        if not isinstance(self.margins, bool):
            raise ProblemError(f"margins: expected true or false, got {_short(self.margins)}")
        object.__setattr__(self, "replicates", _integer("replicates", self.replicates, 1, 10_000))
        tl = _optional_real("time_limit", self.time_limit)
        object.__setattr__(self, "time_limit", tl)
        object.__setattr__(self, "envelope", _real("envelope", self.envelope))
        object.__setattr__(self, "t_end", _optional_real("t_end", self.t_end))
        if not isinstance(self.description, str):
            raise ProblemError("description: expected a string")
        n_runs = self.n_points * len(self.scenarios) * self.replicates
        if n_runs > MAX_RUNS:
            raise ProblemError(
                f"grid: {self.n_points} grid points x {len(self.scenarios)} scenarios x "
                f"{self.replicates} replicates = {n_runs} runs, at most {MAX_RUNS} a study"
            )

    @property
    def definition(self) -> str:
        """A short hash (:data:`DEFINITION_DIGITS` hex digits) of what sets every run's result
        apart from the point swept: the controller, ``fixed``, the grid's setting names, seed,
        ``dt``, ``t_end``, ``time_limit``, ``envelope``, ``margins`` and admc's version. Editing
        any of them starts a new generation; adding a grid value, a scenario or a replicate
        does not (the runs already done are still this study's)."""
        from ... import __version__

        ident = {
            "controller": self.controller,
            "fixed": self.fixed,
            "grid": sorted(self.grid),
            "seed": self.seed,
            "dt": self.dt,
            "t_end": self.t_end,
            "time_limit": self.time_limit,
            "envelope": self.envelope,
            "margins": self.margins,
            "version": __version__,
        }
        return run_key(ident)[:DEFINITION_DIGITS]

    @property
    def n_points(self) -> int:
        """Grid points (combinations of the grid's values)."""
        return math.prod(len(v) for v in self.grid.values())

    @property
    def n_runs(self) -> int:
        """Grid points × scenarios × replicates."""
        return self.n_points * len(self.scenarios) * self.replicates

    def grid_points(self) -> Iterator[dict[str, Any]]:
        """Every combination of the grid's values (sorted names)."""
        keys = sorted(self.grid)
        for values in itertools.product(*(self.grid[k] for k in keys)):
            yield dict(zip(keys, values, strict=True))

    def points(self) -> Iterator[dict[str, Any]]:
        """Every grid point × scenario, as ``{"scenario": ..., **grid values}``."""
        for point in self.grid_points():
            for scenario in self.scenarios:
                yield {"scenario": scenario, **point}

    def settings(self, point: Mapping[str, Any]) -> dict[str, Any]:
        """The settings of one grid point: ``fixed`` with the point's values over it."""
        return {**self.fixed, **{k: v for k, v in point.items() if k != "scenario"}}

    def runs(self) -> list[Run]:
        """Every run: grid point × scenario × replicate, each with its key and seeds."""
        from ... import __version__

        definition = self.definition
        children = np.random.SeedSequence(self.seed).spawn(self.replicates)
        words = [child.generate_state(2, dtype=np.uint64) for child in children]
        out = []
        for point in self.grid_points():
            settings = self.settings(point)
            dt = float(settings.get("dt", self.dt))
            t_end = settings.get("t_end", self.t_end)
            t_end = None if t_end is None else float(t_end)
            for scenario in self.scenarios:
                for i, word in enumerate(words):
                    ident = {
                        "study": self.name,
                        "definition": definition,
                        "controller": self.controller,
                        "settings": settings,
                        "scenario": scenario,
                        "seed": {"entropy": self.seed, "spawn_key": [i]},
                        "dt": dt,
                        "t_end": t_end,
                        "time_limit": self.time_limit,
                        "envelope": self.envelope,
                        "margins": self.margins,
                        "version": __version__,
                    }
                    out.append(
                        Run(
                            key=run_key(ident),
                            study=self.name,
                            definition=definition,
                            controller=self.controller,
                            scenario=scenario,
                            replicate=i,
                            seed=self.seed,
                            run_seed=int(word[0]),
                            dither_seed=int(word[1]),
                            dt=dt,
                            t_end=t_end,
                            settings=tuple(sorted(settings.items())),
                            margins=self.margins,
                            time_limit=self.time_limit,
                            envelope=self.envelope,
                            version=__version__,
                        )
                    )
        return out


def _same(value: Any) -> Any:
    """What makes two grid values give identical runs: numbers by value (``1`` and ``1.0``),
    booleans and strings as they are."""
    if isinstance(value, bool):
        return ("bool", value)
    if isinstance(value, int | float):
        return ("number", value)  # 1 == 1.0, and they hash alike
    return (type(value).__name__, value)


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def run_key(identity: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of a run's identity."""
    return hashlib.sha256(_canonical(identity).encode()).hexdigest()


def load_study(path: str | Path) -> Study:
    """Read and validate a study TOML file (its shape; :func:`.settings.check_settings` builds the
    controllers).

    Raises
    ------
    ProblemError
        The file cannot be read, is not UTF-8 or not TOML, or a key is missing, unknown or of
        the wrong type: the message names the key (and the file).
    """
    from .paths import check_file_path

    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes):
        raise InputTypeError(f"study: expected a file path, got {type(path).__name__}")
    path = check_file_path(path, "study", reading=True)
    try:
        size = path.stat().st_size
    except OSError as err:
        raise ProblemError(f"study: cannot read {path}: {err.strerror or err}") from err
    if size > MAX_FILE_BYTES:
        raise ProblemError(
            f"study: {path} is {size} bytes; a study file is at most {MAX_FILE_BYTES} bytes"
        )
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ProblemError(f"study: cannot read {path}: {err.strerror or err}") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise ProblemError(f"study: {path} line {line}: not UTF-8 text ({err.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ProblemError(f"study: {path} is not valid TOML: {err}") from None
    except (ValueError, RecursionError) as err:  # tomllib on pathological input
        raise ProblemError(f"study: {path} is not valid TOML: {err}") from None
    return study_from_dict(data, path)


def study_from_dict(data: Mapping[str, Any], path: str | Path | None = None) -> Study:
    """A :class:`Study` from the parsed TOML document ``data``."""
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ProblemError(f"{unknown[0]}: unknown key{_where(path)} (valid: {sorted(TOP_KEYS)})")
    for key in ("controller", "scenarios"):
        if key not in data:
            raise ProblemError(f"{key}: missing{_where(path)}")
    name = data.get("name", Path(path).stem if path is not None else "study")
    scenarios = data["scenarios"]
    if not isinstance(scenarios, list) or not all(isinstance(s, str) for s in scenarios):
        raise ProblemError(f"scenarios: expected a list of names{_where(path)}, got {scenarios!r}")
    for key in ("grid", "fixed"):
        if key in data and not isinstance(data[key], Mapping):
            got = type(data[key]).__name__
            raise ProblemError(f"{key}: expected a table{_where(path)}, got {got}")
    if not isinstance(data["controller"], str):
        raise ProblemError(f"controller: expected a string{_where(path)}")
    return Study(
        name=name,
        controller=data["controller"],
        scenarios=tuple(scenarios),
        grid=dict(data.get("grid", {})),
        fixed=dict(data.get("fixed", {})),
        seed=data.get("seed", 1),
        dt=data.get("dt", 0.025),
        margins=data.get("margins", False),
        replicates=data.get("replicates", 1),
        time_limit=data.get("time_limit"),
        envelope=data.get("envelope", 1000.0),
        t_end=data.get("t_end"),
        description=data.get("description", ""),
    )
