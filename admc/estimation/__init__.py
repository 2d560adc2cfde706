"""Estimation: RLS with forgetting (eqs 9-14) and the Kalman observers of the vertical channel.

Imports models and below; docs/architecture.md draws the layers.
"""
