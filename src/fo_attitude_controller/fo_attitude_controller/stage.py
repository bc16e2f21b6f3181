"""One attitude-controller tick, from decoded inputs to the wrench command. Pure.

``attitude_controller_node`` and the offline engine in ``quad_sim`` both call
:meth:`AttitudeStage.step` with the same decoded values (what the node's
conversions produce from the messages); the step is the compiled
:func:`attitude_step`, which ``quad_sim``'s batch engine and tuner call on
rows of the same records. That is what makes the offline trajectories equal
the lockstep ROS run's.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numba

from quad_common.kernel_math import quaternion_to_euler
from quad_common.state import Odometry

from fo_attitude_controller.cascade import cascade_step, raise_for_status
from fo_attitude_controller.kernel import STATUS_NON_FINITE_OUTPUT, STATUS_OK


class AttitudeOutput(NamedTuple):
    """Result of one tick.

    Attributes
    ----------
    wrench : (4,) tuple
        (U1 N, U2, U3, U4 N m) in ``base_link``.
    failsafe : bool
        True while no valid setpoint is newer than the timeout: the command
        is level attitude (setpoint yaw kept) with the hover thrust
        (:meth:`AttitudeStage.set_hover_thrust`; the last valid thrust if
        none was set).
    """

    wrench: tuple[float, float, float, float]
    failsafe: bool


@numba.njit(cache=True)
def stage_step(att, stamp_ns, qx, qy, qz, qw, p, q, r, has_attitude_sp, attitude_sp_stamp_ns,
               sp_roll, sp_pitch, sp_yaw, has_thrust_sp, thrust_sp_stamp_ns, thrust_sp_n):
    """One tick of the attitude record ``att``: watchdog, then the cascade.

    Parameters
    ----------
    att : attitude record (:func:`.kernel.attitude_dtype`), advanced in place
    stamp_ns : int
        Time of this tick, ns.
    qx, qy, qz, qw : float
        Unit quaternion of the odometry (body to ``world``).
    p, q, r : float, rad/s
        Body rates, ``base_link``.
    has_attitude_sp, attitude_sp_stamp_ns, sp_roll, sp_pitch, sp_yaw
        The attitude setpoint ``(stamp ns, (roll, pitch, yaw) rad)``; False
        for none (the others are then ignored).
    has_thrust_sp, thrust_sp_stamp_ns, thrust_sp_n
        The thrust setpoint ``(stamp ns, U1 N)``, likewise.

    Returns
    -------
    status, failsafe, U1, U2, U3, U4 : int, bool, float N, floats N m
        ``failsafe`` while no valid setpoint is newer than the timeout
        (level attitude, setpoint yaw kept, the hover thrust, else the last
        thrust setpoint, else 0). ``status`` is :func:`.cascade.cascade_step`'s,
        or ``STATUS_NON_FINITE_OUTPUT`` for a non-finite thrust.
    """
    roll, pitch, yaw = quaternion_to_euler(qx, qy, qz, qw)
    stale = (not has_attitude_sp or not has_thrust_sp
             or stamp_ns - min(attitude_sp_stamp_ns, thrust_sp_stamp_ns)
             > att.setpoint_timeout_ns)
    thrust_n = thrust_sp_n
    if stale:
        sp_roll = 0.0
        sp_pitch = 0.0
        if not has_attitude_sp:
            sp_yaw = yaw
        if att.has_hover_thrust:
            thrust_n = att.hover_thrust_n
        elif not has_thrust_sp:
            thrust_n = 0.0
    status, u2, u3, u4 = cascade_step(att, sp_roll, sp_pitch, sp_yaw, roll, pitch, yaw, p, q, r)
    if status == STATUS_OK and not math.isfinite(thrust_n):
        status = STATUS_NON_FINITE_OUTPUT
    return status, stale, thrust_n, u2, u3, u4


@numba.njit(cache=True)
def attitude_step(atts, i, stamp_ns, qx, qy, qz, qw, p, q, r, has_attitude_sp,
                  attitude_sp_stamp_ns, sp_roll, sp_pitch, sp_yaw, has_thrust_sp,
                  thrust_sp_stamp_ns, thrust_sp_n):
    """:func:`stage_step` of row ``i`` of an attitude record array (one vehicle of a batch)."""
    return stage_step(atts[i], stamp_ns, qx, qy, qz, qw, p, q, r, has_attitude_sp,
                      attitude_sp_stamp_ns, sp_roll, sp_pitch, sp_yaw, has_thrust_sp,
                      thrust_sp_stamp_ns, thrust_sp_n)


@numba.njit(cache=True)
def set_hover_thrust(att, thrust_n):
    """The failsafe thrust of the attitude record ``att``, N (m_hat g)."""
    att.has_hover_thrust = True
    att.hover_thrust_n = thrust_n


class AttitudeStage:
    """Setpoint handling and failsafe around a cascade attitude controller.

    The stage and its controller share one record (``controller.record``):
    the watchdog's fields are the stage's, the loops the controller's.

    Parameters
    ----------
    controller : FOCascadeAttitudeController or PIDCascadeAttitudeController
        A :class:`~.cascade.CascadeAttitudeController`.
    setpoint_timeout_s : float, s
        Age (in the stamps' time base) after which setpoints count as stale.
    hover_thrust_n : float or None, N
        Collective thrust of the failsafe, m g of the mass on board (see
        :meth:`set_hover_thrust`); None: the last valid thrust setpoint.
    """

    def __init__(self, controller, setpoint_timeout_s: float,
                 hover_thrust_n: Optional[float] = None):
        self.controller = controller
        self.record = controller.record
        self.setpoint_timeout_ns = int(round(setpoint_timeout_s * 1e9))
        self.hover_thrust_n = hover_thrust_n
        # Load (or compile) the kernel now, on a scratch copy: never inside a tick.
        attitude_step(self.record.copy(), 0, 0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, True, 0,
                      0.0, 0.0, 0.0, True, 0, 0.0)

    @property
    def setpoint_timeout_ns(self) -> int:
        """Setpoints older than this are stale, ns."""
        return int(self.record[0].setpoint_timeout_ns)

    @setpoint_timeout_ns.setter
    def setpoint_timeout_ns(self, value: int) -> None:
        self.record[0].setpoint_timeout_ns = value

    @property
    def hover_thrust_n(self) -> Optional[float]:
        """The failsafe thrust, N, or None (the last valid thrust setpoint)."""
        return float(self.record[0].hover_thrust_n) if self.record[0].has_hover_thrust else None

    @hover_thrust_n.setter
    def hover_thrust_n(self, thrust_n: Optional[float]) -> None:
        self.record[0].has_hover_thrust = thrust_n is not None
        self.record[0].hover_thrust_n = 0.0 if thrust_n is None else float(thrust_n)

    def set_hover_thrust(self, thrust_n: float) -> None:
        """Set the failsafe thrust, N: m_hat g of the newest mass estimate (or nominal)."""
        self.hover_thrust_n = thrust_n

    def step(self, stamp_ns: int, odometry: Odometry, attitude_setpoint: Optional[tuple],
             thrust_setpoint: Optional[tuple]) -> AttitudeOutput:
        """Compute the wrench for one tick (:func:`attitude_step`).

        Parameters
        ----------
        stamp_ns : int
            Time of this tick, ns.
        odometry : tuple
            (position_m, quaternion_xyzw, velocity_body_m_s, body_rates_rad_s)
            as decoded from ``/quad/odom``.
        attitude_setpoint : (stamp_ns, (roll, pitch, yaw) rad) or None
        thrust_setpoint : (stamp_ns, U1 N) or None

        Raises
        ------
        NonFiniteInputError
            A setpoint, the attitude or a rate is NaN or infinite (nothing changed).
        NonFiniteOutputError
            The wrench is not finite (the controller state or the thrust is
            not); the controller is reset, so the next tick starts afresh.
        """
        _, (qx, qy, qz, qw), _, (p, q, r) = odometry
        if attitude_setpoint is None:
            has_attitude, attitude_ns, roll, pitch, yaw = False, 0, 0.0, 0.0, 0.0
        else:
            has_attitude = True
            attitude_ns, (roll, pitch, yaw) = attitude_setpoint
        if thrust_setpoint is None:
            has_thrust, thrust_ns, thrust_n = False, 0, 0.0
        else:
            has_thrust = True
            thrust_ns, thrust_n = thrust_setpoint
        status, failsafe, u1, u2, u3, u4 = attitude_step(
            self.record, 0, stamp_ns, float(qx), float(qy), float(qz), float(qw), float(p),
            float(q), float(r), has_attitude, attitude_ns, float(roll), float(pitch),
            float(yaw), has_thrust, thrust_ns, float(thrust_n))
        if status != STATUS_OK:
            if status == STATUS_NON_FINITE_OUTPUT:
                self.controller.reset()     # a state that is not finite never heals
            raise_for_status(status, 'attitude stage')
        return AttitudeOutput((u1, u2, u3, u4), failsafe)
