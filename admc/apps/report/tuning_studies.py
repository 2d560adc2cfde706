"""The report's tuning-studies section (``admc report --study CSV``, docs/studies.md): for each
result file its best setting per scenario and the study's own figures and summary
(:func:`admc.study.write_report`) under ``studies/<file stem>/``."""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...exceptions import ProblemError
from .common import Build
from .html import table


def load(studies: Sequence[str | Path]) -> list[tuple[Path, Any]]:
    """Each result file read, before any work: a bad file is a :class:`ProblemError` naming it."""
    from ..study import load as load_study_results

    study_frames = []
    for s in studies:  # read errors before any work
        try:
            study_frames.append((Path(s), load_study_results(s)))
        except ProblemError as err:
            raise ProblemError(f"studies: {s}: {err}") from err
    return study_frames


def write(b: Build, study_frames: list[tuple[Path, Any]]) -> list[dict[str, Any]]:
    """Each study's summary and figures under ``studies/<name>/``; what the page shows of each."""
    study_parts = []
    for i, (path, frame) in enumerate(study_frames, start=1):
        from ..study.results import best as study_best
        from ..study.results import write_report as write_study_report

        name = path.stem
        files = write_study_report(frame, b.root / "studies" / name)
        study_parts.append(
            {
                "name": name,
                "rows": len(frame),
                "best": study_best(frame).to_dict(orient="records"),
                "figures": {
                    k: f"studies/{name}/{v.name}" for k, v in files.items() if k != "summary"
                },
                "summary": f"studies/{name}/summary.md",
            }
        )
        b.tick("studies", i, len(study_frames))
    b.metrics["studies"] = [
        {"name": s["name"], "rows": s["rows"], "best": s["best"]} for s in study_parts
    ]
    return study_parts


def section(study_parts: list[dict[str, Any]]) -> list[str]:
    """The section's HTML (none without studies): per study its best settings and figures."""
    parts: list[str] = []
    if not study_parts:
        return parts
    parts.append("<h2 id='studies'>Tuning studies (admc study, docs/studies.md)</h2>")
    for s in study_parts:
        parts.append(
            f"<h3>{html.escape(s['name'])} ({s['rows']} rows)</h3><p>Best setting per "
            f"scenario (median over replicates); the whole summary: "
            f"<a href='{html.escape(s['summary'])}'>{html.escape(s['summary'])}</a>.</p>"
        )
        if s["best"]:
            cols = list(s["best"][0])
            parts.append(table(s["best"], cols))
        for key, src in s["figures"].items():
            parts.append(f"<p><img src='{html.escape(src)}' alt='{html.escape(key)}'></p>")
    return parts
