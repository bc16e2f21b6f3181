"""Configuration files: the shipped ones load; bad ones name file, key and problem."""

import math
from pathlib import Path

import pytest
import yaml

from quad_common.config import ConfigError, load_schedule, load_vehicle, load_yaml_file
from quad_common.kernel_math import wrap_angle_rad

CONFIG = Path(__file__).resolve().parents[3] / 'config'


def test_shipped_vehicle_is_table_1_and_can_climb_at_full_load():
    v = load_vehicle(CONFIG / 'vehicle.yaml')
    assert v.inertia_kg_m2 == (6.228e-3, 6.228e-3, 11.21e-3)
    assert (v.airframe_mass_kg, v.max_takeoff_mass_kg) == (9.0, 25.0)
    assert (v.arm_length_m, v.thrust_coeff_n_s2, v.drag_torque_coeff_n_m_s2) == \
        (0.232, 3.13e-5, 7.5e-7)
    thrust_to_weight = v.max_thrust_n / (v.max_takeoff_mass_kg * v.gravity_m_s2)
    assert thrust_to_weight == pytest.approx(2.0, abs=0.01)


def test_shipped_schedule_is_the_design_default():
    s = load_schedule(CONFIG / 'schedule.yaml')
    assert s.tick_ns == 2_000_000
    assert s.physics_dt_s == pytest.approx(1e-3)
    assert s.rate_hz(s.position_every_ticks) == pytest.approx(100.0)
    assert s.tick_at_or_after(0) == 0
    assert s.tick_at_or_after(1) == 1
    assert s.tick_at_or_after(4_000_000) == 2


def _write(tmp_path, data):
    path = tmp_path / 'vehicle.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _vehicle_dict():
    return yaml.safe_load((CONFIG / 'vehicle.yaml').read_text())


@pytest.mark.parametrize('mutate, key, problem', [
    (lambda d: d['vehicle'].pop('arm_length_m'), 'vehicle.arm_length_m', 'missing'),
    (lambda d: d['vehicle'].update(arm_lenght_m=1.0), 'vehicle.arm_lenght_m', 'unknown key'),
    (lambda d: d['vehicle'].update(airframe_mass_kg='nine'), 'vehicle.airframe_mass_kg',
     'must be a number'),
    (lambda d: d['vehicle'].update(inertia_kg_m2=[1, 2]), 'vehicle.inertia_kg_m2',
     'list of 3'),
    (lambda d: d['vehicle'].update(rotor_speed_max_rad_s=1000.0),
     'vehicle.rotor_speed_max_rad_s', 'cannot climb'),
    (lambda d: d['vehicle'].update(max_takeoff_mass_kg=5.0), 'vehicle.max_takeoff_mass_kg',
     '>= airframe_mass_kg'),
    (lambda d: d['vehicle'].update(gravity_m_s2=float('nan')), 'vehicle.gravity_m_s2',
     'finite'),
])
def test_invalid_vehicle_names_file_key_and_problem(tmp_path, mutate, key, problem):
    data = _vehicle_dict()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_vehicle(path)
    assert str(path) in str(err.value)
    assert err.value.key == key
    assert problem in str(err.value)


def test_malformed_yaml_and_missing_file(tmp_path):
    bad = tmp_path / 'vehicle.yaml'
    bad.write_text('vehicle: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_vehicle(bad)
    with pytest.raises(ConfigError, match='cannot read file'):
        load_vehicle(tmp_path / 'absent.yaml')


def test_a_key_given_twice_is_refused_with_both_lines(tmp_path):
    # PyYAML keeps the last of two equal keys without a word; a gain added to a
    # file that already lists it must not fly one of the two values silently.
    path = tmp_path / 'params.yaml'
    path.write_text('/quad/node:\n  ros__parameters:\n    kp: 1.0\n    ki: 2.0\n'
                    '    kp: 3.0\n')
    with pytest.raises(ConfigError) as err:
        load_yaml_file(path)
    assert str(err.value) == f"{path}: found the key 'kp' twice (lines 3 and 5)"
    # The same key in two different mappings is no duplicate.
    path.write_text('a: {kp: 1}\nb: {kp: 2}\n')
    assert load_yaml_file(path) == {'a': {'kp': 1}, 'b': {'kp': 2}}


def test_yaml_parse_cache_sees_edits_and_hands_out_copies(tmp_path):
    # load_yaml_file memoises parses by the file's text (hundreds of offline
    # runs read the same parameter file): an edit must be seen at once, and a
    # caller changing its result must not change the next caller's.
    path = tmp_path / 'params.yaml'
    path.write_text('a: {b: 1}\n')
    first = load_yaml_file(path)
    first['a']['b'] = 99
    assert load_yaml_file(path) == {'a': {'b': 1}}
    path.write_text('a: {b: 2}\n')
    assert load_yaml_file(path) == {'a': {'b': 2}}
    path.write_text('a: {b: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_yaml_file(path)


def test_the_one_angle_wrap_maps_to_minus_pi_exclusive_pi_inclusive():
    assert wrap_angle_rad(math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle_rad(0.25) == pytest.approx(0.25)
