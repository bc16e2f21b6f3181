"""The vehicle state the controllers and the estimator are handed each tick. Pure.

What a node decodes from ``/quad/odom`` and what the engines give the same
stages: one :class:`Odometry`, with units in its field names, instead of a
bare tuple whose order each reader must know.
"""

from __future__ import annotations

from typing import NamedTuple


class Odometry(NamedTuple):
    """One decoded odometry sample (a tuple: unpacks as the four parts in this order).

    Attributes
    ----------
    position_m : (x, y, z) m, ``world`` (ENU)
    quaternion_xyzw : unit quaternion, ``base_link`` to ``world``
    velocity_body_m_s : (u, v, w) m/s, ``base_link``
    body_rates_rad_s : (p, q, r) rad/s, ``base_link``
    """

    position_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    velocity_body_m_s: tuple[float, float, float]
    body_rates_rad_s: tuple[float, float, float]
