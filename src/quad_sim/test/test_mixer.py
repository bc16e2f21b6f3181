"""Mixer of Eq. (9): round trip, rotor layout, saturation, input checks."""

import math

import numpy as np
import pytest

from quad_common.config import load_vehicle
from quad_sim.plant.mixer import Mixer, MixerParamsError, WrenchCommandError, mixer_matrix


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


@pytest.fixture(scope='module')
def mixer(vehicle):
    return Mixer.from_vehicle(vehicle)


def test_forward_matches_eq9_term_by_term(vehicle, mixer):
    b, arm, d = vehicle.thrust_coeff_n_s2, vehicle.arm_length_m, vehicle.drag_torque_coeff_n_m_s2
    w = np.array([1100.0, 1250.0, 1320.0, 1410.0])
    s = w ** 2
    u = mixer.wrench_from_rotor_speeds(w)
    expected = [b * s.sum(), arm * b * (s[3] - s[1]), arm * b * (s[2] - s[0]),
                d * (-s[0] + s[1] - s[2] + s[3])]
    np.testing.assert_allclose(u, expected, rtol=1e-15, atol=0)
    np.testing.assert_allclose(mixer.matrix @ s, expected, rtol=1e-14)


def test_round_trip_wrench_to_rotor_speed_sq_and_back(mixer):
    rng = np.random.default_rng(1)
    for _ in range(200):
        wrench = np.array([rng.uniform(0, 500), rng.uniform(-5, 5), rng.uniform(-5, 5),
                           rng.uniform(-0.5, 0.5)])
        omega_sq = mixer.rotor_speeds_sq_from_wrench(wrench)
        np.testing.assert_allclose(mixer.wrench_from_rotor_speeds_sq(omega_sq), wrench,
                                   rtol=1e-12, atol=1e-12)
    # and Omega^2 -> U -> Omega^2
    s = rng.uniform(0, 1979.0 ** 2, size=4)
    np.testing.assert_allclose(
        mixer.rotor_speeds_sq_from_wrench(mixer.wrench_from_rotor_speeds_sq(s)), s, rtol=1e-11)


def test_closed_form_inverse_is_matrix_inverse(vehicle, mixer):
    a = mixer_matrix(vehicle.arm_length_m, vehicle.thrust_coeff_n_s2,
                     vehicle.drag_torque_coeff_n_m_s2)
    inv = np.column_stack([mixer.rotor_speeds_sq_from_wrench(e) for e in np.eye(4)])
    np.testing.assert_allclose(a @ inv, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(inv, np.linalg.inv(a), rtol=1e-12, atol=1e-6)


def test_rotor_layout_front_right_back_left_with_spin_directions(vehicle, mixer):
    """Eq. (9)'s signs are r_i x F_i for a '+' layout in FLU and drag reactions."""
    arm, b, d = vehicle.arm_length_m, vehicle.thrust_coeff_n_s2, vehicle.drag_torque_coeff_n_m_s2
    positions = {1: (arm, 0.0, 0.0), 2: (0.0, -arm, 0.0), 3: (-arm, 0.0, 0.0), 4: (0.0, arm, 0.0)}
    spin = {1: +1, 2: -1, 3: +1, 4: -1}   # +1 = counter-clockwise seen from above (+z)
    omega_sq = 1.0e6
    for i in range(1, 5):
        s = np.zeros(4)
        s[i - 1] = omega_sq
        force = np.array([0.0, 0.0, b * omega_sq])
        torque = np.cross(positions[i], force) + np.array([0, 0, -spin[i] * d * omega_sq])
        u = mixer.wrench_from_rotor_speeds_sq(s)
        assert u[0] == pytest.approx(force[2], rel=1e-15)
        np.testing.assert_allclose(u[1:], torque, rtol=1e-15, atol=1e-18)


def test_hover_thrust_gives_equal_rotor_speeds(vehicle, mixer):
    m, g, b = vehicle.max_takeoff_mass_kg, vehicle.gravity_m_s2, vehicle.thrust_coeff_n_s2
    report = mixer.allocate([m * g, 0.0, 0.0, 0.0])
    assert not report.saturated
    np.testing.assert_allclose(report.rotor_speeds_rad_s, math.sqrt(m * g / (4 * b)), rtol=1e-15)
    np.testing.assert_allclose(report.achieved_wrench, report.requested_wrench, atol=1e-12)


def test_saturation_clips_to_limits_and_reports(vehicle, mixer):
    w_max = vehicle.rotor_speed_max_rad_s
    # More thrust than four rotors at full speed can give.
    report = mixer.allocate([1.2 * vehicle.max_thrust_n, 0.0, 0.0, 0.0])
    assert report.saturated
    assert report.saturated_rotors == (1, 2, 3, 4)
    assert report.saturated_high.all() and not report.saturated_low.any()
    np.testing.assert_array_equal(report.rotor_speeds_rad_s, w_max)
    assert report.achieved_wrench[0] == pytest.approx(vehicle.max_thrust_n, rel=1e-14)
    assert report.wrench_error[0] == pytest.approx(-0.2 * vehicle.max_thrust_n, rel=1e-12)

    # Zero thrust with a roll torque: rotor 2 would need Omega^2 < 0.
    report = mixer.allocate([0.0, 0.5, 0.0, 0.0])
    assert report.saturated_rotors == (2,)
    assert report.saturated_low[1] and report.rotor_speed_sq_requested_rad2_s2[1] < 0
    assert report.rotor_speeds_rad_s[1] == vehicle.rotor_speed_min_rad_s
    # Requested O2^2 = -B/2, O4^2 = +B/2 (B = U2/(l b)); clipping O2^2 to 0 keeps
    # only rotor 4's half: U2 halves, and rotor 4 adds thrust and yaw torque.
    half = 0.5 * 0.5 / (vehicle.arm_length_m * vehicle.thrust_coeff_n_s2)
    np.testing.assert_allclose(report.achieved_wrench,
                               [vehicle.thrust_coeff_n_s2 * half, 0.25, 0.0,
                                vehicle.drag_torque_coeff_n_m_s2 * half], rtol=1e-12, atol=1e-15)

    # Within limits: nothing clipped, achieved == requested.
    report = mixer.allocate([200.0, 0.3, -0.2, 0.05])
    assert not report.saturated and report.saturated_rotors == ()
    np.testing.assert_allclose(report.achieved_wrench, [200.0, 0.3, -0.2, 0.05], atol=1e-12)


def test_a_saturation_is_described_in_one_line_with_units(vehicle, mixer):
    text = mixer.allocate([1.2 * vehicle.max_thrust_n, 0.0, 0.0, 0.0]).describe()
    assert '\n' not in text
    assert text.startswith('rotor saturation: rotor 1, 2, 3, 4 at the maximum speed; ')
    assert f'asked U1 {1.2 * vehicle.max_thrust_n:.1f} N' in text
    assert f'got U1 {vehicle.max_thrust_n:.1f} N' in text
    low = mixer.allocate([0.0, 0.5, 0.0, 0.0]).describe()
    assert 'rotor 2 at the minimum speed' in low and 'maximum' not in low
    assert 'U2 0.50, U3 0.00, U4 0.00 N m; got U1' in low


def test_report_arrays_are_read_only(mixer):
    report = mixer.allocate([100.0, 0, 0, 0])
    with pytest.raises(ValueError):
        report.rotor_speeds_rad_s[0] = 0.0


@pytest.mark.parametrize('wrench, fragment', [
    ([float('nan'), 0, 0, 0], 'U1'),
    ([100.0, float('nan'), 0, 0], 'U2'),
    ([100.0, 0, float('inf'), 0], 'U3'),
    ([100.0, 0, 0, -float('inf')], 'U4'),
])
def test_non_finite_wrench_rejected_naming_component(mixer, wrench, fragment):
    with pytest.raises(WrenchCommandError, match=fragment) as info:
        mixer.allocate(wrench)
    assert isinstance(info.value, ValueError)


def test_wrong_shape_rejected(mixer):
    with pytest.raises(WrenchCommandError, match=r'shape \(4,\)'):
        mixer.allocate([1.0, 2.0, 3.0])


def test_bad_mixer_params_rejected():
    with pytest.raises(MixerParamsError, match='rotor_speed'):
        Mixer(0.2, 3e-5, 7e-7, 100.0, 50.0)
    with pytest.raises(MixerParamsError, match='thrust_coeff'):
        Mixer(0.2, -3e-5, 7e-7, 0.0, 50.0)
