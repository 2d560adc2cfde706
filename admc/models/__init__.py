"""Models: the paper's ARX (eqs 3-7), the nonlinear quadrotor (eqs 1-2, Table 1), the
stabilising PID, the exact linear models of the PID loop and identification.

Imports the DMC core and below; docs/architecture.md draws the layers.
"""
