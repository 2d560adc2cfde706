"""Reading a tuning file: TOML to a :class:`~admc.apps.tune.spec.TuneSpec`.

:func:`load_tune_spec` reads the file (a regular file, at most
:data:`admc.apps.study.spec.MAX_FILE_BYTES`, UTF-8 TOML), :func:`spec_from_dict` maps its
tables onto the spec (a ``[search]`` entry to a :class:`~admc.apps.tune.spec.Param`, the
``[[objective]]`` and ``[[constraint]]`` tables, ``[baseline]`` completed from the factories'
defaults by :func:`shipped_defaults`); the spec validates itself on construction.
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ...exceptions import InputTypeError, ProblemError
from ..study.spec import MAX_FILE_BYTES, _flatten
from .spec import (
    STUDY_KEYS,
    TUNE_KEYS,
    TUNE_TOP_KEYS,
    Constraint,
    Objective,
    Param,
    TuneSpec,
    _path,
)


def shipped_defaults(
    controller: str, names: Sequence[str], fixed: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The factory's default value of each setting in ``names`` (``None`` where there is
    none, e.g. ``alpha=None`` meaning "the variant's"): :func:`admc.sim.loops.dmc_loop` /
    ``admc_loop`` keywords, and the fields of the ``supervisor`` config of the variant
    ``fixed`` names (``ChangeSupervisorConfig`` for ``physical``, ``ForceSupervisorConfig``
    for ``force``, ``SupervisorConfig`` for ``rls``/``paper``)."""
    import dataclasses
    import inspect

    from ...adaptive import ForceSupervisorConfig, SupervisorConfig
    from ...adaptive.change_supervisor import ChangeSupervisorConfig
    from ...sim.loops import admc_loop, dmc_loop

    factory = dmc_loop if controller == "dmc" else admc_loop
    sig = inspect.signature(factory).parameters
    variant = (fixed or {}).get("variant", sig["variant"].default if "variant" in sig else None)
    config = {"physical": ChangeSupervisorConfig, "force": ForceSupervisorConfig}.get(
        str(variant), SupervisorConfig
    )
    supervisor = {f.name: f.default for f in dataclasses.fields(config)}
    out: dict[str, Any] = {}
    for name in names:
        head, _, sub = name.partition(".")
        value: Any = None
        if not sub and head in sig and sig[head].default is not inspect.Parameter.empty:
            value = sig[head].default
        elif sub and head == "supervisor":
            value = supervisor.get(sub)
        out[name] = value
    return out


def _param(name: str, table: Any) -> Param:
    where = f"search.{name}"
    if not isinstance(table, Mapping):
        raise ProblemError(f"{where}: expected a table like {{low = 1, high = 10}}")
    unknown = sorted(set(table) - {"type", "low", "high", "log", "step", "choices"})
    if unknown:
        raise ProblemError(f"{where}: unknown key {unknown[0]!r} (low, high, log, step, choices)")
    kind = table.get("type")
    if kind is None:
        if "choices" in table:
            kind = "categorical"
        elif all(
            isinstance(table.get(k), int) and not isinstance(table.get(k), bool)
            for k in ("low", "high")
        ) and not table.get("log", False):
            kind = "int"
        else:
            kind = "float"
    if kind == "categorical":
        choices = table.get("choices")
        if not isinstance(choices, list):
            raise ProblemError(f"{where}: choices must be a list")
        return Param(name, "categorical", choices=tuple(choices))
    for end in ("low", "high"):
        if end not in table:
            raise ProblemError(f"{where}: {end} missing")
    return Param(
        name,
        str(kind),
        low=table["low"],
        high=table["high"],
        log=table.get("log", False),
        step=table.get("step", 1),
    )


def _goals(key: str, data: Any, cls: type, allowed: set[str]) -> list[Any]:
    if data is None:
        return []
    if isinstance(data, Mapping):
        data = [data]
    if not isinstance(data, list) or not all(isinstance(d, Mapping) for d in data):
        raise ProblemError(f"{key}: expected [[{key}]] tables")
    out = []
    for item in data:
        unknown = sorted(set(item) - allowed)
        if unknown:
            raise ProblemError(f"{key}.{unknown[0]}: unknown key (valid: {sorted(allowed)})")
        if "metric" not in item:
            raise ProblemError(f"{key}.metric: missing")
        scen = item.get("scenarios", [])
        if isinstance(scen, str) or not isinstance(scen, list):
            raise ProblemError(f"{key}.scenarios: expected a list of scenario names")
        kwargs = {k: v for k, v in item.items() if k != "scenarios"}
        out.append(cls(**kwargs, scenarios=tuple(scen)))
    return out


def spec_from_dict(data: Mapping[str, Any], path: str | Path | None = None) -> TuneSpec:
    """A :class:`TuneSpec` from a parsed TOML document."""
    from ..study.spec import study_from_dict

    unknown = sorted(set(data) - TUNE_TOP_KEYS)
    if unknown:
        where = f" in {path}" if path is not None else ""
        hint = " (a tuning file has [search], not [grid])" if unknown[0] == "grid" else ""
        raise ProblemError(
            f"{unknown[0]}: unknown key{where}{hint} (valid: {sorted(TUNE_TOP_KEYS)})"
        )
    study = study_from_dict({k: data[k] for k in STUDY_KEYS if k in data}, path)
    search_table = data.get("search")
    if not isinstance(search_table, Mapping) or not search_table:
        raise ProblemError("search: missing or empty (a table of parameters)")
    search: list[Param] = []
    for head, table in search_table.items():
        # a sub-table of a mapping setting: [search.supervisor] threshold = {low=..., high=...}
        if isinstance(table, Mapping) and all(isinstance(v, Mapping) for v in table.values()):
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", head) or not table:
                raise ProblemError(f"search.{head}: bad setting name or empty table")
            search.extend(_param(f"{head}.{sub}", t) for sub, t in table.items())
        else:
            search.append(_param(str(head), table))
    tune = data.get("tune", {})
    if not isinstance(tune, Mapping):
        raise ProblemError("tune: expected a table")
    unknown = sorted(set(tune) - set(TUNE_KEYS))
    if unknown:
        raise ProblemError(f"tune.{unknown[0]}: unknown key (valid: {list(TUNE_KEYS)})")
    objectives = _goals(
        "objective",
        data.get("objective"),
        Objective,
        {"metric", "aggregate", "direction", "scenarios"},
    )
    constraints = _goals(
        "constraint",
        data.get("constraint"),
        Constraint,
        {"metric", "min", "max", "aggregate", "scenarios"},
    )
    names = [p.name for p in search]
    baseline: dict[str, Any] | None
    given = data.get("baseline", {})
    if given is False:
        baseline = None
    else:
        if not isinstance(given, Mapping):
            raise ProblemError("baseline: expected a table of values (or false)")
        given = _flatten("baseline", given)
        if study.controller == "pid":
            baseline = dict(given) if given else None
        else:
            defaults = shipped_defaults(study.controller, names, study.fixed)
            baseline = {n: given.get(n, defaults[n]) for n in names}
            missing = [n for n in names if baseline[n] is None]
            if missing and not given:
                baseline = None  # no shipped default to compare with: say so in [baseline]
            elif missing:
                raise ProblemError(f"baseline.{missing[0]}: no shipped default; give a value")
    name = study.name
    storage = _path("storage", tune.get("storage", f"results/{name}.db"))
    if not storage.name or not str(storage).strip():
        raise ProblemError(f"tune.storage: {str(storage)!r} is not a file name")
    runs = tune.get("runs", storage.with_suffix(".csv"))
    return TuneSpec(
        study=study,
        search=tuple(search),
        objectives=tuple(objectives),
        constraints=tuple(constraints),
        baseline=baseline,
        n_trials=tune.get("n_trials", 40),
        sampler=tune.get("sampler", "tpe"),
        sampler_seed=tune.get("sampler_seed", 0),
        batch=tune.get("batch", 1),
        n_startup=tune.get("n_startup", 10),
        population=tune.get("population", 20),
        storage=storage,
        runs=runs,
    )


def load_tune_spec(path: str | Path, **overrides: Any) -> TuneSpec:
    """Read and validate a tuning TOML file; ``overrides`` replace ``[tune]`` keys
    (``n_trials=10``, ``storage="x.db"``).

    Raises
    ------
    ProblemError
        The file cannot be read, is not TOML, or any key, range, name, metric or path is
        wrong: the message names it.
    """
    from ..study.paths import check_file_path

    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes):
        raise InputTypeError(f"tuning file: expected a file path, got {type(path).__name__}")
    path = check_file_path(path, "tuning file", reading=True)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ProblemError(f"tuning file: cannot read {path}: {err.strerror or err}") from err
    if len(raw) > MAX_FILE_BYTES:
        raise ProblemError(f"tuning file: {path} is larger than {MAX_FILE_BYTES} bytes")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError, RecursionError) as err:
        raise ProblemError(f"tuning file: {path} is not valid UTF-8 TOML: {err}") from None
    tune = dict(data.get("tune", {})) if isinstance(data.get("tune", {}), Mapping) else {}
    tune.update({k: v for k, v in overrides.items() if v is not None})
    if tune:
        data["tune"] = tune
    return spec_from_dict(data, path)
