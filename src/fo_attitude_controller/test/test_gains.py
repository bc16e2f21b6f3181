"""Gains dataclasses and the parameter mapping: validation names the field."""

import dataclasses
import math

import pytest

from fo_attitude_controller.gains import (
    AntiWindupConfig, FOAttitudeGains, FOPDGains, FOPIGains, FractionalMethodConfig,
    GainsError, PIDAngleGains, PIDAttitudeGains, PIDRateGains, fo_gains_from_mapping,
    gains_to_mapping, parameter_descriptions, pid_gains_from_mapping)

BUILDERS = {'fo': (FOAttitudeGains, fo_gains_from_mapping),
            'pid': (PIDAttitudeGains, pid_gains_from_mapping)}


def _numeric_keys(gains):
    return [k for k, v in gains_to_mapping(gains).items()
            if isinstance(v, float)]


@pytest.mark.parametrize('kind', BUILDERS)
def test_defaults_are_valid_and_round_trip(kind):
    cls, build = BUILDERS[kind]
    default = cls().validate(dt_s=0.002)
    mapping = gains_to_mapping(default)
    assert build(mapping) == default
    assert build({}) == default
    changed = build({'roll_angle.kp': 7.5})
    assert changed.roll_angle.kp == 7.5
    assert changed.pitch_angle == default.pitch_angle


def test_fo_mapping_keys_and_defaults():
    m = gains_to_mapping(FOAttitudeGains())
    assert m['roll_angle.lambda'] == FOAttitudeGains().roll_angle.lambda_
    assert {'roll_angle.kp', 'roll_angle.ki', 'roll_angle.lambda',
            'roll_angle.rate_limit_rad_s', 'yaw_rate.kp', 'yaw_rate.kd', 'yaw_rate.mu',
            'yaw_rate.d_filter_tc_s', 'yaw_rate.torque_limit_n_m', 'anti_windup.mode',
            'anti_windup.tracking_bandwidth_rad_s', 'fractional.method',
            'fractional.oustaloup_low_rad_s', 'fractional.oustaloup_high_rad_s',
            'fractional.oustaloup_n', 'fractional.oustaloup_prewarp_rad_s',
            'fractional.gl_memory_s'} <= set(m)
    assert len(m) == 3 * 4 + 3 * 5 + 2 + 6


@pytest.mark.parametrize('kind', BUILDERS)
def test_nan_is_rejected_naming_the_field(kind):
    cls, build = BUILDERS[kind]
    keys = _numeric_keys(cls())
    assert len(keys) > 20
    for key in keys:
        with pytest.raises(GainsError) as info:
            build({key: math.nan})
        assert info.value.key == key
        assert key in str(info.value) and 'nan' in str(info.value)


@pytest.mark.parametrize('kind', BUILDERS)
@pytest.mark.parametrize('leaf', ('kp', 'ki', 'kd'))
def test_negative_gains_are_rejected(kind, leaf):
    cls, build = BUILDERS[kind]
    keys = [k for k in gains_to_mapping(cls()) if k.endswith('.' + leaf)]
    assert keys
    for key in keys:
        with pytest.raises(GainsError, match=rf'^{key}: must be >= 0, got -0.1$'):
            build({key: -0.1})


@pytest.mark.parametrize('key', ('roll_angle.lambda', 'yaw_angle.lambda', 'pitch_rate.mu'))
@pytest.mark.parametrize('value', (0.0, 2.0, -0.5, 2.5, 0, math.inf))
def test_orders_outside_open_interval_are_rejected(key, value):
    with pytest.raises(GainsError) as info:
        fo_gains_from_mapping({key: value})
    assert info.value.key == key
    assert key in str(info.value)


@pytest.mark.parametrize('value', (1e-6, 0.5, 1, 1.0, 1.999))
def test_orders_inside_interval_are_accepted(value):
    g = fo_gains_from_mapping({'roll_angle.lambda': value, 'roll_rate.mu': value})
    assert g.roll_angle.lambda_ == value and g.roll_rate.mu == value
    assert isinstance(g.roll_angle.lambda_, float)


@pytest.mark.parametrize('kind, key', [
    ('fo', 'roll_angle.kpp'),
    ('fo', 'rol_angle.kp'),
    ('fo', 'kp'),
    ('fo', 'roll_rate.ki'),            # the FO rate loop is a PD
    ('fo', 'fractional.oustaloup_N'),
    ('pid', 'roll_angle.lambda'),      # the PID has no fractional orders
    ('pid', 'fractional.method'),
    ('pid', 'anti_windup.gain'),
])
def test_unknown_keys_are_rejected(kind, key):
    _, build = BUILDERS[kind]
    with pytest.raises(GainsError, match='unknown parameter') as info:
        build({key: 1.0})
    assert info.value.key == key
    assert str(info.value).startswith(key + ':')


@pytest.mark.parametrize('key, value, problem', [
    ('roll_angle.kp', True, 'must be a number'),
    ('roll_angle.kp', '1.0', 'must be a number'),
    ('roll_angle.kp', None, 'must be a number'),
    ('fractional.oustaloup_n', 5.0, 'must be an integer'),
    ('fractional.oustaloup_n', True, 'must be an integer'),
    ('fractional.oustaloup_n', 0, 'integer in [1, 20]'),
    ('fractional.method', 1, 'must be a string'),
    ('fractional.method', 'tustin', 'must be one of oustaloup, grunwald_letnikov'),
    ('anti_windup.mode', 'freeze', 'must be one of'),
    ('anti_windup.tracking_bandwidth_rad_s', 0.0, 'must be > 0'),
    ('fractional.oustaloup_low_rad_s', 0.0, 'must be > 0'),
    ('fractional.oustaloup_high_rad_s', 1e-4, 'must be > oustaloup_low_rad_s'),
    ('fractional.gl_memory_s', 0.0, 'must be in (0, 600] s'),
    ('fractional.gl_memory_s', 1e4, 'must be in (0, 600] s'),
    ('roll_rate.d_filter_tc_s', -0.001, 'must be >= 0'),
    ('roll_rate.torque_limit_n_m', 0.0, 'must be > 0'),
    ('pitch_angle.rate_limit_rad_s', -1.0, 'must be > 0'),
    ('pitch_angle.rate_limit_rad_s', math.nan, 'must be a number'),
])
def test_bad_values_are_rejected_with_reason(key, value, problem):
    with pytest.raises(GainsError) as info:
        fo_gains_from_mapping({key: value})
    assert info.value.key == key
    assert info.value.value is value or info.value.value == value
    assert problem in str(info.value)


def test_infinite_limits_mean_no_limit():
    g = fo_gains_from_mapping({'roll_rate.torque_limit_n_m': math.inf,
                               'roll_angle.rate_limit_rad_s': math.inf})
    assert g.roll_rate.torque_limit_n_m == math.inf


def test_nested_mapping_is_flattened():
    g = pid_gains_from_mapping({'yaw_rate': {'kp': 0.7, 'ki': 0.2},
                                'anti_windup': {'mode': 'back_calculation'}})
    assert g.yaw_rate.kp == 0.7 and g.yaw_rate.ki == 0.2
    assert g.anti_windup.mode == 'back_calculation'
    with pytest.raises(GainsError, match='yaw_rate.kq'):
        pid_gains_from_mapping({'yaw_rate': {'kq': 0.7}})


def test_mapping_must_be_a_mapping():
    with pytest.raises(GainsError, match='must be a mapping'):
        fo_gains_from_mapping([('roll_angle.kp', 1.0)])


def test_dataclasses_validate_standalone_and_are_frozen():
    with pytest.raises(GainsError, match=r'^kp: must be >= 0, got -1\.0$'):
        FOPIGains(kp=-1.0).validate()
    with pytest.raises(GainsError, match=r'^lambda: fractional order'):
        FOPIGains(lambda_=3.0).validate()
    with pytest.raises(GainsError, match=r'^roll_rate.mu:'):
        FOAttitudeGains(roll_rate=FOPDGains(mu=0.0)).validate()
    with pytest.raises(GainsError, match=r'^yaw_rate.kd:'):
        PIDAttitudeGains(yaw_rate=PIDRateGains(kd=math.nan)).validate()
    with pytest.raises(GainsError, match=r'^pitch_angle.ki:'):
        PIDAttitudeGains(pitch_angle=PIDAngleGains(ki=-2.0)).validate()
    with pytest.raises(dataclasses.FrozenInstanceError):
        FOPIGains().kp = 3.0
    assert issubclass(GainsError, ValueError)


def test_rate_dependent_checks_need_dt():
    aw = AntiWindupConfig(tracking_bandwidth_rad_s=400.0)
    aw.validate()                                      # fine without a rate
    with pytest.raises(GainsError, match='tracking_bandwidth_rad_s.*0.5 / dt_s'):
        aw.validate('anti_windup', dt_s=0.002)
    frac = FractionalMethodConfig(gl_memory_s=0.001)
    frac.validate()
    with pytest.raises(GainsError, match='gl_memory_s: must be at least one sample'):
        frac.validate('fractional', dt_s=0.002)
    with pytest.raises(GainsError, match='dt_s'):
        FOAttitudeGains().validate(dt_s=-1.0)
    assert FractionalMethodConfig().gl_memory_samples(0.002) == 1250


@pytest.mark.parametrize('kind', BUILDERS)
def test_every_key_has_a_description_with_unit(kind):
    cls, _ = BUILDERS[kind]
    desc = parameter_descriptions(cls())
    assert set(desc) == set(gains_to_mapping(cls()))
    for key, text in desc.items():
        assert text, key
        if key.endswith(('_rad_s', '_n_m', '_s')) or key.split('.')[-1] in ('kp', 'ki', 'kd'):
            assert '[' in text and ']' in text, key
