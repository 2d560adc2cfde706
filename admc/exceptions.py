"""admc's exceptions: one hierarchy.

``ProblemError`` means the input is at fault (it subclasses ``ValueError`` and its message names
the field); ``InputTypeError`` is the ``ProblemError`` for a value of the wrong type (also a
``TypeError``); ``SolverError`` means a backend broke; ``SolverNotFound`` means no backend of that
name works here. Errors of the :mod:`solvers` layer are re-raised as these, chained. Inside a
running control loop (:meth:`admc.DMC.step`) nothing raises: a failed solve gets a fallback.
"""

from __future__ import annotations


class AdmcError(Exception):
    """Base class of every error raised by :mod:`admc`."""


class ProblemError(AdmcError, ValueError):
    """Bad input: the message names the field and the allowed range."""


class InputTypeError(ProblemError, TypeError):
    """Bad input of the wrong *type* (a string, bool or complex where a number is due, a ragged
    list, an object of another class): a :class:`ProblemError` (so a ``ValueError``) and a
    ``TypeError``, so that either ``except`` catches it."""


class SolverNotFound(AdmcError, LookupError):
    """No QP backend of that name works on this machine; the message lists those that do."""


class SolverError(AdmcError, RuntimeError):
    """A QP backend failed in a way that is not a solver status."""
