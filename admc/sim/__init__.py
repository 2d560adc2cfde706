"""Simulation: the cascades (loops), ``simulate``, scenarios, the trace and its metrics.

Imports adaptive and below; docs/architecture.md draws the layers.
"""
