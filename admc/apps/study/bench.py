"""Study throughput: N twenty-second QP-DMC runs (800 steps) through the study runner.

``admc study bench --runs 1000 --workers 2`` (local processes) or ``--scheduler local`` (a
``distributed.LocalCluster`` of ``--workers`` processes on 127.0.0.1). Every run is a replicate
of ``dmc_loop(solver="osqp")`` on the ``disturbance`` scenario (20 s at dt = 0.025 s), written
to a fresh CSV, so the figure includes validation, the pool's start-up and the fsync'd writes.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from .runner import run_study
from .spec import Study


def bench_study(
    runs: int = 1000,
    workers: int = 2,
    scheduler: str | None = None,
    out: str | Path | None = None,
    chunk: int = 1,
) -> dict[str, Any]:
    """Time ``runs`` runs; returns ``{"runs", "workers", "executor", "seconds", "runs_per_s",
    "ok"}``. ``scheduler="local"`` starts a LocalCluster of ``workers`` processes."""
    study = Study(
        "bench",
        "dmc",
        ("disturbance",),
        fixed={"solver": "osqp"},
        replicates=runs,
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(out) if out is not None else Path(tmp) / "bench.csv"
        if path.exists():
            os.unlink(path)
        cluster: Any = None
        executor = "processes" if workers > 1 else "in-process"
        if scheduler == "local":
            from distributed import LocalCluster

            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
            scheduler = cluster.scheduler_address
            executor = f"dask LocalCluster ({workers} processes)"
        elif scheduler is not None:
            executor = f"dask {scheduler}"
        try:
            t0 = time.perf_counter()
            frame = run_study(study, path, workers=workers, scheduler=scheduler, chunk=chunk)
            seconds = time.perf_counter() - t0
        finally:
            if cluster is not None:
                cluster.close()
    return {
        "runs": runs,
        "workers": workers,
        "executor": executor,
        "seconds": seconds,
        "runs_per_s": runs / seconds,
        "ok": int((frame["status"] == "ok").sum()),
    }
