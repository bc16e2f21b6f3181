"""Nonlinear 6-DOF variable-mass quadrotor plant node, scenarios, orchestrator, MCAP recording,
replay, reports and gain tuning.
"""
