"""The paper's §4 comparison and its Figs 4-5 RLS convergence, as data (``admc paper``).

Every run is :func:`admc.simulate` on the nonlinear quadrotor with the controllers of
:mod:`admc.sim.loops`; the numbers land in docs/adaptive.md with the command that produced them.

Modules: :mod:`.comparison` (§4's cases and sampling times), :mod:`.plots` (their figures),
:mod:`.convergence` (Figs 4-5), :mod:`.seeds` (the seed statistics), :mod:`.tables` (margins,
small steps, the PID's derivative filter).
"""

from .comparison import CASES, CONTROLLERS, Factory, sampling_times, section4
from .convergence import rls_convergence, rls_history
from .plots import FIGURE_OF, write_figures
from .seeds import STAT_CASES, STAT_CONTROLLERS, seed_statistics, summarize_statistics
from .seeds import _event_window as _event_window
from .seeds import _stat_run as _stat_run
from .tables import margins_table, pid_filter_table, small_steps

__all__ = [
    "CASES",
    "CONTROLLERS",
    "FIGURE_OF",
    "STAT_CASES",
    "STAT_CONTROLLERS",
    "Factory",
    "margins_table",
    "pid_filter_table",
    "rls_convergence",
    "rls_history",
    "sampling_times",
    "section4",
    "seed_statistics",
    "small_steps",
    "summarize_statistics",
    "write_figures",
]
