"""EstimatorStage: the Lyapunov terms rule and the Kalman thrust averaging window.

Pure tests (no ROS): the stage is what the node and the offline engine both run.
"""

import math

import numpy as np
import pytest

from quad_common.config import ConfigError, load_schedule, load_vehicle
from quad_common.param_spec import resolve, to_mapping
from quad_common.rotations import euler_to_quaternion, rotate_body_to_world, unit_quaternion

from mass_estimator.config import HoverThrustKfParams, LyapunovMassParams
from mass_estimator.hover_thrust_kf import HoverThrustKalmanFilter
from mass_estimator.lyapunov import LyapunovMassEstimator
from mass_estimator.stage import (NODE_NAME, PARAMETERS, AltitudeTermsSample, StampedWindow,
                                  build_estimator_stage)

SCHEDULE = load_schedule()
VEHICLE = load_vehicle()
G = VEHICLE.gravity_m_s2
EVERY = SCHEDULE.estimator_every_ticks
POSITION_EVERY = SCHEDULE.position_every_ticks
DT_S = SCHEDULE.tick_period_s * EVERY


def t(k):
    """Stamp of tick k, ns."""
    return SCHEDULE.tick_time_ns(k)


def make_stage(**overrides):
    return build_estimator_stage(resolve(PARAMETERS, overrides, 'test'), VEHICLE, SCHEDULE)


def odometry(z=1.0, vz=0.0, roll=0.0, pitch=0.0):
    """Decoded odometry; the body velocity is chosen so that the world v_z is ``vz``."""
    quaternion = unit_quaternion(euler_to_quaternion(roll, pitch, 0.0))
    return (0.0, 0.0, z), quaternion, (0.0, 0.0, vz), (0.0, 0.0, 0.0)


# -- parameters -----------------------------------------------------------------
def test_parameters_are_the_nodes():
    names = [spec.name for spec in PARAMETERS]
    assert NODE_NAME == 'mass_estimator'
    assert names == (['method', 'initial_mass_kg', 'terms_max_age_s', 'mass_rate_from_flow']
                     + [f'lyapunov.{k}' for k in to_mapping(LyapunovMassParams())]
                     + [f'kalman.{k}' for k in to_mapping(HoverThrustKfParams())])
    specs = {spec.name: spec for spec in PARAMETERS}
    assert specs['method'].choices == ('lyapunov', 'kalman')
    assert specs['initial_mass_kg'].default == VEHICLE.airframe_mass_kg
    assert (specs['terms_max_age_s'].min_value, specs['terms_max_age_s'].max_value) == \
        (0.0, 60.0)


@pytest.mark.parametrize('overrides, name, detail', [
    ({'lyapunov.gamma': -1.0}, 'lyapunov.gamma', '-1.0'),
    ({'kalman.accel_noise_std_m_s2': 0.0}, 'kalman.accel_noise_std_m_s2', '0.0'),
    ({'initial_mass_kg': 30.0}, 'initial_mass_kg', '[9.0, 25.0]'),
    ({'terms_max_age_s': 0.001}, 'terms_max_age_s', 'position controller period'),
    ({'method': 'kalman', 'mass_rate_from_flow': True}, 'mass_rate_from_flow',
     'lyapunov option'),
    ({'mass_rate_from_flow': True, 'lyapunov.known_mass_rate_kg_s': -0.1},
     'mass_rate_from_flow', 'two sources of a'),
])
def test_bad_parameter_values_raise_naming_the_parameter(overrides, name, detail):
    with pytest.raises(ConfigError) as info:
        make_stage(**overrides)
    assert info.value.key == name
    assert detail in str(info.value)


def world_vz(odom):
    """World vertical velocity of a decoded odometry."""
    return rotate_body_to_world(odom[1], odom[2])[2]


def test_kalman_rotates_the_body_twist_into_world():
    stage = make_stage(method='kalman')
    quaternion = unit_quaternion(euler_to_quaternion(0.0, 0.5, 0.0))
    stage.step(t(0), ((1.0, 2.0, 3.0), quaternion, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)), None)
    kalman = stage.record['state']['kalman'][0]
    assert kalman['previous_altitude_m'] == 3.0
    # Nose down by pitch 0.5 rad (FLU): body +x points partly down.
    assert kalman['previous_velocity_m_s'] == pytest.approx(-math.sin(0.5), abs=1e-12)


# -- lyapunov -------------------------------------------------------------------
def test_lyapunov_stage_is_the_core_update_with_the_previous_controller_terms():
    stage = make_stage(method='lyapunov')
    core = LyapunovMassEstimator.from_vehicle(VEHICLE, LyapunovMassParams(),
                                              VEHICLE.airframe_mass_kg, DT_S)
    # Tick 0: no controller terms yet: m_hat only follows the known rate (0).
    # (np.testing.assert_equal: the NaN std of each is equal to the other's.)
    np.testing.assert_equal(stage.step(t(0), odometry(), None), core.update(None, None, 1.0))
    assert stage.mass_kg == VEHICLE.airframe_mass_kg
    for i, k in enumerate(range(EVERY, 20 * EVERY, EVERY)):
        terms = AltitudeTermsSample(t(k - POSITION_EVERY), 0.3 + 0.01 * i, G + 0.5, 0.1)
        estimate = stage.step(t(k), odometry(), terms)
        np.testing.assert_equal(estimate, core.update(terms.z8_m_s, terms.bracket_z_m_s2, 1.0))
        assert stage.last_stale_age_s is None
    assert stage.mass_kg > VEHICLE.airframe_mass_kg + 0.5   # z8 B_z > 0: m_hat grows
    # A plain tuple is as good as the sample type (the offline engine passes one).
    k = 20 * EVERY
    plain = (t(k - POSITION_EVERY), 0.2, G, 0.0)
    np.testing.assert_equal(stage.step(t(k), odometry(), plain), core.update(0.2, G, 1.0))


def test_lyapunov_refuses_terms_older_than_the_limit():
    stage = make_stage(method='lyapunov', terms_max_age_s=0.05)
    stage.step(t(0), odometry(), None)
    old = (t(0), 1.0, G, 0.0)
    before = stage.mass_kg
    estimate = stage.step(t(50), odometry(), old)        # 0.1 s old
    assert estimate.mass_kg == before                   # not integrated
    assert stage.stale_terms == 1
    assert stage.last_stale_age_s == pytest.approx(0.1)
    fresh = (t(50 - POSITION_EVERY), 1.0, G, 0.0)
    assert stage.step(t(55), odometry(), fresh).mass_kg == pytest.approx(before + DT_S * G)
    assert stage.last_stale_age_s is None


def test_lyapunov_ignores_wrench_commands():
    stage = make_stage(method='lyapunov')
    stage.add_wrench(t(0), (300.0, 0.0, 0.0, 0.0), odometry())
    assert stage.step(t(0), odometry(), None).mass_kg == VEHICLE.airframe_mass_kg


# -- kalman ---------------------------------------------------------------------
def test_kalman_mean_thrust_is_over_the_commands_in_the_previous_period_with_their_attitude():
    """H = mean U1 cos(phi) cos(theta) over [t_prev, t_k), each with its own tick's attitude."""
    stage = make_stage(method='kalman')
    core = HoverThrustKalmanFilter.from_vehicle(VEHICLE, HoverThrustKfParams(),
                                                VEHICLE.airframe_mass_kg, DT_S)
    true_mass_kg = 20.0
    thrusts = [200.0, 205.0, 210.0, 195.0, 190.0]
    attitudes = [(0.0, 0.0), (0.1, 0.0), (0.0, -0.2), (0.05, 0.05), None]
    vz0 = 0.0
    assert stage.step(t(0), odometry(1.0, vz0), None) == core.update(vz0, None, 1.0)
    for i, (thrust_n, attitude) in enumerate(zip(thrusts, attitudes)):
        odom = None if attitude is None else odometry(1.0, 0.0, *attitude)
        stage.add_wrench(t(i), (thrust_n, 0.1, 0.2, 0.3), odom)
    # A command stamped before the previous tick is outside the period: refused.
    assert not stage.add_wrench(t(0) - 1, (1000.0, 0.0, 0.0, 0.0), None)
    assert stage.refused_wrenches == 1
    current = (0.02, -0.03)              # attitude of tick 5: used for the unpaired command
    paired = sum(u * math.cos(a[0]) * math.cos(a[1]) for u, a in zip(thrusts, attitudes[:-1]))
    mean = (paired + thrusts[-1] * math.cos(current[0]) * math.cos(current[1])) / len(thrusts)
    vz1 = (mean / true_mass_kg - G) * DT_S
    odom = odometry(1.0 + 0.5 * vz1 * DT_S, vz1, *current)
    estimate = stage.step(t(EVERY), odom, None)
    expected = core.update(world_vz(odom), mean, odom[0][2])
    # The same arithmetic (the attitudes go through the odometry's quaternion).
    assert estimate == pytest.approx(expected, rel=1e-14)
    assert core.status.fused                                  # it learnt from this period
    assert estimate.mass_kg > VEHICLE.airframe_mass_kg + 0.1  # toward 20 kg


def test_kalman_learns_nothing_without_commands_in_the_period():
    stage = make_stage(method='kalman')
    stage.step(t(0), odometry(1.0, 0.0), None)
    estimate = stage.step(t(EVERY), odometry(1.0, -0.1), None)
    assert estimate.mass_kg == VEHICLE.airframe_mass_kg
    assert stage.estimator.status.learning is False


def test_kalman_refuses_commands_out_of_stamp_order_or_of_the_period():
    stage = make_stage(method='kalman')
    stage.step(t(0), odometry(), None)
    assert stage.add_wrench(t(1), (200.0, 0.0, 0.0, 0.0), odometry())
    assert not stage.add_wrench(t(1), (300.0, 0.0, 0.0, 0.0), odometry())    # repeated
    assert not stage.add_wrench(t(0) + 1, (300.0, 0.0, 0.0, 0.0), odometry())    # older
    assert stage.refused_wrenches == 2
    assert 'not after the previous one' in stage.last_refusal
    # The command of the estimator tick itself belongs to the next period: a
    # caller that hands it over early makes the step fail, and the estimate is held.
    assert stage.add_wrench(t(EVERY), (200.0, 0.0, 0.0, 0.0), odometry())
    before = stage.mass_kg
    with pytest.raises(ValueError, match='at or after the estimator step'):
        stage.step(t(EVERY), odometry(), None)
    assert stage.mass_kg == before
    # Its commands are dropped with the refused step; the next step learns nothing
    # (no whole period behind it) and the one after learns again.
    stage.add_wrench(t(EVERY + 1), (300.0, 0.0, 0.0, 0.0), odometry())
    stage.step(t(2 * EVERY), odometry(), None)
    assert not stage.estimator.status.learning
    stage.add_wrench(t(2 * EVERY + 1), (300.0, 0.0, 0.0, 0.0), odometry())
    stage.step(t(3 * EVERY), odometry(), None)
    assert stage.estimator.status.learning


def test_a_non_finite_state_is_refused_and_the_estimate_held():
    for method, field in (('lyapunov', 'mass_kg'), ('kalman', 'variance')):
        stage = make_stage(method=method)
        stage.step(t(0), odometry(), None)
        held = stage.mass_kg
        stage.record['state'][method][field] = math.nan
        with pytest.raises(ValueError, match='estimator state'):
            stage.step(t(EVERY), odometry(), (t(0), 0.1, G, 0.0))
        assert stage.mass_kg == held


def test_the_node_s_window_hands_over_only_what_is_before_the_tick():
    window = StampedWindow(3)
    for stamp in (20, 0, 10, 30):            # beyond the capacity the oldest goes
        window.add(stamp, f'w{stamp}')
    assert window.get(0) is None
    assert window.take_before(30) == [(10, 'w10'), (20, 'w20')]
    assert len(window) == 1 and window.get(30) == 'w30'   # waits for the next tick


# -- Eq. (33): a from the commanded flows --------------------------------------
def _released_by_quadrature(points, start_s, t_s):
    """The release of a piecewise-linear rate up to t_s by adaptive quadrature
    (independent of the closed form under test)."""
    from scipy.integrate import quad
    times = [start_s + tau for tau, _ in points]
    rates = [r for _, r in points]

    def rate(time_s):
        if time_s < times[0]:
            return 0.0
        if time_s >= times[-1]:
            return rates[-1]
        return float(np.interp(time_s, times, rates))
    if t_s <= times[0]:
        return 0.0
    return quad(rate, times[0], t_s, points=[x for x in times if x < t_s], limit=200)[0]


def test_with_a_from_the_flow_m_hat_loses_exactly_what_the_profile_releases():
    """No controller terms: Eq. (34) is m_hat_dot = a, so m_hat = m0 - C(t) at every tick."""
    points = [(0.0, 0.0), (30.0, 0.2), (60.0, 0.3), (90.0, 0.0)]     # 15 kg in all
    stage = make_stage(mass_rate_from_flow=True, initial_mass_kg=25.0)
    stage.flow.add(int(10e9), points)
    worst = 0.0
    for k in range(0, round(105.0 / SCHEDULE.tick_period_s) + 1, EVERY):
        estimate = stage.step(t(k), odometry(), None)
        expected = 25.0 - _released_by_quadrature(points, 10.0, t(k) * 1e-9)
        worst = max(worst, abs(estimate.mass_kg - expected))
    assert worst < 1e-9
    assert estimate.mass_kg == pytest.approx(10.0, abs=1e-9)


def test_a_later_flow_takes_over_at_its_stamp_and_a_is_zero_without_flows():
    stage = make_stage(mass_rate_from_flow=True, initial_mass_kg=20.0)
    assert stage.known_mass_rate_kg_s(t(1000)) == 0.0
    stage.flow.add(int(2e9), [(0.0, 0.5)])
    stage.flow.add(int(4e9) + 5_000_000, [(0.0, 0.0)])     # stop mid-period
    for k in range(0, round(6.0 / SCHEDULE.tick_period_s) + 1, EVERY):
        estimate = stage.step(t(k), odometry(), None)
    assert estimate.mass_kg == pytest.approx(20.0 - 0.5 * 2.005, abs=1e-12)
    assert len(stage.flow) == 1           # the superseded profile is gone
    with pytest.raises(ValueError, match='out of time order'):
        stage.flow.add(int(3e9), [(0.0, 0.1)])


def test_with_controller_terms_the_flow_rate_adds_to_the_gradient_term():
    """m_hat_dot = a + gamma z8 B_z (Eq. 34): one step with both."""
    stage = make_stage(mass_rate_from_flow=True, initial_mass_kg=20.0)
    stage.flow.add(0, [(0.0, 0.3)])
    stage.step(t(0), odometry(), None)
    terms = AltitudeTermsSample(t(0), 0.2, G, 0.0)
    estimate = stage.step(t(EVERY), odometry(), terms)
    gamma = LyapunovMassParams().gamma
    assert estimate.mass_kg == pytest.approx(20.0 + (-0.3 + gamma * 0.2 * G) * DT_S, abs=1e-12)
