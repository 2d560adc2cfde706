"""``admc report``: the PID / DMC / ADMC comparison as one self-contained HTML report.

:func:`write_report` runs the paper's cases (:mod:`admc.apps.paper`), what the paper leaves out
(the QP against the closed forms under active limits, each backend's step time, a horizon and
weight sweep, the seed statistics, the margins) and writes into one folder::

    index.html        inline CSS, no network, relative links only
    fig/*.png         the figures (fixed metadata: same data, same bytes)
    metrics.json      every deterministic number, sorted keys, 6 significant digits
    traces/*.csv      the closed-loop traces (Trace.to_pandas; compute_time is wall time)
    timings.csv       the machine-dependent timings (also shown in index.html, labelled)

The same seeds give byte-identical ``metrics.json`` and figures: nothing that depends on the
clock goes into either (compute times and deadline misses are in the HTML and CSV only).

One module per section of the page, in its order; each renders its HTML (``section``) and, as
it needs them, runs its part (``run``), judges the paper's claim (``judge``) and draws its
figures (``draw``):

===========================  =====================================================================
:mod:`.header`               versions, machine, seeds, settings, table of contents
:mod:`.summary`              the findings, the verdict tables, the machine's load (first)
:mod:`.rls`                  Figs 4-5: RLS against batch least squares
:mod:`.cases`                §4: Figs 7-10 (ramp, sinusoid, disturbance, noise), plant changes
:mod:`.bands`                the case figures' 10-90 % bands over the seeds
:mod:`.sampling`             §4's sampling times (0.1 s, 0.025 s, 1e-4 s)
:mod:`.qp_vs_closed_form`    eq. (20)'s closed form against the QP under active limits
:mod:`.backends`             each QP backend's time per DMC step against the 25 ms budget
:mod:`.horizon_weight`       the prediction-horizon / move-weight sweep
:mod:`.seed_statistics`      every case over the seeds, with and without sensor noise
:mod:`.benchmark`            the committed adaptive benchmark's CSV (read, not rerun)
:mod:`.stability_margins`    gain and phase margins (a child process beside the statistics)
:mod:`.tuning_studies`       the result files of ``admc study`` given with ``--study``
:mod:`.traces`               the traces/*.csv files and their list
===========================  =====================================================================

:mod:`.build` holds :func:`write_report` (the orchestrator), :mod:`.checks` its argument
checks, :mod:`.rules` the verdict rules (docs/report.md, "Verdict rules"), :mod:`.html` the
page template and its helpers, :mod:`.figures` the figures, :mod:`.common` what the sections
share.
"""

from .backends import BENCH_HORIZONS
from .build import write_report
from .common import BUDGET_S, DIGITS, TIMING_KEYS, Progress
from .header import PACKAGES
from .horizon_weight import HEATMAP_P, HEATMAP_R
from .html import CSS
from .qp_vs_closed_form import SOLVER_COMPARISON
from .rls import RLS_BAND, RLS_RHOS

__all__ = [
    "BENCH_HORIZONS",
    "BUDGET_S",
    "CSS",
    "DIGITS",
    "HEATMAP_P",
    "HEATMAP_R",
    "PACKAGES",
    "RLS_BAND",
    "RLS_RHOS",
    "SOLVER_COMPARISON",
    "TIMING_KEYS",
    "Progress",
    "write_report",
]
