"""The DMC core (§3.2, eqs 15-20): the problem, the QP build, one solve, the receding-horizon
controller (``controller``) with its prepared models (``prepared``), auxiliary output
(``auxiliary``), known inputs (``known_inputs``), fallbacks (``fallbacks``), free-response
repredict (``free_response``) and constructor checks (``construct``), the bounded history.

Imports only :mod:`solvers` and admc's foundation (:mod:`admc.exceptions`,
:mod:`admc._validate`); docs/architecture.md draws the layers.
"""

from . import c_engine as _c_engine  # noqa: F401 - registers DMC(engine="c")
