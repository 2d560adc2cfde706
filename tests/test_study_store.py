"""The result file after crashes: partial last lines, corrupt lines, kill -9 of the runner
(issue 9, item 2)."""

from __future__ import annotations

import csv
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import admc
from admc.apps.study import ResultFile, Study, columns, load, load_study, run_study
from admc.apps.study.store import read


def _study() -> Study:
    return Study(
        "crash",
        "dmc",
        ("step",),
        grid={"r": (0.01, 1.0, 10.0)},
        fixed={"solver": "daqp", "thrust_limits": False},
        t_end=2.0,
    )


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    """A complete result file of :func:`_study` (3 rows)."""
    path = tmp_path_factory.mktemp("whole") / "whole.csv"
    run_study(_study(), path, workers=1)
    return path, path.read_bytes()


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")[:-1]


@pytest.mark.parametrize("cut", ["mid-line", "no-newline"])
def test_a_partial_last_row_is_dropped_and_run_again(whole, tmp_path: Path, cut: str) -> None:
    """What a kill during a write leaves: the last row cut anywhere before its newline. A
    reader leaves it out and says so; the resume (the file's only writer: it holds the lock)
    cuts it off, says so with its line number, runs that run again, and the file ends with
    each key exactly once."""
    _, data = whole
    lines = _lines(data)
    last = lines[-1]
    partial = {
        "mid-line": last[: len(last) // 2],
        "no-newline": last,  # the whole row but its newline
    }[cut]
    path = tmp_path / "r.csv"
    path.write_bytes(b"\n".join(lines[:-1]) + b"\n" + partial)
    found = read(path)
    assert len(found.rows) == 2 and found.dropped == 1 and found.tail is not None
    notes: list[str] = []
    assert len(load(path, notify=notes.append)) == 2  # a reader leaves the partial row out
    assert len(notes) == 1 and "line 4: an incomplete last line" in notes[0]
    notes.clear()
    df = run_study(_study(), path, workers=1, notify=notes.append)
    assert (
        len(notes) == 1 and "line 4: an incomplete last line" in notes[0] and "cut off" in notes[0]
    )
    assert len(df) == 3 and df["key"].is_unique
    after = path.read_bytes()
    assert after.startswith(b"\n".join(lines[:-1]) + b"\n")  # the good rows kept as they were
    assert len(_lines(after)) == 4 and after.endswith(b"\n")
    keys = set(pd.read_csv(path)["key"])
    assert keys == {r.key for r in _study().runs()}


def _metric_abc(line: bytes) -> bytes:
    """The iae cell of a row edited to "abc" (the header says where it is)."""
    header = _study_header()
    fields = next(csv.reader([line.decode()]))
    fields[header.index("iae")] = "abc"
    return ",".join(fields).encode()


def _study_header() -> list[str]:
    return columns(_study())


@pytest.mark.parametrize(
    "damage, where, message",
    [
        (lambda ln: ln[:20], 1, "line 2: 1 fields"),  # a short row
        (lambda ln: b"\xff\xfe" + ln, 1, "line 2: not UTF-8"),
        (lambda ln: b"x" * 64 + ln[64:], 1, "line 2: bad key"),
        (lambda ln: ln.replace(b",", b',"', 1), 1, "line 2: "),  # an unclosed quote
        (lambda ln: b"x" * 64 + ln[64:], -1, "line 4: bad key"),  # the last line, complete
        (lambda ln: b",".join(ln.split(b",")[:5]), -1, "line 4: 5 fields"),
        (_metric_abc, 1, "line 2: iae = 'abc' is not a number"),
        (_metric_abc, -1, "line 4: iae = 'abc' is not a number"),
        (lambda ln: ln + b"\nnote: r = 10 looked odd, rerun", -1, "line 5: 2 fields"),
    ],
    ids=["short", "not-utf8", "bad-key", "quote", "last-key", "last-short", "abc", "last-abc",
         "note"],
)  # fmt: skip
def test_a_bad_line_is_reported_with_its_number_and_never_deleted(
    whole, tmp_path: Path, damage, where: int, message: str
) -> None:
    """A complete line this writer did not write, anywhere (the last one too: a hand-edited
    key, a trailing note, a metric edited to "abc"): the resume refuses with its number and
    changes nothing; ``load`` too, or with ``bad_lines="skip"`` sets it aside and says so."""
    _, data = whole
    lines = _lines(data)
    lines[where] = damage(lines[where])
    path = tmp_path / "c.csv"
    path.write_bytes(b"\n".join(lines) + b"\n")
    before = path.read_bytes()
    with pytest.raises(admc.ProblemError, match=message):
        run_study(_study(), path, workers=1)
    with pytest.raises(admc.ProblemError, match=message):
        load(path)
    notes: list[str] = []
    kept = load(path, bad_lines="skip", notify=notes.append)
    good = 3 - (where == 1 or message.startswith("line 4"))
    assert len(kept) == good
    assert len(notes) == 1 and message in notes[0] and "set aside" in notes[0]
    assert path.read_bytes() == before  # nothing glued on, nothing cut
    assert not Path(f"{path}.lock").exists()


def test_a_file_of_other_columns_is_refused(whole, tmp_path: Path) -> None:
    _, data = whole
    path = tmp_path / "o.csv"
    path.write_bytes(data)
    other = Study("crash", "dmc", ("step",), grid={"p": (10,)}, t_end=2.0)
    with pytest.raises(admc.ProblemError, match=r"^out: .*only there: \['r', 'solver'"):
        run_study(other, path, workers=1)
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(admc.ProblemError, match="line 1: not an admc study file"):
        run_study(_study(), tmp_path / "x.csv", workers=1)


def test_values_round_trip_exactly(tmp_path: Path) -> None:
    """Floats by repr, text with commas, quotes and newlines kept on one line."""
    study = _study()
    path = tmp_path / "v.csv"
    run = study.runs()[0]
    row = {**run.identity(), "status": "error", "error": 'a, "b"\nc', "iae": 0.1 + 0.2}
    with ResultFile(path, columns(study)) as store:
        store.append(row)
    assert path.read_bytes().count(b"\n") == 2
    back = load(path).iloc[0]
    assert back["iae"] == 0.1 + 0.2 and back["error"] == 'a, "b" c' and back["r"] == 0.01


# --- kill -9 of the runner ------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_kill_9_at_a_random_moment_ends_the_workers_and_the_resume_is_exact(
    tmp_path: Path,
) -> None:
    """The runner (2 worker processes) is killed with SIGKILL after a random number of rows
    plus a random delay; its workers are gone within a few seconds; a resume keeps every
    row written, cuts a partial one, and ends with each run exactly once."""
    rng = random.Random()
    toml = tmp_path / "k.toml"
    toml.write_text(
        'name = "k"\ncontroller = "dmc"\nscenarios = ["step", "noise"]\nt_end = 20.0\n'
        'replicates = 8\n[fixed]\nsolver = "daqp"\nthrust_limits = false\n'
        "[grid]\nr = [0.01, 0.1, 1.0]\n"
    )
    out = tmp_path / "k.csv"
    argv = ["study", "run", str(toml), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "admc", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wanted = rng.randint(1, 8)  # of 48 runs: most are left
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 1 + wanted:
                break
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.1))
        workers = _children(proc.pid)
        for _ in range(40):  # /proc can lag a process's start by a moment on a busy machine
            if workers or proc.poll() is not None:
                break
            time.sleep(0.05)
            workers = _children(proc.pid)
        assert proc.poll() is None, "the study ended before the kill: make it longer"
        assert workers, "no worker processes found"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    gone_by = time.monotonic() + 5.0
    while time.monotonic() < gone_by and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)], "workers outlived the runner"
    written = read(out)
    kept = out.read_bytes()[: written.good_bytes]
    study = load_study(toml)
    df = run_study(study, out, workers=2)
    assert out.read_bytes().startswith(kept)
    assert len(df) == study.n_runs == 48 and df["key"].is_unique
    assert set(df["key"]) == {r.key for r in study.runs()}
    assert len(pd.read_csv(out)) == 48 and set(df["status"]) == {"ok"}


def test_append_many_writes_every_row_once_and_a_cut_batch_loses_only_its_tail(
    tmp_path: Path,
) -> None:
    """Rows written together are the lines of the file, in order, once each; a batch cut
    mid-line (a kill during the write) loses only its partial line, cut on the next open."""
    from admc.apps.study.store import ResultFile, format_row

    header = ["key", "status", "iae"]
    path = tmp_path / "r.csv"
    key = [f"{i:064x}" for i in range(6)]  # the store's keys are 64 hex digits
    rows = [{"key": key[i], "status": "ok", "iae": 0.5 * i} for i in range(5)]

    def keys() -> list[str]:
        return [line.split(",")[0] for line in path.read_text().splitlines()[1:]]

    with ResultFile(path, header) as f:
        f.append_many(rows[:2])
        f.append_many([])
        f.append_many(rows[2:])
        assert f.statuses == dict.fromkeys(key[:5], "ok")
    assert keys() == key[:5]
    with path.open("ab") as fh:  # half of a sixth line, as a kill mid-write leaves
        fh.write(format_row(header, {"key": key[5], "status": "ok", "iae": 2.5})[:40])
    with ResultFile(path, header) as f:
        assert f.notes  # said so
    assert keys() == key[:5]
