"""Cascade fractional-order PI (angle) / PD (rate) attitude control with a classic cascade PID
baseline.
"""
