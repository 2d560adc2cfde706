"""One writer per result file (issue 18): two runners at the same instant, a runner waiting
for another, a kill -9 leaving its lock behind. Every verdict is on the file's rows and the
messages; waits are on events (a barrier, a line read, a file's rows), never on a clock."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from admc.apps.cli import main
from admc.apps.study import Study, load_study, run_study
from admc.apps.study.lock import StudyBusy, StudyLock, lock_path
from admc.apps.study.store import read

fork = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="the race test forks"
)

#: Runs of :func:`_small`: 3 values of omega x 1 scenario x 2 replicates, by hand.
SMALL_RUNS = 6


def _small() -> Study:
    return Study("race", "pid", ("step",), grid={"omega": (2.0, 3.0, 4.0)}, replicates=2, t_end=0.5)


def _runner(out: str, barrier: Any, mine: Any, other: Any, results: Any) -> None:
    """A child: start with the other at the barrier, run the study. Holding the lock, wait
    (in the progress hook, called once the lock is taken) until the other has tried, so the
    race is decided by the lock and not by who finishes first."""
    waited = {"timed_out": False}

    def hook(done: int, failed: int, total: int) -> None:
        if done == 0 and not other.wait(timeout=60):
            waited["timed_out"] = True  # the other never came back: it is running too

    barrier.wait()
    try:
        frame = run_study(_small(), out, workers=1, progress=hook)
        results.put(("ran", os.getpid(), len(frame), waited["timed_out"]))
    except StudyBusy as err:
        results.put(("busy", os.getpid(), str(err), False))
    except BaseException as err:
        results.put(("error", os.getpid(), repr(err), False))
    finally:
        mine.set()


@fork
def test_two_runners_started_at_the_same_instant_20_times(tmp_path: Path) -> None:
    """20 races of two runners released by one barrier on a new file: each time exactly one
    runs, the other gets one StudyBusy naming the winner's pid and host; the file has the
    header once and each run exactly once; the lock file is gone afterwards."""
    ctx = multiprocessing.get_context("fork")
    keys = {r.key for r in _small().runs()}
    assert len(keys) == SMALL_RUNS
    for round_ in range(20):
        out = tmp_path / f"race{round_}.csv"
        barrier = ctx.Barrier(2)
        events = [ctx.Event(), ctx.Event()]
        results = ctx.Queue()
        procs = [
            ctx.Process(target=_runner, args=(str(out), barrier, events[i], events[1 - i], results))
            for i in range(2)
        ]
        for p in procs:
            p.start()
        got = [results.get(timeout=300) for _ in procs]
        for p in procs:
            p.join(timeout=60)
        kinds = sorted(g[0] for g in got)
        assert kinds == ["busy", "ran"], (round_, got)
        ran = next(g for g in got if g[0] == "ran")
        busy = next(g for g in got if g[0] == "busy")
        assert ran[2] == SMALL_RUNS and not ran[3]
        assert f"is being written by pid {ran[1]} on host " in busy[2], busy[2]
        assert "\n" not in busy[2]
        lines = out.read_bytes().split(b"\n")
        assert lines[-1] == b"" and sum(ln.startswith(b"key,") for ln in lines) == 1
        frame = pd.read_csv(out)
        assert len(frame) == SMALL_RUNS and set(frame["key"]) == keys  # 0 lost, 0 duplicated
        assert not lock_path(out).exists()


def test_a_second_writer_in_the_same_process_is_refused_at_once(tmp_path: Path) -> None:
    """The lock is per open file, so a second run_study even in the holder's own process is
    refused, naming this process; nothing is written to the file meanwhile."""
    out = tmp_path / "held.csv"
    with StudyLock(out):
        with pytest.raises(StudyBusy, match=rf"pid {os.getpid()} on host .* since 20\d\d-"):
            run_study(_small(), out, workers=1)
        assert not out.exists()
    assert len(run_study(_small(), out, workers=1)) == SMALL_RUNS


def test_the_cli_refuses_in_one_line_or_waits(tmp_path: Path, capsys) -> None:
    """``admc study run`` on a held file: exit 2, one line naming the holder. With --wait
    (a separate process): it says it waits, and once the holder lets go it runs everything."""
    toml = tmp_path / "w.toml"
    toml.write_text(
        'name = "w"\ncontroller = "pid"\nscenarios = ["step"]\nt_end = 0.5\nreplicates = 2\n'
        "[grid]\nomega = [2.0, 3.0, 4.0]\n"
    )
    out = tmp_path / "w.csv"
    proc: subprocess.Popen[str] | None = None
    lock = StudyLock(out)
    lock.acquire()
    try:
        capsys.readouterr()
        assert main(["study", "run", str(toml), "--out", str(out), "--workers", "1"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("admc study: out: ")
        assert f"pid {os.getpid()} on host" in err and "--wait" in err
        argv = ["study", "run", str(toml), "--out", str(out), "--workers", "1", "--wait"]
        proc = subprocess.Popen(
            [sys.executable, "-m", "admc", *argv],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert proc.stderr is not None
            line = proc.stderr.readline()  # an event: the waiter's own message
            assert "waiting for it (--wait)" in line and f"pid {os.getpid()}" in line
            assert not out.exists() or read(out).rows == []
        finally:
            lock.release()
        assert proc.wait(timeout=300) == 0
    finally:
        lock.release()
        if proc is not None and proc.poll() is None:
            proc.kill()
    frame = pd.read_csv(out)
    assert len(frame) == 6 and frame["key"].is_unique


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_kill_9_leaves_its_lock_file_but_not_its_lock(tmp_path: Path) -> None:
    """A runner killed with SIGKILL once 3 rows are in the file (polled): its lock file stays,
    but the kernel freed the lock, so the next runner takes it at once, keeps every row
    written and ends with each run exactly once."""
    toml = tmp_path / "k.toml"
    toml.write_text(
        'name = "k"\ncontroller = "dmc"\nscenarios = ["step"]\nt_end = 10.0\nreplicates = 6\n'
        '[fixed]\nsolver = "daqp"\nthrust_limits = false\n[grid]\nr = [0.1, 1.0]\n'
    )
    out = tmp_path / "k.csv"
    argv = ["study", "run", str(toml), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "admc", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while proc.poll() is None:  # the event: 3 rows (and the header) in the file
            if out.exists() and out.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.01)  # polling the file: the kill follows the rows, not the clock
        assert proc.poll() is None, "the study ended before the kill: make it longer"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert lock_path(out).exists()  # left behind by the killed runner ...
    kept = out.read_bytes()[: read(out).good_bytes]
    study = load_study(toml)
    frame = run_study(study, out, workers=1)  # ... and no obstacle
    assert out.read_bytes().startswith(kept) and kept.count(b"\n") >= 4
    assert len(frame) == 12 and set(frame["key"]) == {r.key for r in study.runs()}
    assert len(pd.read_csv(out)) == 12 and not lock_path(out).exists()


def test_a_stale_record_of_a_dead_holder_is_not_named(tmp_path: Path) -> None:
    """A lock file holding the record of a process that is gone (a kill -9) blocks nothing."""
    out = tmp_path / "s.csv"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    import json
    import socket

    record = {"pid": int(dead.stdout), "host": socket.gethostname(), "since": 0.0}
    lock_path(out).write_text(json.dumps(record) + "\n")
    assert len(run_study(_small(), out, workers=1)) == SMALL_RUNS
    assert not lock_path(out).exists()
