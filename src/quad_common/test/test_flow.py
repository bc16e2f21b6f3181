"""The exact flow integral the plant and the mass estimator share."""

import math

import pytest
from scipy.integrate import quad

from quad_common import flow

POINTS = [(0.0, 0.0), (2.0, 0.4), (5.0, 0.1), (6.0, 0.1)]   # then held at 0.1 kg/s
START_S = 3.0


def rate(time_s):
    tau = time_s - START_S
    if tau <= 0.0:
        return 0.0
    for (t0, r0), (t1, r1) in zip(POINTS, POINTS[1:]):
        if tau < t1:
            return r0 + (r1 - r0) * (tau - t0) / (t1 - t0)
    return POINTS[-1][1]


@pytest.mark.parametrize('time_s', [0.0, 3.0, 4.0, 5.0, 6.5, 8.0, 9.0, 12.0])
def test_cumulative_release_is_the_integral_of_the_rate(time_s):
    table = flow.flow_table(START_S, POINTS)
    expected = quad(rate, 0.0, time_s, points=[START_S + t for t, _ in POINTS], limit=200)[0] \
        if time_s > 0 else 0.0
    assert flow.table_cumulative_kg(table, 0, time_s) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize('mass_kg', [0.1, 0.4, 1.0, 1.15, 2.0])
def test_time_of_cumulative_inverts_the_release(mass_kg):
    table = flow.flow_table(START_S, POINTS)
    t_s = flow.table_time_of_cumulative_s(table, 0, mass_kg)
    assert flow.table_cumulative_kg(table, 0, t_s) == pytest.approx(mass_kg, abs=1e-12)


def test_a_profile_that_stops_never_reaches_more_than_it_releases():
    table = flow.flow_table(0.0, [(0.0, 1.0), (1.0, 0.0)])
    assert flow.table_cumulative_kg(table, 0, 10.0) == 0.5
    assert flow.table_time_of_cumulative_s(table, 0, 0.6) == math.inf


def test_the_table_is_read_only_and_bounded():
    table = flow.flow_table(0.0, [(0.0, 1.0)])
    with pytest.raises(ValueError):
        table['start_s'] = 1.0
    with pytest.raises(ValueError, match='1 to 64 points'):
        flow.flow_table(0.0, [(float(i), 1.0) for i in range(flow.FLOW_CAPACITY + 1)])
    with pytest.raises(ValueError, match='1 to 64 points'):
        flow.flow_table(0.0, [])
