"""Variable mass: exact flow integral, tank empty, airdrop, input checks.

The payload is the plant's (:class:`~quad_sim.plant.model.Plant` resting on the
ground, 9 kg airframe, 16 kg capacity), stepped by its compiled kernel.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from quad_common.config import load_vehicle
from quad_sim.plant.payload import (DropError, FlowProfile, FlowProfileError, PayloadError,
                                    PayloadMassError)
from quad_sim.plant.model import Plant

VEHICLE = load_vehicle()


def payload_model(payload_kg, time_s=0.0):
    """A plant resting on the ground with ``payload_kg`` on board, its clock at ``time_s``."""
    plant = Plant(VEHICLE, payload_kg=payload_kg)
    plant.advance(time_s)
    return plant

# Rate profile: 0.1 kg/s at t = 2 s, up to 0.3 at 12 s, down to 0.05 at 22 s, held.
START_S = 2.0
POINTS = ((0.0, 0.1), (10.0, 0.3), (20.0, 0.05))


def rate_reference(t):
    """Independent piecewise-linear rate: zero before start, held after the last."""
    tau = t - START_S
    if tau < 0:
        return 0.0
    return float(np.interp(tau, [p[0] for p in POINTS], [p[1] for p in POINTS]))


def released_reference(t0, t1):
    breaks = [START_S + p[0] for p in POINTS if t0 < START_S + p[0] < t1]
    value, _ = quad(rate_reference, t0, t1, points=breaks or None, epsabs=1e-14, epsrel=1e-13)
    return value


def test_cumulative_is_exact_integral_of_rate():
    prof = FlowProfile(START_S, POINTS)
    for t in (0.0, 1.0, 2.0, 2.5, 7.3, 12.0, 15.0, 22.0, 30.0, 100.0):
        assert prof.cumulative_kg(t) == pytest.approx(released_reference(0.0, t), abs=1e-12)
        assert prof.rate_kg_s(t) == pytest.approx(rate_reference(t), abs=1e-15)
    # hand check: trapezoids 10 * 0.2 + 10 * 0.175 = 3.75 kg by 22 s, then 0.05 kg/s
    assert prof.cumulative_kg(22.0) == pytest.approx(3.75, abs=1e-15)
    assert prof.cumulative_kg(32.0) == pytest.approx(4.25, abs=1e-14)
    assert prof.released_kg(5.0, 17.0) == pytest.approx(released_reference(5.0, 17.0), abs=1e-12)


def test_single_point_is_constant_rate_from_then_on():
    prof = FlowProfile(3.0, [(0.0, 0.2)])
    assert prof.rate_kg_s(2.999) == 0.0
    assert prof.rate_kg_s(3.0) == 0.2 and prof.rate_kg_s(1e6) == 0.2
    assert prof.cumulative_kg(13.0) == pytest.approx(2.0, abs=1e-15)
    assert FlowProfile.constant(3.0, 0.2) == prof


def test_rate_is_zero_before_the_first_point():
    prof = FlowProfile(1.0, [(2.0, 0.5), (4.0, 0.5)])
    assert prof.rate_kg_s(2.9) == 0.0 and prof.cumulative_kg(3.0) == 0.0
    assert prof.cumulative_kg(5.0) == pytest.approx(1.0, abs=1e-15)


def test_time_of_cumulative_inverts_cumulative():
    prof = FlowProfile(START_S, POINTS)
    for m in (1e-6, 0.3, 1.0, 2.0, 3.0, 3.75, 4.0, 10.0):
        t = prof.time_of_cumulative_s(m)
        assert prof.cumulative_kg(t) == pytest.approx(m, abs=1e-12)
    assert FlowProfile(0.0, [(0.0, 1.0), (1.0, 0.0)]).time_of_cumulative_s(0.6) == math.inf


def test_flow_empties_at_commanded_rate_and_stops_at_airframe_mass():
    model = payload_model(4.0)
    model.set_flow(FlowProfile(START_S, POINTS))
    empty_at = None
    for k in range(1, 17):
        t = k * 2.5
        hit = model.advance_steps(2500).payload_empty_time_s
        if hit is not None:
            empty_at = hit
        expected = max(0.0, 4.0 - released_reference(0.0, t))
        assert model.payload_kg == pytest.approx(expected, abs=1e-11)
    # 3.75 kg by 22 s, the last 0.25 kg at 0.05 kg/s: empty at 27 s exactly.
    assert empty_at == pytest.approx(27.0, abs=1e-12)
    assert model.payload_empty_time_s == empty_at
    assert model.payload_kg == 0.0 and model.mass_kg == 9.0
    model.advance(60.0)
    assert model.mass_kg == 9.0


def test_flow_set_late_does_not_release_retroactively():
    model = payload_model(16.0, time_s=10.0)
    model.set_flow(FlowProfile.constant(0.0, 0.5))
    assert model.payload_kg == 16.0
    model.advance(2.0)
    assert model.payload_kg == pytest.approx(15.0, abs=1e-14)


def test_drop_reduces_mass_at_once_and_combines_with_flow():
    model = payload_model(16.0)
    assert model.mass_kg == 25.0
    assert model.drop_payload(2.5) == 22.5
    assert model.payload_kg == 13.5
    model.set_flow(FlowProfile.constant(0.0, 0.1))
    model.advance(10.0)
    assert model.payload_kg == pytest.approx(12.5, abs=1e-12)
    model.drop_payload(2.5)
    model.advance(10.0)
    assert model.payload_kg == pytest.approx(9.0, abs=1e-12)
    # the whole remainder may be dropped; then the mass is the airframe's
    model.drop_payload(model.payload_kg)
    assert model.mass_kg == 9.0 and model.payload_empty_time_s == pytest.approx(20.0, abs=1e-12)


def test_drop_exactly_remaining_tolerates_round_off():
    model = payload_model(2.5)
    model.drop_payload(2.5 + 1e-12)
    assert model.payload_kg == 0.0


@pytest.mark.parametrize('bad', [-0.1, float('nan'), float('inf'), 16.5, True, 'x'])
def test_invalid_drop_rejected_naming_value(bad):
    model = payload_model(16.0)
    with pytest.raises(DropError) as info:
        model.drop_payload(bad)
    assert isinstance(info.value, ValueError) and isinstance(info.value, PayloadError)
    assert repr(bad) in str(info.value) or str(bad) in str(info.value)
    assert model.payload_kg == 16.0


@pytest.mark.parametrize('points, fragment', [
    ([(0.0, -0.1)], 'rate_kg_s must be >= 0'),
    ([(0.0, float('nan'))], 'finite'),
    ([(0.0, 0.1), (1.0, float('inf'))], 'finite'),
    ([(0.0, 0.1), (0.0, 0.2)], 'increase strictly'),
    ([(-1.0, 0.1)], 'time_from_start_s must be >= 0'),
    ([], 'at least one'),
    ([(0.0,)], 'point 0'),
])
def test_invalid_flow_profile_rejected(points, fragment):
    with pytest.raises(FlowProfileError, match=fragment) as info:
        FlowProfile(0.0, points)
    assert isinstance(info.value, ValueError)


def test_invalid_payload_masses_rejected():
    with pytest.raises(PayloadMassError, match='payload_kg'):
        Plant(VEHICLE, payload_kg=17.0)
    with pytest.raises(PayloadMassError, match='payload_kg'):
        Plant(VEHICLE, payload_kg=-1.0)
    with pytest.raises(PayloadMassError, match='payload_kg'):
        Plant(VEHICLE, payload_kg=float('nan'))


def test_too_many_flow_points_rejected():
    with pytest.raises(FlowProfileError, match='more than'):
        FlowProfile(0.0, [(float(k), 0.1) for k in range(1000)])
