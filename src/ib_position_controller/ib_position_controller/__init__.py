"""Integral backstepping position control with adaptive disturbance compensation and a classic PID
baseline.
"""
