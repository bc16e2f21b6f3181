"""Integral backstepping position control with adaptive disturbance estimates.

The paper's translational loop, section 3.2 (Eq. 13-29) with the mass
estimate of section 4 (Eq. 32): its gains and limits (validated
dataclasses) and the controller object. The per-tick arithmetic described
below is compiled, once, in :mod:`ib_position_controller.kernel`
(``_ib_axis``, ``_attitude_from_accel``, ``_control``); the objects here
hold its parameter and state row. No rclpy, no messages.

Conventions (docs/design.md section 2): world ENU (z up, gravity along -z), body
FLU, ZYX Euler angles (roll phi, pitch theta, yaw psi), R = Rz(psi) Ry(theta)
Rx(phi). The thrust U1 acts along the body z axis, so its world direction is
R e3 = (c(psi) s(theta) c(phi) + s(psi) s(phi),
        s(psi) s(theta) c(phi) - c(psi) s(phi),
        c(theta) c(phi))                                   (Eq. 3, 10, 11)

Altitude (Eq. 16-18, 27, 32)::

    z7 = z_d - z                      p7 = integral of z7 dt
    alpha7 = zdot_d + c7 z7 + sigma_z p7
    z8 = alpha7 - zdot
    B_z = z7 (-c7^2 + sigma_z + 1) + z8 (c7 + c8) - c7 sigma_z p7 + zddot_d + g
    U1 = m_hat / (cos(phi) cos(theta)) * (B_z - D_hat_z / m_hat)
    D_hat_z_dot = -zeta_z z8

``B_z`` is "the bracket" of Eq. (32); the Lyapunov mass law (Eq. 34,
``mass_estimator.lyapunov``) needs it together with z8, so both are part of
the output. The horizontal axes (Eq. 28-29) have the same structure with
(z9, z10, p9, c9, c10, sigma_x, zeta_x) for x and (z11, z12, p11, c11, c12,
sigma_y, zeta_y) for y, without the ``+ g``: their brackets are the desired
horizontal accelerations a_x = B_x - D_hat_x / m_hat, a_y likewise.

From accelerations to attitude and thrust (the inversion of Eq. 11)
-------------------------------------------------------------------
Eq. (29) writes the horizontal inputs as Ux = m a_x / U1, Uy = m a_y / U1,
i.e. the horizontal components of the unit thrust direction R e3. Instead of
solving the two trigonometric equations for (phi, theta) separately, the
desired thrust *vector* f = m_hat (a_x, a_y, a_z + g) is formed and
:func:`thrust_accel_to_attitude` returns the roll and pitch that point R e3
along f for the given yaw, exactly (no small-angle approximation). The tilt
is limited keeping the vertical component (altitude has priority), then the
magnitude is limited to the thrust range, again keeping the vertical
component first. The collective thrust follows Eq. (32): the vertical
component f_z divided by cos(phi) cos(theta) of the *measured* attitude, so
the vertical force is right even while the attitude loop is still turning;
when the attitude has reached the setpoint this equals |f|.

The PID baseline (:mod:`ib_position_controller.pid_position`) uses the same
conversion function; it lives in the kernel only, once.

Singularities: 1 / (cos(phi) cos(theta)) is evaluated with the cosine
floored at cos(tilt_max_rad) (never divides by ~0 when the vehicle is
tilted or upside down); 1 / U1 in Ux, Uy is avoided by reporting the
components of the unit thrust direction (level when |f| ~ 0).

Anti-windup: the integrals p7, p9, p11 are clamped to a configured bound,
integrated only while the position error is inside a configured band, and
not integrated while the output saturates in the direction the integration
would push (conditional integration); the saturation freeze also applies to
the adaptive disturbance estimates, which are projected onto a configured
box |D_hat| <= bound. Sign convention: D_hat estimates the external force D
of Eq. (13) itself (a push towards +x gives D_hat_x > 0), and the control
subtracts it.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from quad_common.config import ConfigError
from quad_common.param_spec import check_fields, from_mapping, nonnegative, param, positive

from ib_position_controller import kernel

__all__ = [
    'AltitudeTerms',
    'BacksteppingGains',
    'CompiledController',
    'ConversionParams',
    'CoreFault',
    'IntegralBacksteppingController',
    'PositionCommand',
    'ThrustAttitude',
    'thrust_accel_to_attitude',
    'thrust_direction_world',
]


# ---------------------------------------------------------------------------
# Conversion of a desired thrust acceleration to attitude + collective thrust
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ConversionParams:
    """Limits of the acceleration -> (roll, pitch, U1) conversion.

    Attributes
    ----------
    gravity_m_s2 : float, m/s^2
        g, along world -z.
    tilt_max_rad : float, rad
        Largest angle between body z and world z that is commanded; also the
        floor of the tilt compensation 1 / (cos(phi) cos(theta)) of Eq. (32).
        Default 30 degrees.
    thrust_min_n, thrust_max_n : float, N
        Collective thrust range. Default [0, 490.2] (the vehicle's four
        rotors at full speed, ``VehicleParams.max_thrust_n``).
    """

    gravity_m_s2: float = param(9.81, 'm/s^2', 'g, along world -z', min_value=0.0,
                                min_exclusive=True)
    tilt_max_rad: float = param(math.radians(30.0), 'rad', 'largest commanded tilt of body z '
                                'from world z (also floors the 1 / cos(phi) cos(theta) of '
                                'Eq. 32)', min_value=0.0, max_value=math.radians(80.0),
                                min_exclusive=True, max_exclusive=True)
    thrust_min_n: float = param(0.0, 'N', 'lowest collective thrust commanded', min_value=0.0)
    thrust_max_n: float = param(490.2, 'N', 'highest collective thrust commanded',
                                min_value=0.0, min_exclusive=True)

    def validate(self, source: str = 'ConversionParams') -> 'ConversionParams':
        """Check ranges and thrust_min_n < thrust_max_n; raise ConfigError naming the key."""
        check_fields(self, source)
        if self.thrust_min_n >= self.thrust_max_n:
            raise ConfigError(source, 'thrust_min_n', f'is {self.thrust_min_n!r}; must be '
                              f'below thrust_max_n ({self.thrust_max_n})')
        return self

    @classmethod
    def from_vehicle(cls, vehicle, mapping: Mapping[str, Any] | None = None,
                     source: str = 'conversion') -> 'ConversionParams':
        """Defaults from a ``quad_common.config.VehicleParams``, then ``mapping``.

        Takes g and the thrust ceiling (all rotors at full speed) from the
        vehicle; ``mapping`` may still override any key (e.g. a lower
        ``thrust_max_n`` to keep torque authority).
        """
        base = cls(gravity_m_s2=vehicle.gravity_m_s2, thrust_max_n=vehicle.max_thrust_n)
        return from_mapping(cls, mapping, source, base=base)

    def fill(self, record) -> None:
        """Write these limits into a :data:`~ib_position_controller.kernel.CONVERSION` record."""
        record.gravity_m_s2 = self.gravity_m_s2
        record.thrust_min_n = self.thrust_min_n
        record.thrust_max_n = self.thrust_max_n
        record.tan_tilt_max = math.tan(self.tilt_max_rad)
        record.cos_tilt_max = math.cos(self.tilt_max_rad)


class ThrustAttitude(NamedTuple):
    """Result of :func:`thrust_accel_to_attitude`.

    Attributes
    ----------
    roll_rad, pitch_rad : float, rad
        Desired ZYX roll and pitch that point body z along the (limited)
        thrust vector for the given yaw.
    thrust_n : float, N
        Collective thrust U1, within the thrust range.
    direction : (3,) tuple, world, unitless
        Unit thrust direction R e3 of the setpoint attitude; (Ux, Uy) of
        Eq. (11) are its first two components.
    force_n : (3,) tuple, N, world
        The thrust vector after tilt and magnitude limiting.
    tilt_limited : bool
        The horizontal part was reduced by the tilt limit or by the thrust
        ceiling (vertical priority).
    thrust_saturation : int
        +1 if the vertical demand (or the tilt-compensated U1) hit the thrust
        ceiling, -1 if it asked for less than the floor (including any
        downward force), else 0.
    """

    roll_rad: float
    pitch_rad: float
    thrust_n: float
    direction: tuple
    force_n: tuple
    tilt_limited: bool
    thrust_saturation: int


def thrust_direction_world(roll_rad: float, pitch_rad: float,
                           yaw_rad: float) -> tuple[float, float, float]:
    """World direction of body z, R e3, for ZYX Euler angles (Eq. 3, 10).

    Returns
    -------
    (3,) tuple, unitless, world
        (c(psi) s(theta) c(phi) + s(psi) s(phi),
         s(psi) s(theta) c(phi) - c(psi) s(phi),
         c(theta) c(phi)).
    """
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


def thrust_accel_to_attitude(thrust_accel_m_s2: Sequence[float], mass_kg: float,
                             yaw_rad: float, params: ConversionParams,
                             cos_tilt_now: float | None = None) -> ThrustAttitude:
    """Invert Eq. (11): desired thrust acceleration -> roll, pitch and U1.

    Parameters
    ----------
    thrust_accel_m_s2 : (3,) sequence, m/s^2, world
        The acceleration the thrust alone must give, (a_x, a_y, a_z + g):
        the desired acceleration plus gravity compensation, already
        including any disturbance compensation (- D_hat / m_hat).
    mass_kg : float, kg
        Mass used to turn it into a force (m_hat, or the nominal mass).
    yaw_rad : float, rad
        Yaw for which roll and pitch are solved (ZYX order).
    params : ConversionParams
        Tilt and thrust limits.
    cos_tilt_now : float or None
        cos(phi) cos(theta) of the measured attitude. U1 is then
        f_z / cos(phi) cos(theta) (Eq. 32), with the cosine floored at
        cos(tilt_max_rad). ``None`` assumes the setpoint attitude is held
        and returns U1 = |f|.

    Returns
    -------
    ThrustAttitude

    Notes
    -----
    With b = Rz(-psi) f / |f| the thrust direction in the yaw-aligned frame,
    Ry(theta) Rx(phi) e3 = (s(theta) c(phi), -s(phi), c(theta) c(phi)) = b
    gives theta = atan2(b_x, b_z) and phi = atan2(-b_y, hypot(b_x, b_z)),
    with |phi|, |theta| < 90 deg whenever b_z > 0 (always, after limiting).
    A +x demand at yaw 0 therefore gives a positive pitch (nose down in FLU)
    and a +y demand a negative roll. The controllers run the same compiled
    function (:func:`ib_position_controller.kernel.attitude_from_accel`).
    """
    conversion = np.zeros(1, kernel.CONVERSION)
    params.fill(conversion[0])
    (roll, pitch, thrust, nx, ny, nz, fx, fy, fz, tilt_limited,
     saturation) = kernel.attitude_from_accel(
        conversion, 0, float(thrust_accel_m_s2[0]), float(thrust_accel_m_s2[1]),
        float(thrust_accel_m_s2[2]), float(mass_kg), float(yaw_rad),
        1.0 if cos_tilt_now is None else float(cos_tilt_now), cos_tilt_now is not None)
    return ThrustAttitude(roll, pitch, thrust, (nx, ny, nz), (fx, fy, fz), tilt_limited,
                          saturation)


# ---------------------------------------------------------------------------
# Shared input/output types
# ---------------------------------------------------------------------------

class AltitudeTerms(NamedTuple):
    """Altitude backstepping signals of one update (Eq. 16-18, 32).

    Attributes
    ----------
    z7_m : float, m
        Altitude error z_d - z.
    z8_m_s : float, m/s
        Rate error alpha7 - zdot.
    bracket_z_m_s2 : float, m/s^2
        B_z of Eq. (32) (includes + g); the Lyapunov mass law's input.
    p7_m_s : float, m s
        Integral of z7 (after anti-windup).
    """

    z7_m: float
    z8_m_s: float
    bracket_z_m_s2: float
    p7_m_s: float


class PositionCommand(NamedTuple):
    """Output of a position controller update.

    Attributes
    ----------
    attitude_setpoint_rpy_rad : (3,) tuple, rad
        Desired (roll, pitch, yaw), ZYX.
    thrust_n : float, N
        Collective thrust U1 along body z.
    disturbance_estimate_n : (3,) tuple, N, world
        D_hat (x, y, z); zeros for controllers without one.
    altitude_terms : AltitudeTerms or None
        z7, z8, B_z, p7 (None for the PID baseline, which has no such terms).
    tracking_errors_m : (3,) tuple, m, world
        (z9, z11, z7) = reference minus measured position.
    virtual_inputs : (2,) tuple, unitless
        (Ux, Uy) of Eq. (11): horizontal components of the unit thrust
        direction of the setpoint attitude.
    thrust_accel_m_s2 : (3,) tuple, m/s^2, world
        The demanded (a_x, a_y, a_z + g) before limiting.
    tilt_limited : bool
        The horizontal demand was reduced (tilt limit or thrust ceiling).
    thrust_saturation : int
        +1 ceiling, -1 floor, 0 inside the range.
    """

    attitude_setpoint_rpy_rad: tuple
    thrust_n: float
    disturbance_estimate_n: tuple
    altitude_terms: AltitudeTerms | None
    tracking_errors_m: tuple
    virtual_inputs: tuple
    thrust_accel_m_s2: tuple
    tilt_limited: bool
    thrust_saturation: int


class CoreFault(ValueError):
    """A compiled step refused its inputs or repaired its state; ``status`` says which.

    A :class:`ValueError`, the refusal the nodes already handle: they hold
    their last good output and count a ``core_fault``.
    """

    def __init__(self, status: int, message: str):
        self.status = status
        super().__init__(message)


def raise_for_status(status: int, inputs: str, mass_kg) -> None:
    """Raise the :class:`CoreFault` of a nonzero kernel status; ``inputs`` describes them."""
    if status == kernel.STATUS_NON_FINITE_INPUT:
        message = f'non-finite state: {inputs}'
    elif status == kernel.STATUS_BAD_MASS:
        message = f'mass must be finite and > 0 kg, got {mass_kg!r}'
    elif status == kernel.STATUS_STATE_RESET:
        message = ('non-finite controller state (an integral or D_hat): reset to zero, '
                   'no output this tick')
    elif status == kernel.STATUS_REFERENCE_RESET:
        message = ('non-finite reference: now holding the measured position, no output '
                   'this tick')
    elif status == kernel.STATUS_PROGRAM_TOO_LONG:
        message = 'a trajectory does not fit the room reserved for it: not applied'
    else:
        message = f'position kernel status {status}'
    raise CoreFault(status, message)


#: One step's :data:`~ib_position_controller.kernel.OUT`, field by field.
Output = namedtuple('Output', kernel.OUT.names)


def command_from_output(o: Output) -> PositionCommand:
    """The :class:`PositionCommand` of a kernel step's output."""
    terms = AltitudeTerms(o.z7_m, o.z8_m_s, o.bracket_z_m_s2, o.p7_m_s) if o.has_terms else None
    return PositionCommand(
        attitude_setpoint_rpy_rad=(o.roll_rad, o.pitch_rad, o.yaw_rad),
        thrust_n=o.thrust_n,
        disturbance_estimate_n=(o.d_hat_x_n, o.d_hat_y_n, o.d_hat_z_n),
        altitude_terms=terms,
        tracking_errors_m=(o.error_x_m, o.error_y_m, o.error_z_m),
        virtual_inputs=(o.u_x, o.u_y),
        thrust_accel_m_s2=(o.demand_x_m_s2, o.demand_y_m_s2, o.demand_z_m_s2),
        tilt_limited=o.tilt_limited,
        thrust_saturation=o.thrust_saturation,
    )


class CompiledController:
    """A position controller whose update is the compiled ``kernel.controller_update``.

    Holds one :data:`~ib_position_controller.kernel.POSITION` row
    (``record``): the parameters its subclass fills from its gains, the
    integrals, D_hat and anti-windup memory, and the latest output. The
    :class:`~ib_position_controller.stage.PositionStage` flies the same row.
    """

    def __init__(self, conversion: ConversionParams | None, dt_s: float):
        self.conversion = (conversion or ConversionParams()).validate()
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise ConfigError(type(self).__name__, 'dt_s', f'is {dt_s!r}; must be in (0, 1] s')
        self.dt_s = float(dt_s)
        self.record = np.zeros(1, kernel.POSITION)
        params = self.record[0].params
        params.dt_s = self.dt_s
        self.conversion.fill(params.conversion)
        self._out = self.record['out']

    def reset(self) -> None:
        """Zero the integrals, the disturbance estimates and the anti-windup memory."""
        state = self.record[0].controller
        state.integral_m_s[:] = 0.0
        state.d_hat_n[:] = 0.0
        state.hold_sign[:] = 0

    @property
    def integrals_m_s(self) -> tuple[float, float, float]:
        """Current integrals (x, y, z), m s: (p9, p11, p7) for backstepping."""
        return tuple(self.record[0].controller.integral_m_s.tolist())

    def update(self, ref, position_m: Sequence[float], velocity_m_s: Sequence[float],
               attitude_rpy_rad: Sequence[float],
               mass_estimate_kg: float | None = None) -> PositionCommand:
        """One control step.

        Parameters
        ----------
        ref : PositionReference
            Desired position (3,) m, velocity (3,) m/s, acceleration (3,)
            m/s^2 (world) and yaw, rad, at this instant.
        position_m : (3,) sequence, m, world
        velocity_m_s : (3,) sequence, m/s, world
        attitude_rpy_rad : (3,) sequence, rad
            Measured ZYX (roll, pitch, yaw).
        mass_estimate_kg : float, kg
            m_hat used in Eq. (32) (and for the horizontal forces); the PID
            baseline ignores it and flies its nominal mass.

        Returns
        -------
        PositionCommand
            Attitude setpoint (roll, pitch from the thrust direction, yaw
            from the reference), U1, D_hat and the altitude terms.

        Raises
        ------
        CoreFault
            A ValueError: the state is not finite or the mass is not > 0
            (nothing changed), or the controller state was not finite (zeroed).

        Notes
        -----
        Roll and pitch are solved for the *measured* yaw: the attitude loop
        tracks the Euler angles axis by axis, so this is the pair that
        points the thrust along f now, while a yaw change is still under
        way; once the yaw has reached ``ref.yaw_rad`` the two coincide.
        """
        rp, rv, ra = ref.position_m, ref.velocity_m_s, ref.acceleration_m_s2
        mass = math.nan if mass_estimate_kg is None else float(mass_estimate_kg)
        status = kernel.controller_update(
            self.record, 0, float(rp[0]), float(rp[1]), float(rp[2]), float(rv[0]),
            float(rv[1]), float(rv[2]), float(ra[0]), float(ra[1]), float(ra[2]),
            float(ref.yaw_rad), float(position_m[0]), float(position_m[1]),
            float(position_m[2]), float(velocity_m_s[0]), float(velocity_m_s[1]),
            float(velocity_m_s[2]), float(attitude_rpy_rad[0]), float(attitude_rpy_rad[1]),
            float(attitude_rpy_rad[2]), mass)
        if status:
            raise_for_status(status, f'position {tuple(position_m)}, velocity '
                             f'{tuple(velocity_m_s)}, attitude {tuple(attitude_rpy_rad)}',
                             mass_estimate_kg)
        return command_from_output(Output._make(self._out.item(0)))


# ---------------------------------------------------------------------------
# Integral backstepping controller
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BacksteppingGains:
    """Gains and bounds of the integral backstepping position controller.

    Names follow the paper: (c7, c8, sigma_z, zeta_z) for z (Eq. 16-27),
    (c9, c10, sigma_x, zeta_x) for x and (c11, c12, sigma_y, zeta_y) for y
    (Eq. 28-29). All must be > 0 except the zeta (0 disables the adaptive
    disturbance estimate of that axis).

    With exact mass and disturbance compensation, one axis' error dynamics
    (state p, z_pos, z_rate) are linear with characteristic polynomial::

        s^3 + (c + c') s^2 + (c c' + 1 + sigma) s + sigma c'

    (c = c7, c' = c8, sigma = sigma_z for z), i.e. a PID with
    Kp = sigma + 1 + c c', Ki = sigma c', Kd = c + c' acting on the position
    error and the measured velocity. The defaults (z: Kp 23, Ki 10, Kd 9;
    x, y: Kp 15, Ki 8, Kd 7) put the poles at -4.23 +- 0.73j, -0.54 (z)
    and -3.10 +- 0.67j, -0.79 (x, y). The integrals only run while
    |error| <= ``integral_band_*_m`` (conditional integration): a take-off
    step of a metre would otherwise wind p up and leave a slow tail; far from
    the reference the adaptive estimates (D_hat, and m_hat in z) carry the
    steady-state correction. In the tests' point-mass loop (first-order
    attitude lag 50 ms, ground contact, drag 0.25 N s/m) the 25 kg vehicle
    goes from rest on the ground to (1, 1, 1) with 2 % settling in about
    1.1 s (z) and 1.6 s (x, y), overshoot below 1 %; horizontal settling
    stays below 2.2 s with overshoot below 5 % for attitude lags up to
    150 ms.

    Attributes
    ----------
    c7, c8 : float, 1/s
        Altitude position- and rate-error gains.
    sigma_z : float, 1/s^2
        Altitude integral gain.
    zeta_z : float, kg/s^2 (N per m/s per s)
        Adaptation gain of D_hat_z (Eq. 27): D_hat_z_dot = -zeta_z z8. In
        hover D_hat_z and the Lyapunov m_hat (Eq. 34) both integrate z8 and
        share a vertical force error in the ratio zeta_z : gamma g^2, so
        zeta_z << gamma g^2 (~96 for gamma = 1) leaves it to the mass.
    c9, c10, sigma_x, zeta_x : float
        The same for x (Eq. 28-29).
    c11, c12, sigma_y, zeta_y : float
        The same for y.
    p_limit_z_m_s, p_limit_xy_m_s : float, m s
        Anti-windup bound on |p7| and on |p9|, |p11|.
    integral_band_z_m, integral_band_xy_m : float, m
        p is integrated only while the position error is within this band
        (set it large, e.g. 1e9, to integrate always).
    disturbance_limit_z_n, disturbance_limit_xy_n : float, N
        Projection bound on |D_hat_z| and on |D_hat_x|, |D_hat_y|.
    """

    c7: float = positive(4.0, '1/s', 'altitude position-error gain c7 (Eq. 18)')
    c8: float = positive(5.0, '1/s', 'altitude rate-error gain c8 (Eq. 22)')
    sigma_z: float = positive(2.0, '1/s^2', 'altitude integral gain sigma_z (Eq. 18)')
    zeta_z: float = nonnegative(1.0, 'kg/s^2', 'adaptation gain of D_hat_z (Eq. 27); 0 disables '
                            'the estimate')
    c9: float = positive(3.0, '1/s', 'x position-error gain c9 (Eq. 29)')
    c10: float = positive(4.0, '1/s', 'x rate-error gain c10 (Eq. 29)')
    sigma_x: float = positive(2.0, '1/s^2', 'x integral gain sigma_x (Eq. 29)')
    zeta_x: float = nonnegative(30.0, 'kg/s^2', 'adaptation gain of D_hat_x (Eq. 28); 0 disables '
                            'the estimate')
    c11: float = positive(3.0, '1/s', 'y position-error gain c11 (Eq. 29)')
    c12: float = positive(4.0, '1/s', 'y rate-error gain c12 (Eq. 29)')
    sigma_y: float = positive(2.0, '1/s^2', 'y integral gain sigma_y (Eq. 29)')
    zeta_y: float = nonnegative(30.0, 'kg/s^2', 'adaptation gain of D_hat_y (Eq. 28); 0 disables '
                            'the estimate')
    p_limit_z_m_s: float = positive(2.0, 'm s', 'anti-windup bound on |p7|')
    p_limit_xy_m_s: float = positive(2.0, 'm s', 'anti-windup bound on |p9| and |p11|')
    integral_band_z_m: float = positive(0.05, 'm', 'p7 integrates only while |z7| is within '
                                         'this band')
    integral_band_xy_m: float = positive(0.05, 'm', 'p9, p11 integrate only while |z9|, '
                                          '|z11| are within this band')
    disturbance_limit_z_n: float = nonnegative(100.0, 'N', 'projection bound on |D_hat_z|')
    disturbance_limit_xy_n: float = nonnegative(100.0, 'N', 'projection bound on |D_hat_x| and '
                                            '|D_hat_y|')

    def validate(self, source: str = 'BacksteppingGains') -> 'BacksteppingGains':
        """Check every gain's range (Eq. 18, 27-29 need c, sigma > 0, zeta >= 0)."""
        return check_fields(self, source)


class IntegralBacksteppingController(CompiledController):
    """Integral backstepping x, y, z controller with adaptive D_hat (Eq. 16-32).

    Parameters
    ----------
    gains : BacksteppingGains
    conversion : ConversionParams
        g, tilt and thrust limits of the attitude/thrust conversion.
    dt_s : float, s
        Update period (default 0.01 = 100 Hz); the integrals p and the
        estimates D_hat are advanced by forward Euler with this step.

    Examples
    --------
    >>> from ib_position_controller.reference import PositionReference
    >>> ctrl = IntegralBacksteppingController(BacksteppingGains(), ConversionParams())
    >>> ref = PositionReference.hold((0.0, 0.0, 1.0))
    >>> out = ctrl.update(ref, (0, 0, 1), (0, 0, 0), (0, 0, 0), 25.0)
    >>> round(out.thrust_n, 3)   # hover: m_hat g
    245.25
    """

    def __init__(self, gains: BacksteppingGains | None = None,
                 conversion: ConversionParams | None = None, dt_s: float = 0.01):
        super().__init__(conversion, dt_s)
        self.gains = (gains or BacksteppingGains()).validate()
        g = self.gains
        params = self.record[0].params
        params.controller = kernel.CONTROLLER_IB
        for axis, values in enumerate((
                (g.c9, g.c10, g.sigma_x, g.zeta_x, g.p_limit_xy_m_s, g.integral_band_xy_m,
                 g.disturbance_limit_xy_n),
                (g.c11, g.c12, g.sigma_y, g.zeta_y, g.p_limit_xy_m_s, g.integral_band_xy_m,
                 g.disturbance_limit_xy_n),
                (g.c7, g.c8, g.sigma_z, g.zeta_z, g.p_limit_z_m_s, g.integral_band_z_m,
                 g.disturbance_limit_z_n))):
            row = params.ib[axis]
            (row.c1, row.c2, row.sigma, row.zeta, row.p_limit_m_s, row.p_band_m,
             row.d_limit_n) = values

    @property
    def disturbance_estimate_n(self) -> tuple[float, float, float]:
        """Current D_hat (x, y, z), N, world."""
        return tuple(self.record[0].controller.d_hat_n.tolist())
