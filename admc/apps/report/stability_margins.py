"""The report's margins section, not in the paper: gain and phase margins of the linear loop at
the command and at the sensor (:func:`admc.apps.paper.margins_table`, python-control), computed
in a child process beside the seed statistics (:class:`SideMargins`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ...exceptions import AdmcError
from . import rules
from .common import Build, records, verdict
from .html import table, verdict_box


class SideMargins:
    """:func:`admc.apps.paper.margins_table` in a child interpreter whose BLAS runs one thread.

    The margins (large state-space frequency responses) slow down several-fold when a
    multithreaded OpenBLAS shares two busy cores with the statistics' pool, and a thread count
    can only be set before numpy loads: hence a fresh ``python -c`` (not a spawned pool, which
    would re-run an unguarded ``__main__``), started before the statistics and read after.
    """

    def __init__(self, n_freq: int) -> None:
        import subprocess
        import sys

        env = dict(os.environ)
        env.update(
            dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1")
        )
        code = (
            "import pickle, sys; from admc.apps import paper; "
            f"sys.stdout.buffer.write(pickle.dumps(paper.margins_table(n_freq={int(n_freq)})))"
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
            cwd=str(Path(__file__).resolve().parents[2]),
        )

    def result(self) -> Any:
        import pickle

        out, err = self.proc.communicate()
        if self.proc.returncode != 0:
            tail = err.decode(errors="replace").strip().splitlines()[-1:]
            raise AdmcError(f"margins: the child process failed: {' '.join(tail)}")
        return pickle.loads(out)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def collect(b: Build, pending: SideMargins | None) -> Any:
    """The margins table from ``pending`` (``None`` when the margins are not computed)."""
    if pending is None:
        return None
    b.tick("margins", 0, 1)
    mt = pending.result()
    b.metrics["margins"] = records(mt)
    b.tick("margins", 1, 1)
    return mt


#: The margins table's row of the paper's own configuration.
PAPER_ROW = "DMC-paper (eqs 6-7, p = c = 5)"
#: The controllers the issue's margin targets are for.
TARGET_ROWS = ("DMC", "ADMC, nominal mode", "ADMC, disturbance mode")


def judge(mt: Any) -> dict[str, dict[str, str]]:
    """The issue's margin targets (:func:`.rules.all_of` over each controller and loop break)
    and the paper's configuration (:func:`.rules.stable_with_margins`), from the table ``mt``;
    empty without a table."""
    if mt is None:
        return {}
    rows = mt.set_index("controller")
    checks, failed = [], []
    for name in TARGET_ROWS:
        for where, pm, gm in (
            ("command", "outer_pm_deg", "outer_gm_db"),
            ("sensor", "sensor_pm_deg", "sensor_gm_db"),
        ):
            ok = bool(rows.loc[name, pm] >= 45 and rows.loc[name, gm] >= 6)
            checks.append(ok)
            if not ok:
                failed.append(f"{name} at the {where}")
    level = rules.all_of(checks)
    paper = rows.loc[PAPER_ROW]
    margins = verdict(
        "not in the paper",
        "Issue target: phase margin ≥ 45° and gain margin ≥ 6 dB for DMC and ADMC, at the "
        "command and at the sensor.",
        f"at the command: DMC {rows.loc['DMC', 'outer_pm_deg']:.1f}° / "
        f"{rows.loc['DMC', 'outer_gm_db']:.1f} dB; at the sensor: DMC "
        f"{rows.loc['DMC', 'sensor_pm_deg']:.1f}° / {rows.loc['DMC', 'sensor_gm_db']:.1f} dB, "
        f"ADMC disturbance mode {rows.loc['ADMC, disturbance mode', 'sensor_pm_deg']:.1f}° / "
        f"{rows.loc['ADMC, disturbance mode', 'sensor_gm_db']:.1f} dB.",
        level,
        f"{sum(checks)} of {len(checks)} loop breaks; missed: {'; '.join(failed)}"
        if failed
        else "",
        kind="target",
    )
    config = verdict(
        "eqs 6-7, p = c = 5",
        "The paper's DMC (its ARX model, eqs 6-7, with p = c = 5) controls the quadrotor "
        "(Figs 7-10).",
        f"on the linear loop: spectral radius {paper['spectral_radius']:.3f}, phase margin "
        f"{paper['outer_pm_deg']:.1f}° and gain margin {paper['outer_gm_db']:.1f} dB at the "
        "command.",
        rules.stable_with_margins(
            paper["spectral_radius"], paper["outer_pm_deg"], paper["outer_gm_db"]
        ),
        "unstable" if paper["spectral_radius"] >= 1 else "",
        "A spectral radius ≥ 1 is a closed loop that diverges: the paper's model, identified "
        "on the PID-stabilised loop, is not this loop's; our DMC uses the loop's own step "
        "response.",
    )
    return {"margins": margins, "paper_config": config}


def section(mt: Any, verdicts: dict[str, dict[str, str]]) -> list[str]:
    """The section's HTML: the verdict and the table, or a line saying they were not computed."""
    parts = ["<h2 id='margins'>Stability margins on the linear loop (python-control)</h2>"]
    if mt is None:
        parts.append("<p>Not computed in this build (<code>margins=False</code>).</p>")
        return parts
    parts.append(verdict_box(verdicts["paper_config"]))
    parts.append(verdict_box(verdicts["margins"]))
    parts.append(
        table(
            mt.to_dict(orient="records"),
            [
                "controller",
                "outer_gm_db",
                "outer_pm_deg",
                "sensor_gm_db",
                "sensor_lower_gm_db",
                "sensor_pm_deg",
                "spectral_radius",
            ],
            [
                "controller",
                "outer GM (dB)",
                "outer PM (°)",
                "sensor GM (dB)",
                "lower GM (dB)",
                "sensor PM (°)",
                "spectral radius",
            ],
        )
    )
    return parts
