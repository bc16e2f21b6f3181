"""Shared glue of the quadrotor stack: topic names, QoS, message <-> numpy conversions, the
lockstep tick helper, configuration loading.
"""
