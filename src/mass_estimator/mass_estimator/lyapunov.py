"""The paper's Lyapunov adaptive mass law (section 4, Eq. 30-34).

Pure (no rclpy). Continuous law::

    m_hat_dot = a + gamma * z8 * B_z                                   (Eq. 34)

with z8 the altitude rate error and B_z the bracket of Eq. (32), both from
the integral backstepping controller (``AltitudeTerms`` of
``ib_position_controller.backstepping``), a the known mass rate (Eq. 33) and
gamma > 0 (the paper has gamma = 1).

Sign derivation
---------------
Plant (Eq. 13): m zddot = c U1 - m g + D, with c = cos(phi) cos(theta).
Control (Eq. 32): c U1 = m_hat B_z - D_hat. With m_tilde = m_hat - m and
D_tilde = D_hat - D this gives zddot = B_z - g + (m_tilde B_z - D_tilde) / m.
The backstepping errors obey z7_dot = z8 - c7 z7 - sigma p7 and
z8_dot = zddot_d + c7 z7_dot + sigma z7 - zddot, and B_z was built so that
with zddot = B_z - g, z8_dot = -z7 - c8 z8 (Eq. 23). Hence

    z8_dot = -z7 - c8 z8 - m_tilde B_z / m + D_tilde / m.

For V = z7^2/2 + z8^2/2 + sigma p7^2/2 + D_tilde^2/(2 m zeta)
        + m_tilde^2/(2 m gamma)                                    (Eq. 30)

    V_dot = -c7 z7^2 - c8 z8^2
            + (D_tilde / m) (z8 + D_hat_dot / zeta)
            + (m_tilde / m) (m_tilde_dot / gamma - z8 B_z),

and m_tilde_dot = m_hat_dot - a (Eq. 33). Both brackets vanish with
D_hat_dot = -zeta z8 (Eq. 27) and m_hat_dot = a + gamma z8 B_z: the plus
sign. Physically: a vehicle that sinks below its reference has z8 > 0
(z7 > 0, zdot < 0), and B_z ~ g > 0, so m_hat grows, as it must when the
thrust was too small. (The test suite checks the cancellation numerically.)

In hover B_z ~ g, so m_hat and D_hat_z both integrate z8 and share a vertical
force error between them in the ratio gamma g^2 : zeta_z; a vertical force
disturbance is indistinguishable from a mass change in hover, and keeping
zeta_z << gamma g^2 leaves the mass estimate with the larger share.

Discrete form
-------------
One forward-Euler step per estimator period dt with the z8 and B_z of the
position controller's previous due tick (docs/design.md section 4: the estimator
computes m_hat_k before the controller computes at tick k), then projection
onto [airframe mass, maximum take-off mass]. Projection of an Euler step is
the discrete form of the usual projection operator: it keeps m_tilde^2 from
growing when the true mass is inside the interval.

Validity
--------
``valid`` is True once the vehicle has been airborne (altitude above
``airborne_altitude_m``) for ``settle_time_s`` and the low-passed
|m_hat_dot| is below ``settled_rate_kg_s``; it drops again while the estimate
is moving fast (e.g. right after an airdrop) or on the ground. On the ground
the law still runs, as in the paper: with the vehicle held down z8 > 0 and
m_hat rises until the thrust lifts it off.

Limits of the law: Eq. (34) assumes the thrust of Eq. (32) is applied. While
the controller's thrust saturates it is not, and m_hat keeps integrating
z8 B_z; the projection onto the mass range bounds that wind-up (the contract
topic carries only z7, z8, B_z, no saturation flag).

The step is compiled (:func:`mass_estimator.kernel.lyapunov_step`, which
the stage and the batch engine run); this module configures its record and
gives the law alone a Python face.
"""

from __future__ import annotations

import math

from mass_estimator import kernel
from mass_estimator.config import (LyapunovMassParams, MassBounds, MassEstimate,
                                   checked_initial_mass_kg, checked_period_s)

__all__ = ['LyapunovMassEstimator']


class LyapunovMassEstimator:
    """Discrete Eq. (34) with projection and a validity flag: a view of its record.

    Parameters
    ----------
    params : LyapunovMassParams
    bounds : MassBounds
        Projection interval, kg.
    initial_mass_kg : float or None, kg
        m_hat at start (default: the lower bound, the airframe mass, as in
        the paper's constant-mass experiment).
    dt_s : float, s
        Estimator period (default 0.01 = 100 Hz).

    Attributes
    ----------
    record : ndarray of :data:`~mass_estimator.kernel.ESTIMATOR`, one row
        Parameters and state, stepped by the kernels.
    """

    def __init__(self, params: LyapunovMassParams | None = None,
                 bounds: MassBounds | None = None,
                 initial_mass_kg: float | None = None, dt_s: float = 0.01):
        self.params = p = (params or LyapunovMassParams()).validate()
        self.bounds = bounds = (bounds or MassBounds()).validate()
        self.dt_s = dt_s = checked_period_s(dt_s)
        initial = checked_initial_mass_kg(initial_mass_kg, bounds)
        self.record = record = kernel.new_records(1)
        kernel.fill_section(record['params'], method=kernel.METHOD_LYAPUNOV, dt_s=dt_s)
        kernel.fill_section(record['params']['lyapunov'], mass_min_kg=bounds.mass_min_kg,
                            mass_max_kg=bounds.mass_max_kg, gamma=p.gamma,
                            known_mass_rate_kg_s=p.known_mass_rate_kg_s,
                            rate_alpha=dt_s / (p.rate_filter_tau_s + dt_s),
                            airborne_altitude_m=p.airborne_altitude_m,
                            settle_time_s=p.settle_time_s, settled_rate_kg_s=p.settled_rate_kg_s)
        record['state']['lyapunov']['mass_kg'] = initial
        kernel.fill_section(record['state']['estimate'], mass_kg=initial, valid=False,
                            std_kg=math.nan, rate_kg_s=0.0)

    @classmethod
    def from_vehicle(cls, vehicle, params: LyapunovMassParams | None = None,
                     initial_mass_kg: float | None = None,
                     dt_s: float = 0.01) -> 'LyapunovMassEstimator':
        """Bounds from a ``quad_common.config.VehicleParams``."""
        return cls(params, MassBounds.from_vehicle(vehicle), initial_mass_kg, dt_s)

    @property
    def mass_kg(self) -> float:
        """Current m_hat, kg."""
        return float(self.record['state']['estimate']['mass_kg'][0])

    def update(self, z8_m_s: float | None, bracket_z_m_s2: float | None,
               altitude_m: float, mass_rate_kg_s: float | None = None) -> MassEstimate:
        """Advance Eq. (34) by one period.

        Parameters
        ----------
        z8_m_s : float or None, m/s
            z8 of the controller's previous due tick; None before the
            controller has run (m_hat then only follows the known rate a).
        bracket_z_m_s2 : float or None, m/s^2
            B_z of Eq. (32) from the same tick (includes + g).
        altitude_m : float, m, world z
            Current altitude, for the validity flag only.
        mass_rate_kg_s : float or None, kg/s
            Known mass rate a for this step (default: the configured one).

        Returns
        -------
        MassEstimate
            m_hat after the step, projected; ``std_kg`` is NaN.

        Raises
        ------
        ValueError
            A non-finite mass rate (the state is left as it was).
        """
        a = self.params.known_mass_rate_kg_s if mass_rate_kg_s is None else mass_rate_kg_s
        has_terms = z8_m_s is not None and bracket_z_m_s2 is not None
        # Terms stamped with the tick itself: never too old.
        out = kernel.lyapunov_step(self.record, 0, 0, float(altitude_m), has_terms, 0,
                                   float(z8_m_s) if has_terms else 0.0,
                                   float(bracket_z_m_s2) if has_terms else 0.0, float(a))
        return kernel.checked_estimate(out)
