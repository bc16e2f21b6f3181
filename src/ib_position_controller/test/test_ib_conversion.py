"""Acceleration -> attitude + thrust (the inversion of Eq. 11): exact, limited, guarded."""

import math
import random

import pytest

from quad_common.config import ConfigError
from quad_common.param_spec import from_mapping

from ib_position_controller.backstepping import (ConversionParams, thrust_accel_to_attitude,
                                                 thrust_direction_world)

G = 9.81
PARAMS = ConversionParams(gravity_m_s2=G, tilt_max_rad=math.radians(30.0),
                          thrust_min_n=0.0, thrust_max_n=490.2)


def rotation_e3(roll, pitch, yaw):
    """R e3 from the full matrix R = Rz Ry Rx, written out independently."""
    def rz(a):
        return [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]

    def ry(a):
        return [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]

    def rx(a):
        return [[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]]

    def mul(a, b):
        return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

    r = mul(mul(rz(yaw), ry(pitch)), rx(roll))
    return (r[0][2], r[1][2], r[2][2])


def test_direction_matches_rotation_matrix_and_eq_3():
    for roll, pitch, yaw in [(0.1, -0.2, 0.3), (-0.4, 0.25, 2.9), (0.0, 0.5, -1.7)]:
        assert thrust_direction_world(roll, pitch, yaw) == pytest.approx(
            rotation_e3(roll, pitch, yaw), abs=1e-12)
        # Eq. (3) with the y typo fixed (docs/design.md section 2).
        ex = math.sin(pitch) * math.cos(roll) * math.cos(yaw) + math.sin(roll) * math.sin(yaw)
        ey = math.sin(pitch) * math.cos(roll) * math.sin(yaw) - math.sin(roll) * math.cos(yaw)
        assert thrust_direction_world(roll, pitch, yaw)[:2] == pytest.approx((ex, ey))


def test_hover_is_level_with_thrust_m_g():
    out = thrust_accel_to_attitude((0.0, 0.0, G), 25.0, 0.0, PARAMS, cos_tilt_now=1.0)
    assert (out.roll_rad, out.pitch_rad) == (0.0, 0.0)
    assert out.thrust_n == pytest.approx(25.0 * G)
    assert not out.tilt_limited and out.thrust_saturation == 0


def test_hover_thrust_compensates_the_current_tilt_eq_32():
    roll, pitch = 0.2, -0.1
    out = thrust_accel_to_attitude((0.0, 0.0, G), 20.0, 0.0, PARAMS,
                                   cos_tilt_now=math.cos(roll) * math.cos(pitch))
    assert out.thrust_n == pytest.approx(20.0 * G / (math.cos(roll) * math.cos(pitch)))


@pytest.mark.parametrize('yaw', [-math.pi, -2.0, -0.6, 0.0, 0.7, 1.5707963, 2.8])
def test_inversion_round_trips_for_several_yaws(yaw):
    rng = random.Random(7)
    mass = 17.0
    for _ in range(50):
        # Inside the limits: tilt < 30 deg and |f| < thrust max.
        az = rng.uniform(4.0, 14.0)
        tilt = rng.uniform(0.0, math.radians(29.0))
        heading = rng.uniform(-math.pi, math.pi)
        horizontal = az * math.tan(tilt)
        accel = (horizontal * math.cos(heading), horizontal * math.sin(heading), az)
        out = thrust_accel_to_attitude(accel, mass, yaw, PARAMS)
        assert not out.tilt_limited and out.thrust_saturation == 0
        n = rotation_e3(out.roll_rad, out.pitch_rad, yaw)
        achieved = tuple(n[i] * out.thrust_n / mass for i in range(3))
        assert achieved == pytest.approx(accel, abs=1e-9)
        # With the attitude reached, Eq. (32)'s f_z / cos cos gives the same U1.
        cc = math.cos(out.roll_rad) * math.cos(out.pitch_rad)
        again = thrust_accel_to_attitude(accel, mass, yaw, PARAMS, cos_tilt_now=cc)
        assert again.thrust_n == pytest.approx(out.thrust_n, rel=1e-12)
        assert out.direction == pytest.approx(n, abs=1e-12)


def test_signs_forward_demand_pitches_nose_down_positive():
    out = thrust_accel_to_attitude((2.0, 0.0, G), 25.0, 0.0, PARAMS)
    assert out.pitch_rad > 0.0 and out.roll_rad == pytest.approx(0.0, abs=1e-15)
    assert out.pitch_rad == pytest.approx(math.atan2(2.0, G))
    # +y demand at yaw 0: negative roll (Rx(phi) e3 = (0, -sin phi, cos phi)).
    out = thrust_accel_to_attitude((0.0, 2.0, G), 25.0, 0.0, PARAMS)
    assert out.roll_rad < 0.0 and out.pitch_rad == pytest.approx(0.0, abs=1e-15)
    # At yaw 90 deg body y points to world -x: a +x demand needs positive roll.
    out = thrust_accel_to_attitude((2.0, 0.0, G), 25.0, math.pi / 2, PARAMS)
    assert out.roll_rad > 0.0 and out.pitch_rad == pytest.approx(0.0, abs=1e-12)


def test_tilt_limit_keeps_vertical_component():
    out = thrust_accel_to_attitude((50.0, -30.0, G), 20.0, 0.3, PARAMS, cos_tilt_now=None)
    tilt = math.acos(math.cos(out.roll_rad) * math.cos(out.pitch_rad))
    assert out.tilt_limited
    assert tilt == pytest.approx(math.radians(30.0), abs=1e-12)
    assert out.force_n[2] == pytest.approx(20.0 * G)
    assert out.thrust_n * math.cos(tilt) == pytest.approx(20.0 * G)
    # Direction of the horizontal part is kept.
    assert math.atan2(out.force_n[1], out.force_n[0]) == pytest.approx(math.atan2(-30.0, 50.0))


def test_thrust_ceiling_gives_vertical_priority_and_is_held():
    # Vertical alone beyond the ceiling: clipped, level.
    out = thrust_accel_to_attitude((5.0, 0.0, 3 * G), 25.0, 0.0, PARAMS)
    assert out.thrust_n == pytest.approx(490.2)
    assert out.thrust_saturation == 1 and out.tilt_limited
    assert out.pitch_rad == pytest.approx(0.0, abs=1e-12)
    # Vertical inside, total beyond: the horizontal part gets what the ceiling
    # leaves (194 N here, less than the 260 N the 30 deg tilt limit allows).
    out = thrust_accel_to_attitude((10.0, 0.0, 18.0), 25.0, 0.0, PARAMS)
    assert out.thrust_n == pytest.approx(490.2)
    assert out.force_n[2] == pytest.approx(25.0 * 18.0)
    assert out.force_n[0] == pytest.approx(math.sqrt(490.2 ** 2 - 450.0 ** 2))
    assert out.tilt_limited and out.thrust_saturation == 0
    # Tilt compensation of a large tilt is also clipped at the ceiling.
    out = thrust_accel_to_attitude((0.0, 0.0, 19.0), 25.0, 0.0, PARAMS, cos_tilt_now=0.9)
    assert out.thrust_n == pytest.approx(490.2) and out.thrust_saturation == 1


def test_thrust_floor_when_asked_to_pull_down():
    out = thrust_accel_to_attitude((3.0, 1.0, -5.0), 25.0, 0.0, PARAMS, cos_tilt_now=1.0)
    assert out.thrust_n == 0.0 and out.thrust_saturation == -1
    assert (out.roll_rad, out.pitch_rad) == (0.0, 0.0)
    floor = ConversionParams(thrust_min_n=20.0)
    out = thrust_accel_to_attitude((0.0, 0.0, 0.1), 25.0, 0.0, floor, cos_tilt_now=1.0)
    assert out.thrust_n == 20.0 and out.thrust_saturation == -1


@pytest.mark.parametrize('cos_tilt_now', [0.0, -1.0, 1e-12, 0.5])
def test_tilt_compensation_singularity_is_guarded(cos_tilt_now):
    out = thrust_accel_to_attitude((0.0, 0.0, G), 20.0, 0.0, PARAMS, cos_tilt_now=cos_tilt_now)
    assert math.isfinite(out.thrust_n)
    assert out.thrust_n == pytest.approx(20.0 * G / math.cos(math.radians(30.0)))


def test_zero_demand_is_level_not_nan():
    out = thrust_accel_to_attitude((0.0, 0.0, 0.0), 20.0, 1.0, PARAMS)
    assert (out.roll_rad, out.pitch_rad, out.thrust_n) == (0.0, 0.0, 0.0)
    assert out.direction == (0.0, 0.0, 1.0)


def test_conversion_params_strict_mapping_and_validation():
    def build(mapping):
        return from_mapping(ConversionParams, mapping, 'conversion')

    assert build({'tilt_max_rad': 0.4}).tilt_max_rad == 0.4
    with pytest.raises(ConfigError, match='tilt_max_deg: unknown parameter'):
        build({'tilt_max_deg': 30})
    with pytest.raises(ConfigError, match=r'tilt_max_rad: is 2.0; must be in \(0, 1.39626\)'):
        build({'tilt_max_rad': 2.0})
    with pytest.raises(ConfigError, match='thrust_min_n: is 500.0; must be below thrust_max_n'):
        build({'thrust_min_n': 500.0, 'thrust_max_n': 490.0})


def test_conversion_params_from_vehicle_takes_g_and_max_thrust():
    from quad_common.config import load_vehicle
    from pathlib import Path
    vehicle = load_vehicle(Path(__file__).resolve().parents[3] / 'config' / 'vehicle.yaml')
    params = ConversionParams.from_vehicle(vehicle)
    assert params.thrust_max_n == pytest.approx(vehicle.max_thrust_n)
    assert params.gravity_m_s2 == vehicle.gravity_m_s2
    assert ConversionParams.from_vehicle(vehicle, {'thrust_max_n': 400.0}).thrust_max_n == 400.0
