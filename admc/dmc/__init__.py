"""The DMC core (§3.2, eqs 15-20): the problem, the QP build, one solve, the receding-horizon
controller and its prepared models, the bounded history.

Imports only :mod:`solvers` and admc's foundation (:mod:`admc.exceptions`,
:mod:`admc._validate`); docs/architecture.md draws the layers.
"""
