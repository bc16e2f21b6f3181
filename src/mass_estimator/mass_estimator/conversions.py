"""Message <-> plain-number conversions specific to the mass estimator.

The contract conversions live once in :mod:`quad_common.conversions` (the
odometry goes through ``odometry_from_msg`` unchanged, so the stage gets
exactly the tuple the offline engine passes); this module adds the position
controller's altitude terms, the stamped wrench command and the
estimator's two outputs. Every ``*_from_msg`` function validates what it
reads and raises :class:`~quad_common.conversions.InvalidMessage` naming the
field and value.
"""

from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped, WrenchStamped

from quad_common.conversions import (InvalidMessage, inertia_bytes, received_stamp_ns,
                                     require_finite, require_frame, require_within,
                                     vector3_bytes, vector3_from_msg, wrench_command_from_msg)
from quad_common.limits import MAX_ABS_ALTITUDE_TERM, InputLimits
from quad_common.topics import BODY_FRAME, WORLD_FRAME

from mass_estimator.config import MassEstimate
from mass_estimator.stage import AltitudeTermsSample


def altitude_terms_from_msg(msg: Vector3Stamped,
                            max_abs_term: float = MAX_ABS_ALTITUDE_TERM) -> AltitudeTermsSample:
    """Validated (z8, B_z, z7) of the position controller (x, y, z of the vector).

    Each must be finite and within +-``max_abs_term`` (m/s, m/s^2, m): the
    overflow guard of :data:`quad_common.limits.MAX_ABS_ALTITUDE_TERM`.
    """
    terms = vector3_from_msg(msg, (WORLD_FRAME,))
    require_within('vector', terms, max_abs_term, '(z8 m/s, B_z m/s^2, z7 m)')
    z8, bracket, z7 = terms
    return AltitudeTermsSample(received_stamp_ns(msg.header.stamp), z8, bracket, z7)


def wrench_command_with_stamp_from_msg(msg: WrenchStamped,
                                       limits: InputLimits | None = None) -> tuple:
    """(stamp_ns, (U1 N, U2, U3, U4 N m)) of a validated ``/quad/wrench_cmd``.

    Force (0, 0, U1) in ``base_link``, U1 and the torques within ``limits``
    (see ``quad_common.conversions.wrench_command_from_msg``).
    """
    return received_stamp_ns(msg.header.stamp), wrench_command_from_msg(msg, limits)


def mass_estimate_bytes(time_ns: int, estimate: MassEstimate) -> bytes:
    """``/quad/mass_estimate``: m_hat in ``inertia.m``, kg, ``base_link``."""
    return inertia_bytes(time_ns, BODY_FRAME, estimate.mass_kg)


def status_bytes(time_ns: int, estimate: MassEstimate) -> bytes:
    """``/quad/mass_estimator/status``: x = valid (1 or 0), y = std, kg, z = rate, kg/s.

    ``y`` is NaN when the method has no uncertainty (the Lyapunov law).
    """
    return vector3_bytes(time_ns, BODY_FRAME, (1.0 if estimate.valid else 0.0,
                                             estimate.std_kg, estimate.rate_kg_s))


def status_from_msg(msg: Vector3Stamped) -> MassEstimate:
    """Validated (valid, std, rate) of a status message; ``mass_kg`` is NaN (not carried).

    ``std`` may be NaN (no uncertainty); valid and rate must be finite.
    """
    require_frame('header.frame_id', msg.header.frame_id, (BODY_FRAME,))
    valid, rate = require_finite('vector.x/z', (msg.vector.x, msg.vector.z))
    if valid not in (0.0, 1.0):
        raise InvalidMessage(f'vector.x is {valid} (the valid flag must be 0 or 1)')
    return MassEstimate(float('nan'), valid == 1.0, msg.vector.y, rate)
