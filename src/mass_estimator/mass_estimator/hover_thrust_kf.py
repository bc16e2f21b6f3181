"""Hover-thrust Kalman filter: a mass estimator that needs no controller internals.

Pure (no rclpy), in the spirit of PX4's ``mc_hover_thrust_estimator``
(``ZeroOrderHoverThrustEkf``): a one-state filter with a random-walk model,
innovation test-ratio gating, and a variance boost when the innovations stay
one-sided (a sudden change). PX4 estimates the normalised hover thrust from
a_z = g T / T_hover - g, which is nonlinear in its state; here the state is
the inverse mass, which makes the measurement linear:

    state        x = 1 / m                                      (1/kg)
    measurement  y = a_z + g = H x + v,   v ~ N(0, R)            (m/s^2)
    H            = mean over the period of U1 cos(phi) cos(theta) - K_dz v_z   (N)

(Eq. 13 with D = 0). a_z is the world vertical acceleration from
differencing the world vertical velocity over the estimator period; H uses
the wrench commands that acted over that same period (the previous ones,
docs/design.md section 4), averaged with :class:`VerticalThrustAverager`.

Per step:

1. predict: P += q dt, capped at the prior variance (a long time on the
   ground cannot make P arbitrarily large);
2. learn only when airborne (altitude above ground + clearance at both ends
   of the period) and when the vertical thrust exceeds
   ``min_thrust_fraction`` of the airframe weight: on the ground the contact
   force, not the thrust, sets a_z, and the model does not hold;
3. innovation r = y - H x, S = H^2 P + R, test ratio
   beta = r^2 / (gate^2 S). If beta <= 1 the update is fused
   (K = P H / S, x += K r, P = (1 - K H) P, x projected onto the mass
   bounds); otherwise the measurement is rejected as an outlier;
4. the signed ratio sign(r) min(beta, 1) is low-passed; while its magnitude
   exceeds ``offset_ratio_threshold`` the innovations are consistently
   one-sided (the mass changed, e.g. an airdrop), and P is inflated by
   ``variance_boost`` times the normal process noise per step, so that the
   gain grows and the filter re-converges within a few tenths of a second
   instead of the slow random-walk bandwidth. A lone outlier moves the
   filtered ratio by at most dt / tau and triggers nothing.

A vertical force disturbance is, in hover, indistinguishable from a mass
change (both scale y at fixed H); the filter attributes it to the mass.

``valid`` is True once at least one measurement has been fused and the
relative one-sigma std(m) / m = sqrt(P) / x is below ``valid_rel_std``.

The step is compiled (:func:`mass_estimator.kernel.kalman_update`, which the
stage's :func:`~mass_estimator.kernel.kalman_step` and the batch engine run,
and the period sum of :func:`~mass_estimator.kernel.estimator_add_wrench`);
this module configures its record and gives the filter alone a Python face.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mass_estimator import kernel
from mass_estimator.config import (HoverThrustKfParams, MassBounds, MassEstimate,
                                   checked_initial_mass_kg, checked_period_s)

__all__ = ['HoverThrustKalmanFilter', 'KfStatus', 'VerticalThrustAverager']


class VerticalThrustAverager:
    """Mean of U1 cos(phi) cos(theta) over the wrench commands of one period.

    The stage's running sum (:data:`~mass_estimator.kernel.THRUST_WINDOW`)
    on its own, for a caller that pairs commands and attitudes itself.
    """

    __slots__ = ('_window',)

    def __init__(self) -> None:
        self._window = kernel.new_records(1, kernel.THRUST_WINDOW)

    def add(self, thrust_n: float, roll_rad: float, pitch_rad: float) -> None:
        """Accumulate one command: U1 (N) and the ZYX roll, pitch (rad)."""
        kernel.vertical_thrust_add(self._window, 0, float(thrust_n), float(roll_rad),
                                   float(pitch_rad))

    def take_mean(self) -> float | None:
        """Mean vertical thrust, N (None if nothing was added); resets."""
        has_mean, mean = kernel.vertical_thrust_take_mean(self._window, 0)
        return mean if has_mean else None


class KfStatus(NamedTuple):
    """Diagnostics of the last step.

    Attributes
    ----------
    learning : bool
        The measurement was eligible (airborne, enough thrust).
    fused : bool
        It passed the gate and was fused.
    innovation_m_s2 : float
    test_ratio : float
    offset_ratio_lpf : float
        Low-passed signed test ratio.
    boosting : bool
        The variance was inflated (sustained offset).
    fused_count, rejected_count : int
    """

    learning: bool
    fused: bool
    innovation_m_s2: float
    test_ratio: float
    offset_ratio_lpf: float
    boosting: bool
    fused_count: int
    rejected_count: int

    @classmethod
    def of(cls, record: np.ndarray) -> 'KfStatus':
        """The diagnostics held in a one-row ESTIMATOR record."""
        s = record['state']['kalman'][0]
        return cls(bool(s['learning']), bool(s['fused']), float(s['innovation_m_s2']),
                   float(s['test_ratio']), float(s['offset_ratio_lpf']), bool(s['boosting']),
                   int(s['fused_count']), int(s['rejected_count']))


class HoverThrustKalmanFilter:
    """One-state Kalman filter on 1/m with gating and offset boost: a view of its record.

    Parameters
    ----------
    params : HoverThrustKfParams
    bounds : MassBounds
        Projection interval of the mass, kg (also used for the minimum
        thrust test: ``min_thrust_fraction`` mass_min_kg g).
    initial_mass_kg : float or None, kg
        Prior mean (default: the airframe mass).
    gravity_m_s2 : float, m/s^2
    dt_s : float, s
        Estimator period (default 0.01 = 100 Hz); the velocity difference
        spans it.

    Attributes
    ----------
    record : ndarray of :data:`~mass_estimator.kernel.ESTIMATOR`, one row
        Parameters and state, stepped by the kernels.
    """

    def __init__(self, params: HoverThrustKfParams | None = None,
                 bounds: MassBounds | None = None, initial_mass_kg: float | None = None,
                 gravity_m_s2: float = 9.81, dt_s: float = 0.01):
        self.params = p = (params or HoverThrustKfParams()).validate()
        self.bounds = bounds = (bounds or MassBounds()).validate()
        self.dt_s = dt_s = checked_period_s(dt_s)
        if not (math.isfinite(gravity_m_s2) and gravity_m_s2 > 0.0):
            raise ValueError(f'gravity_m_s2 must be > 0, got {gravity_m_s2!r}')
        self.gravity_m_s2 = float(gravity_m_s2)
        x = 1.0 / checked_initial_mass_kg(initial_mass_kg, bounds)
        variance = p.initial_std_inv_kg ** 2
        self.record = record = kernel.new_records(1)
        kernel.fill_section(record['params'], method=kernel.METHOD_KALMAN, dt_s=dt_s)
        kernel.fill_section(
            record['params']['kalman'],
            inv_mass_min=1.0 / bounds.mass_max_kg, inv_mass_max=1.0 / bounds.mass_min_kg,
            variance_max=variance, process_variance=p.process_noise_inv_kg_sqrt_s ** 2 * dt_s,
            measurement_variance=p.accel_noise_std_m_s2 ** 2,
            gate_squared=p.innovation_gate_sigma ** 2,
            offset_alpha=dt_s / (p.offset_filter_tau_s + dt_s),
            offset_ratio_threshold=p.offset_ratio_threshold, variance_boost=p.variance_boost,
            thrust_floor_n=p.min_thrust_fraction * bounds.mass_min_kg * gravity_m_s2,
            learn_altitude_m=p.ground_altitude_m + p.ground_clearance_m,
            gravity_m_s2=gravity_m_s2, vertical_drag_n_s_m=p.vertical_drag_n_s_m,
            valid_rel_std=p.valid_rel_std)
        kernel.fill_section(record['state']['kalman'], inv_mass=x, variance=variance)
        kernel.fill_section(record['state']['estimate'], mass_kg=1.0 / x, valid=False,
                            std_kg=math.sqrt(variance) / (x * x), rate_kg_s=0.0)

    @classmethod
    def from_vehicle(cls, vehicle, params: HoverThrustKfParams | None = None,
                     initial_mass_kg: float | None = None,
                     dt_s: float = 0.01) -> 'HoverThrustKalmanFilter':
        """Bounds and g from a ``quad_common.config.VehicleParams``."""
        return cls(params, MassBounds.from_vehicle(vehicle), initial_mass_kg,
                   vehicle.gravity_m_s2, dt_s)

    @property
    def mass_kg(self) -> float:
        """Current estimate 1 / x, kg."""
        return float(self.record['state']['estimate']['mass_kg'][0])

    @property
    def std_kg(self) -> float:
        """One-sigma of the mass, kg (first order: sqrt(P) / x^2)."""
        return float(self.record['state']['estimate']['std_kg'][0])

    @property
    def status(self) -> KfStatus:
        """Diagnostics of the last step."""
        return KfStatus.of(self.record)

    def update(self, vertical_velocity_m_s: float, vertical_thrust_n: float | None,
               altitude_m: float) -> MassEstimate:
        """One estimator period.

        Parameters
        ----------
        vertical_velocity_m_s : float, m/s, world z
            Vertical velocity now (differenced with the previous call's).
        vertical_thrust_n : float or None, N
            Mean of U1 cos(phi) cos(theta) over the period since the previous
            call (the commands that produced this velocity change); None if
            no command was applied (then nothing is learnt).
        altitude_m : float, m, world z
            Altitude now.

        Returns
        -------
        MassEstimate

        Raises
        ------
        ValueError
            A non-finite input (the state is left as it was).
        """
        has_thrust = vertical_thrust_n is not None
        out = kernel.kalman_update(self.record, 0, float(vertical_velocity_m_s), has_thrust,
                                   float(vertical_thrust_n) if has_thrust else 0.0,
                                   float(altitude_m))
        return kernel.checked_estimate(out)
