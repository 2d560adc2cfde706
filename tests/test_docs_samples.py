"""Every ```python block of docs/ runs as written, in a fresh interpreter in an empty folder.

The reference is the document itself: a sample that raises (a moved module, a renamed
argument) fails here. Signature sketches are fenced as ``text``, not ``python``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Samples too long for the suite, with the test that covers their code path instead.
LONG = {
    ("report.md", 0): "the full 16-seed report (3-4 min); tests/test_report.py runs it small",
    ("studies.md", 1): "the 1e5-run Dask sweep (2-3 min on 2 cores); tests/test_study.py runs "
    "a chunked study on a LocalCluster",
}


def _samples() -> list[tuple[str, int, str]]:
    out = []
    for path in sorted((ROOT / "docs").glob("*.md")):
        blocks = re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), re.S)
        out += [(path.name, i, code) for i, code in enumerate(blocks)]
    return out


SAMPLES = _samples()


def test_the_docs_have_samples() -> None:
    assert len(SAMPLES) >= 8


@pytest.mark.parametrize(("doc", "index", "code"), SAMPLES, ids=[f"{d}-{i}" for d, i, _ in SAMPLES])
def test_sample_runs(doc: str, index: int, code: str, tmp_path: Path) -> None:
    if (doc, index) in LONG:
        pytest.skip(LONG[(doc, index)])
    if "studies/" in code:  # a sample that reads the project's study files runs from the root
        cwd = ROOT
        code = code.replace('"results/', f'"{tmp_path}/results/')
    else:
        cwd = tmp_path
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"{doc} sample {index}:\n{done.stderr[-2000:]}"
