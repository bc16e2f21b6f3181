"""Rotor mixer of Eq. (6)-(9), its inverse and rotor-limit saturation.

Pure module (numpy only). The mixer maps squared rotor speeds to the virtual
inputs of Eq. (9), with the design's correction (the paper drops ``l b`` in
the U3 line)::

    U1 = b (O1^2 + O2^2 + O3^2 + O4^2)       collective thrust, N, body +z
    U2 = l b (O4^2 - O2^2)                   roll torque about +x, N m
    U3 = l b (O3^2 - O1^2)                   pitch torque about +y, N m
    U4 = d (-O1^2 + O2^2 - O3^2 + O4^2)      yaw torque about +z, N m

Rotor layout implied by these signs, base_link FLU ("+" configuration, each
rotor on a body axis at distance l from the centre, thrust along +z)::

                 +x (front)
                  [1]  CCW
                   |
    +y (left) [4]--+--[2] -y (right)
              CW   |   CW
                  [3]  CCW
                 -x (back)

* Torque of a thrust ``F`` at ``r = (rx, ry, 0)`` is ``r x (0, 0, F) =
  (ry F, -rx F, 0)``. ``U2 = l (F4 - F2)`` about +x needs rotor 4 at
  ``ry = +l`` (left) and rotor 2 at ``ry = -l`` (right). ``U3 = l (F3 - F1)``
  about +y needs rotor 3 at ``rx = -l`` (back) and rotor 1 at ``rx = +l``
  (front).
* A rotor's drag reaction on the airframe is opposite to its spin. Rotors 1
  and 3 contribute ``-d O^2`` to the yaw torque, so they spin counter-
  clockwise seen from above (angular velocity +z); rotors 2 and 4
  contribute ``+d O^2`` and spin clockwise (-z).

The arithmetic is :mod:`quad_sim.plant.kernel`'s (the plant's held command
is computed there); this module validates and reports.

Saturation: the physical rotors cannot leave ``[omega_min, omega_max]``, so
the inverse-mixed squared speeds are clipped per rotor to
``[omega_min^2, omega_max^2]`` (no re-prioritisation of axes: that is a
controller's allocation policy, not plant physics), and the report gives
which rotors clipped and the achieved wrench next to the requested one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_sim.plant.kernel import clip_speed_sq, forward_mix, inverse_mix


class WrenchCommandError(ValueError):
    """A wrench command has the wrong shape or a non-finite component."""


class MixerParamsError(ValueError):
    """Mixer parameters are not physically valid."""


_WRENCH_NAMES = ('U1 (thrust, N)', 'U2 (roll torque, N m)', 'U3 (pitch torque, N m)',
                 'U4 (yaw torque, N m)')


def readonly_array(values, dtype=float) -> np.ndarray:
    """A copy of ``values`` that cannot be written to (the reports' and snapshots' arrays)."""
    arr = np.array(values, dtype=dtype)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class SaturationReport:
    """Outcome of allocating one wrench command to the four rotors.

    Attributes
    ----------
    requested_wrench : (4,) ndarray
        [U1 N, U2 N m, U3 N m, U4 N m] as commanded, base_link FLU.
    achieved_wrench : (4,) ndarray
        The wrench the clipped rotor speeds produce (Eq. 9).
    rotor_speed_sq_requested_rad2_s2 : (4,) ndarray, rad^2/s^2
        Inverse-mixer result before clipping (may be negative or too large).
    rotor_speeds_rad_s : (4,) ndarray, rad/s
        Commanded rotor speeds after clipping, Omega_1..4.
    saturated_low, saturated_high : (4,) bool ndarray
        Which rotors were clipped to omega_min / omega_max.
    """

    requested_wrench: np.ndarray
    achieved_wrench: np.ndarray
    rotor_speed_sq_requested_rad2_s2: np.ndarray
    rotor_speeds_rad_s: np.ndarray
    saturated_low: np.ndarray
    saturated_high: np.ndarray

    @classmethod
    def of_allocation(cls, values, speed_sq_min: float, speed_sq_max: float) -> 'SaturationReport':
        """The report of one allocation.

        ``values``: (16,) the clipped rotor speeds rad/s, the requested wrench,
        the unclipped squared speeds rad^2/s^2 and the achieved wrench, 4 each
        (the order of the plant kernel's state fields ``command`` ..
        ``achieved_wrench``); ``speed_sq_min/max``: the rotor limits squared.
        """
        v = readonly_array(values)
        requested_sq = v[8:12]
        low, high = requested_sq < speed_sq_min, requested_sq > speed_sq_max
        low.flags.writeable = high.flags.writeable = False
        return cls(v[4:8], v[12:16], requested_sq, v[0:4], low, high)

    @property
    def saturated(self) -> bool:
        """True if any rotor was clipped."""
        return bool(self.saturated_low.any() or self.saturated_high.any())

    @property
    def saturated_rotors(self) -> tuple[int, ...]:
        """1-based numbers of the clipped rotors, e.g. ``(2, 4)``."""
        return tuple(int(i) + 1 for i in np.flatnonzero(self.saturated_low | self.saturated_high))

    def describe(self) -> str:
        """One log line: which rotors hit which limit, and the wrench asked and got."""
        low = [i + 1 for i in np.flatnonzero(self.saturated_low)]
        high = [i + 1 for i in np.flatnonzero(self.saturated_high)]
        limits = '; '.join(part for part in (
            f'rotor {", ".join(map(str, low))} at the minimum speed' if low else '',
            f'rotor {", ".join(map(str, high))} at the maximum speed' if high else '') if part)
        asked, got = self.requested_wrench, self.achieved_wrench
        return (f'rotor saturation: {limits}; asked U1 {asked[0]:.1f} N, U2 {asked[1]:.2f}, '
                f'U3 {asked[2]:.2f}, U4 {asked[3]:.2f} N m; got U1 {got[0]:.1f} N, '
                f'U2 {got[1]:.2f}, U3 {got[2]:.2f}, U4 {got[3]:.2f} N m')

    @property
    def wrench_error(self) -> np.ndarray:
        """achieved - requested, (4,) [N, N m, N m, N m]."""
        return self.achieved_wrench - self.requested_wrench


def mixer_matrix(arm_length_m: float, thrust_coeff_n_s2: float,
                 drag_torque_coeff_n_m_s2: float) -> np.ndarray:
    """Matrix ``A`` with ``U = A @ Omega^2`` (Eq. 9 as corrected), shape (4, 4)."""
    b, lb, d = thrust_coeff_n_s2, arm_length_m * thrust_coeff_n_s2, drag_torque_coeff_n_m_s2
    return np.array([[b, b, b, b],
                     [0.0, -lb, 0.0, lb],
                     [-lb, 0.0, lb, 0.0],
                     [-d, d, -d, d]])


class Mixer:
    """Eq. (9) mixer with closed-form inverse and per-rotor clipping.

    Parameters
    ----------
    arm_length_m : float, m
        l.
    thrust_coeff_n_s2 : float, N s^2
        b.
    drag_torque_coeff_n_m_s2 : float, N m s^2
        d.
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float, rad/s
        Rotor speed limits, 0 <= min < max.
    """

    def __init__(self, arm_length_m: float, thrust_coeff_n_s2: float,
                 drag_torque_coeff_n_m_s2: float, rotor_speed_min_rad_s: float,
                 rotor_speed_max_rad_s: float):
        values = dict(arm_length_m=arm_length_m, thrust_coeff_n_s2=thrust_coeff_n_s2,
                      drag_torque_coeff_n_m_s2=drag_torque_coeff_n_m_s2,
                      rotor_speed_min_rad_s=rotor_speed_min_rad_s,
                      rotor_speed_max_rad_s=rotor_speed_max_rad_s)
        for name, v in values.items():
            if not math.isfinite(v):
                raise MixerParamsError(f'{name} must be finite, got {v!r}')
        for name in ('arm_length_m', 'thrust_coeff_n_s2', 'drag_torque_coeff_n_m_s2'):
            if values[name] <= 0:
                raise MixerParamsError(f'{name} must be > 0, got {values[name]!r}')
        if not 0 <= rotor_speed_min_rad_s < rotor_speed_max_rad_s:
            raise MixerParamsError(
                f'need 0 <= rotor_speed_min_rad_s < rotor_speed_max_rad_s, got '
                f'{rotor_speed_min_rad_s!r}, {rotor_speed_max_rad_s!r}')
        self.arm_length_m = float(arm_length_m)
        self.thrust_coeff_n_s2 = float(thrust_coeff_n_s2)
        self.drag_torque_coeff_n_m_s2 = float(drag_torque_coeff_n_m_s2)
        self.rotor_speed_min_rad_s = float(rotor_speed_min_rad_s)
        self.rotor_speed_max_rad_s = float(rotor_speed_max_rad_s)
        self._coefficients = (self.thrust_coeff_n_s2,
                              self.arm_length_m * self.thrust_coeff_n_s2,
                              self.drag_torque_coeff_n_m_s2)

    @classmethod
    def from_vehicle(cls, vehicle) -> 'Mixer':
        """Build from a :class:`quad_common.config.VehicleParams`."""
        return cls(vehicle.arm_length_m, vehicle.thrust_coeff_n_s2,
                   vehicle.drag_torque_coeff_n_m_s2, vehicle.rotor_speed_min_rad_s,
                   vehicle.rotor_speed_max_rad_s)

    @property
    def matrix(self) -> np.ndarray:
        """``A`` with ``U = A @ Omega^2``, (4, 4)."""
        return mixer_matrix(self.arm_length_m, self.thrust_coeff_n_s2,
                            self.drag_torque_coeff_n_m_s2)

    # -- forward, Eq. (9) --------------------------------------------------
    def wrench_from_rotor_speeds_sq(self, rotor_speed_sq_rad2_s2) -> np.ndarray:
        """Eq. (9): squared rotor speeds (4,) rad^2/s^2 -> [U1 N, U2, U3, U4 N m]."""
        s = wrench_values(rotor_speed_sq_rad2_s2, 'rotor_speed_sq_rad2_s2')
        return np.array(forward_mix(*self._coefficients, *s))

    def wrench_from_rotor_speeds(self, rotor_speeds_rad_s) -> np.ndarray:
        """Eq. (9): rotor speeds (4,) rad/s -> [U1 N, U2, U3, U4 N m]."""
        w = wrench_values(rotor_speeds_rad_s, 'rotor_speeds_rad_s')
        return np.array(forward_mix(*self._coefficients, *(v * v for v in w)))

    # -- inverse -------------------------------------------------------------
    def rotor_speeds_sq_from_wrench(self, wrench) -> np.ndarray:
        """Inverse of Eq. (9), unclipped: wrench (4,) -> Omega^2 (4,) rad^2/s^2."""
        u = wrench_values(wrench, 'wrench')
        return np.array(inverse_mix(*self._coefficients, *u))

    def allocate(self, wrench) -> SaturationReport:
        """Inverse-mix a wrench and clip each rotor to its speed limits.

        Parameters
        ----------
        wrench : (4,) array_like
            [U1 N, U2 N m, U3 N m, U4 N m] in base_link FLU.

        Returns
        -------
        SaturationReport
            Clipped rotor speeds, which rotors clipped, achieved vs requested.

        Raises
        ------
        WrenchCommandError
            Wrong shape or a non-finite component (named in the message).
        """
        u = wrench_values(wrench, 'wrench')
        req = inverse_mix(*self._coefficients, *u)
        lo, hi = self.rotor_speed_min_rad_s ** 2, self.rotor_speed_max_rad_s ** 2
        clipped = [clip_speed_sq(s, lo, hi) for s in req]
        return SaturationReport.of_allocation(
            [math.sqrt(s) for s in clipped] + u + list(req)
            + list(forward_mix(*self._coefficients, *clipped)), lo, hi)


def wrench_values(value, name: str) -> list[float]:
    """``value`` as 4 finite floats; WrenchCommandError naming the first bad one."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (4,):
        raise WrenchCommandError(f'{name} must have shape (4,), got {arr.shape}')
    out = arr.tolist()
    for i, v in enumerate(out):
        if not math.isfinite(v):
            label = _WRENCH_NAMES[i] if name == 'wrench' else f'rotor {i + 1}'
            raise WrenchCommandError(f'{name}[{i}] {label} is not finite: {v!r}')
    return out
