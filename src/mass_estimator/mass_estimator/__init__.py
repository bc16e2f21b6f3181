"""Online mass estimation: the paper's Lyapunov adaptive law (Eq. 34) and a hover-thrust Kalman
filter.
"""
