"""The QP layer's exceptions: one hierarchy, native errors never leak.

``ProblemError`` is raised for bad input (it also subclasses ``ValueError``), ``SolverNotFound``
for an unknown or uninstalled backend name (also a ``LookupError``) and ``SolverError`` when a
backend itself breaks (chained with ``raise ... from err``). Infeasibility is a status, never an
exception.
"""

from __future__ import annotations


class QPError(Exception):
    """Base class of every error raised by :mod:`solvers`."""


class ProblemError(QPError, ValueError):
    """The QP or a setting is malformed; the message names the field and why."""


class SolverNotFound(QPError, LookupError):
    """No backend of that name works here; the message lists the ones that do."""


class SolverError(QPError, RuntimeError):
    """A backend failed in a way that is not a solver status (a native exception, a crash)."""
