"""Closed loop: hover at (1, 1, 1) through airdrops and spraying (paper Fig. 8-9).

Hover start at (1, 1, 1), 25 kg, the estimators starting at the true 25 kg
(the vehicle has been hovering). Controller sets:

* ``fo_ib``: FOPID attitude + integral backstepping + Lyapunov law (Eq. 34);
* ``fo_ib_kf``: the same with the hover-thrust Kalman filter;
* ``pid``: PID cascade with the fixed nominal 25 kg;
  (these three fly the packages' default gains: the PID's are untuned);
* ``*_shipped``: the same with the gains of config/fo_ib.yaml and
  config/pid.yaml, read whole by :mod:`closed_loop` (one tuning run tuned
  both sets; ``fo_ib_kf_shipped`` flies fo_ib's with the filter's defaults).

Airdrop: 2.5 kg released every 10 s from t = 1 s, six times (25 -> 10 kg,
never below the 9 kg airframe). Metric: the largest |z - 1 m| in the 10 s
after each drop, and the scenarios' statistic, the largest change of its
0.5 s trailing mean (what the paper's "< 10 mm" is judged on). With the
default altitude gains (c7 4, c8 5, sigma 2, gamma 1) the Lyapunov set
deviates 30-54 mm and the Kalman set 11-19 mm: those two tests fail on
purpose (assertion messages give the numbers and the fix). A drop is an
acceleration step of Delta m g / m (1.1 m/s^2 at 22.5 kg, 2.45 m/s^2 at
10 kg); holding that to a few mm needs about 20 rad/s of disturbance
rejection bandwidth, which the defaults (poles at -4.2 +- 0.7j, -0.5; mass
adaptation ~2 rad/s at 25 kg) do not have.

Spraying: the paper's 16 kg over 90 s is shortened to 16 kg over 30 s (same
sin^2 bell shape, three times the rate: 1.07 kg/s peak; the deviation of an
adaptive loop to a ramp-like change scales with the rate, so this is
conservative). Metric: the largest |z - 1 m| during and 3 s after the flow.
The Lyapunov law is run both without (a = 0) and with the known rate a of
Eq. (33) (the average release rate over each estimator period).

The PID keeps 25 kg as its mass. With the defaults its altitude integral
is clamped at |ki I| = 0.3 * 2 = 0.6 m/s^2 (6 % of g), so beyond a ~1.5 kg
mass change it cannot bring the altitude back at all and only its
proportional term holds the vehicle (the paper: "cannot maintain z as a
constant"). Tuned (ki 33, |I| up to 10 m s: |ki I| up to 335 m/s^2) its
integral carries every drop and the whole spray.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

import closed_loop as cl
from ib_position_controller.reference import PositionReference
from quad_sim.analysis.metrics import worst_drop_change
from quad_sim.plant.payload import FlowProfile
from quad_sim.scenario import sin2_flow_points

REFERENCE = PositionReference.hold((1.0, 1.0, 1.0))
DROP_KG = 2.5
DROP_TIMES_S = tuple(1.0 + 10.0 * i for i in range(6))
DROP_WINDOW_S = 10.0
AIRDROP_DURATION_S = DROP_TIMES_S[-1] + 7.0
SPRAY_START_S = 1.0
SPRAY_KG = 16.0
SPRAY_DURATION_S = 30.0
SPRAY_RUN_S = SPRAY_START_S + SPRAY_DURATION_S + 3.0
SPRAY_TARGET_MM = 1.0
PAPER_MM = 10.0      # the paper's bound on a drop's effect on the altitude
SETS = ('fo_ib', 'fo_ib_kf', 'pid', 'fo_ib_shipped', 'fo_ib_kf_shipped', 'pid_shipped')


def _controllers(name: str):
    dt = cl.POSITION_DT_S
    shipped = name.endswith('_shipped')
    if name.startswith('pid'):
        att = cl.attitude_controller('pid', gains=cl.shipped_attitude_gains('pid') if shipped
                                     else None)
        return att, cl.pid_position(25.0, dt, **(cl.SHIPPED_PID_POSITION if shipped else {})), None
    att = cl.attitude_controller('fopid', gains=cl.shipped_attitude_gains('fopid') if shipped
                                 else None)
    position = cl.backstepping(dt, **(cl.SHIPPED_BACKSTEPPING if shipped else {}))
    if name.startswith('fo_ib_kf'):
        return att, position, cl.kalman(25.0, dt)
    return att, position, cl.lyapunov(25.0, dt, **(cl.SHIPPED_LYAPUNOV if shipped else {}))


@lru_cache(maxsize=None)
def airdrop(name: str) -> dict:
    """Six 2.5 kg drops; per drop: max |z - 1| (mm) and m_hat just before the next one."""
    att, position, estimator = _controllers(name)
    plant = cl.hover_plant((1.0, 1.0, 1.0))
    events = {t: (lambda p: p.drop_payload(DROP_KG)) for t in DROP_TIMES_S}
    tr = cl.fly(plant, att, AIRDROP_DURATION_S, position=position, estimator=estimator,
                reference=REFERENCE, events=events)
    dev, m_before, m_true, settle, d_before = [], [], [], [], []
    error_z = tr.position[:, 2] - REFERENCE.position_m[2]
    lowpassed = [worst_drop_change(tr.t, error_z, [t_drop]) * 1e3 for t_drop in DROP_TIMES_S]
    for t_drop in DROP_TIMES_S:
        sel = (tr.t >= t_drop) & (tr.t < t_drop + DROP_WINDOW_S)
        dz = tr.position[sel, 2] - REFERENCE.position_m[2]
        dev.append(float(np.max(np.abs(dz))) * 1e3)
        last = np.flatnonzero(sel)[-1]
        m_before.append(float(tr.m_hat[last]))
        m_true.append(float(tr.mass[last]))
        d_before.append(float(tr.d_hat[last, 2]))
        settle.append(cl.first_time_within(tr.t[sel], tr.m_hat[sel], tr.mass[last],
                                           0.01 * tr.mass[last]) - t_drop)
    return {'dev_mm': dev, 'lowpassed_mm': lowpassed, 'm_hat_kg': m_before, 'mass_kg': m_true,
            'd_hat_n': d_before, 'm_hat_1pct_s': settle, 'final_error_mm': float(dz[-1]) * 1e3}


@lru_cache(maxsize=None)
def spraying(name: str, known_rate: bool = False) -> dict:
    """16 kg sprayed over 30 s; max |z - 1| (mm) and max |m_hat - m| (kg)."""
    att, position, estimator = _controllers(name)
    plant = cl.hover_plant((1.0, 1.0, 1.0))
    points = sin2_flow_points(SPRAY_KG, SPRAY_DURATION_S, 31)
    profile = FlowProfile(SPRAY_START_S, points)
    dt = cl.POSITION_DT_S

    def rate(t):
        # Eq. (33)'s a for the step ending at t: the mean mass rate over that period.
        return -profile.released_kg(max(0.0, t - dt), t) / dt

    tr = cl.fly(plant, att, SPRAY_RUN_S, position=position, estimator=estimator,
                reference=REFERENCE, events={SPRAY_START_S: lambda p: p.set_flow(profile)},
                mass_rate=rate if known_rate else None)
    return {'dev_mm': float(np.max(np.abs(tr.position[:, 2] - 1.0))) * 1e3,
            'm_hat_error_kg': float(np.max(np.abs(tr.m_hat - tr.mass))),
            'final_mass_kg': float(tr.mass[-1]), 'final_m_hat_kg': float(tr.m_hat[-1]),
            'peak_rate_kg_s': max(r for _, r in points)}


@pytest.fixture(scope='module', autouse=True)
def report():
    """Print every measured number once (``pytest -s``)."""
    rows = []
    for name in SETS:
        r = airdrop(name)
        for i, t_drop in enumerate(DROP_TIMES_S):
            rows.append((name, t_drop, r['mass_kg'][i], r['dev_mm'][i], r['lowpassed_mm'][i],
                         r['m_hat_kg'][i], r['d_hat_n'][i], r['m_hat_1pct_s'][i]))
    print(cl.table(f'airdrop {DROP_KG} kg every 10 s from 25 kg, hover at (1, 1, 1)',
                   ('set', 't_drop_s', 'mass_after_kg', 'max|dz|_mm', 'lowpassed_mm',
                    'mhat_before_next', 'Dhat_z_N', 'mhat_1%_after_s'), rows))
    rows = []
    for name, known in [(n, False) for n in SETS] + [('fo_ib', True), ('fo_ib_shipped', True)]:
        r = spraying(name, known)
        rows.append((name + (' +a' if known else ''), r['dev_mm'], r['m_hat_error_kg'],
                     r['final_mass_kg'], r['final_m_hat_kg']))
    print(cl.table(f'spraying {SPRAY_KG} kg over {SPRAY_DURATION_S} s (sin^2, peak '
                   f'{spraying("pid")["peak_rate_kg_s"]:.3f} kg/s); +a = known rate in Eq. 34',
                   ('set', 'max|dz|_mm', 'max|mhat-m|_kg', 'mass_end', 'mhat_end'), rows))


@pytest.mark.parametrize('name', ('fo_ib', 'fo_ib_kf'))
def test_default_altitude_gains_are_too_slow_for_airdrops(name):
    """Why config/fo_ib.yaml raises c8 (and gamma) over the defaults.

    The default altitude loop (c7 4, c8 5, sigma_z 2) is ~5x too slow for the
    1.1-2.45 m/s^2 acceleration step of a 2.5 kg drop: the altitude moves
    30-54 mm (Lyapunov, gamma 1) or 11-19 mm (Kalman), beyond the paper's
    10 mm; the shipped gains (tuned) hold the low-passed change to 6.6-7.3 mm
    (test_airdrop_shipped_fo_ib_within_the_paper_bound).
    """
    r = airdrop(name)
    worst = max(r['dev_mm'])
    print(f'{name} default gains: deviations {[round(d, 1) for d in r["dev_mm"]]} mm')
    assert worst > PAPER_MM, (
        f'{name}: the default gains now hold the drops to {worst:.1f} mm; the flight gains '
        'are no longer needed')


def test_airdrop_shipped_fo_ib_within_the_paper_bound():
    """Shipped fo_ib: every drop moves the low-passed altitude < 10 mm (paper; 6.6-7.3).

    The raw peak, the first 0.5 s of the recovery, is 9.4-13.3 mm (larger
    as the vehicle gets lighter: the same 2.5 kg is a larger acceleration
    step). m_hat tracks the mass up to the share of each drop that D_hat
    takes (gamma g^2 : zeta_z = 1943 : 28; mass and a vertical force are not
    separable in hover): 0.2 % high after the first drop, 2.4 % after six.
    """
    r = airdrop('fo_ib_shipped')
    assert max(r['lowpassed_mm']) < PAPER_MM, (
        f'low-passed {[round(d, 2) for d in r["lowpassed_mm"]]} mm, paper {PAPER_MM} mm')
    assert max(r['dev_mm']) < 15.0, f'raw {[round(d, 2) for d in r["dev_mm"]]} mm'
    for m_hat, m, d_hat in zip(r['m_hat_kg'], r['mass_kg'], r['d_hat_n']):
        assert m_hat == pytest.approx(m + d_hat / cl.G, abs=0.01), (
            f'm_hat {m_hat:.4f} kg, m {m} kg, D_hat {d_hat:.4f} N')
        assert m_hat == pytest.approx(m, rel=0.03), f'm_hat {m_hat:.3f} kg vs {m} kg'


def test_airdrop_tuned_pid_carries_each_drop_with_its_integral():
    """Shipped pid (tuned, nominal 25 kg): 11.2-11.4 mm per drop, beyond the paper's 10 mm.

    Its altitude integral (ki 33, |I| up to 10 m s) carries every drop, so the
    change does not grow as the mass falls from 25 to 10 kg; the shipped
    fo_ib moves less at every drop (6.6-7.3 mm).
    """
    pid, fo = airdrop('pid_shipped'), airdrop('fo_ib_shipped')
    assert PAPER_MM < min(pid['lowpassed_mm']) and max(pid['lowpassed_mm']) < 15.0
    assert max(pid['lowpassed_mm']) - min(pid['lowpassed_mm']) < 0.5
    for d_pid, d_fo in zip(pid['lowpassed_mm'], fo['lowpassed_mm']):
        assert d_fo < d_pid, f'fo_ib {d_fo:.2f} mm, pid {d_pid:.2f} mm'


def test_airdrop_default_mass_bias_is_the_disturbance_share():
    """Default gains: m_hat - m = D_hat / g after every drop (non-separable in hover).

    Each drop's force change is split gamma g^2 : zeta_z = 96 : 1 between
    m_hat and D_hat (test_closed_loop_separability); D_hat keeps ~0.27 N per
    drop, so m_hat ends 0.17 kg (1.7 %) high after six drops although z is
    back at 1 m. The shipped gamma 20.2 and zeta_z 28.2 make the D_hat
    share 1.4 % (the next test).
    """
    r = airdrop('fo_ib')
    for m_hat, m, d_hat in zip(r['m_hat_kg'], r['mass_kg'], r['d_hat_n']):
        assert m_hat == pytest.approx(m + d_hat / cl.G, abs=0.01), (
            f'm_hat {m_hat:.4f} kg, m {m} kg, D_hat {d_hat:.4f} N')
    assert r['d_hat_n'] == sorted(r['d_hat_n']) and r['d_hat_n'][-1] > 1.0


def test_airdrop_untuned_pid_cannot_hold_altitude():
    """Untuned PID (the defaults kp 8, ki 0.3; nominal 25 kg): tens of centimetres.

    The paper's "classic PID cannot maintain z" holds for these gains, >= 10x
    worse than fo_ib at every drop; the tuned PID holds each drop (above).
    """
    pid, fo = airdrop('pid'), airdrop('fo_ib')
    for i, (d_pid, d_fo) in enumerate(zip(pid['dev_mm'], fo['dev_mm'])):
        assert d_pid > 100.0 and d_pid > 2.0 * d_fo, (
            f'drop {i}: pid {d_pid:.1f} mm vs fo_ib {d_fo:.1f} mm')
        assert d_pid > 10.0 * airdrop('fo_ib_shipped')['dev_mm'][i]
    # Each drop adds ~Delta m g / (m_nom kp) = 2.5 * 9.81 / (25 * 8) = 0.12 m of offset.
    assert pid['dev_mm'] == sorted(pid['dev_mm'])
    assert abs(pid['final_error_mm']) > 500.0


@pytest.mark.parametrize('name', ('fo_ib', 'fo_ib_kf'))
def test_spraying_default_gains_within_paper_bound(name):
    """Default gains: a smooth release is easy, < 10 mm (paper) even at 3x the rate."""
    r = spraying(name)
    assert r['dev_mm'] < PAPER_MM, f'{name}: max |dz| {r["dev_mm"]:.2f} mm while spraying'
    assert r['final_m_hat_kg'] == pytest.approx(r['final_mass_kg'], rel=0.02)


@pytest.mark.parametrize('name,known', (('fo_ib_shipped', False), ('fo_ib_kf_shipped', False),
                                        ('fo_ib', True)))
def test_spraying_meets_target(name, known):
    """Shipped gains, or the defaults with the known rate a: < 1 mm (0.08, 0.45, 0.006)."""
    r = spraying(name, known)
    assert r['dev_mm'] < SPRAY_TARGET_MM, (
        f'{name}{" with known a" if known else ""}: max |dz| {r["dev_mm"]:.3f} mm')


def test_spraying_pid_cannot_hold_altitude():
    """The untuned PID loses the altitude by decimetres (its clamped integral holds ~1.5 kg);
    the tuned one by 12 mm, 100x more than the shipped fo_ib (0.08 mm)."""
    r = spraying('pid')
    assert r['dev_mm'] > 100.0 * spraying('fo_ib')['dev_mm']
    tuned, fo = spraying('pid_shipped')['dev_mm'], spraying('fo_ib_shipped')['dev_mm']
    assert tuned > PAPER_MM and tuned > 100.0 * fo, f'pid {tuned:.2f} mm, fo_ib {fo:.3f} mm'
