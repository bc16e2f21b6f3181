"""Each of the paper's six scenarios, flown in lockstep with every node a process.

Durations are shortened (the full ones are `make run`'s); each run must
complete, record a bag whose message counts follow the configured rates, and
meet the scenario's pass criteria in a report computed from that bag (exit 0:
a run that fails them exits 3), printed with the verdict, and fly the
offline engine's floats.
"""

import re

import pytest

from quad_common.config import load_schedule

from quad_sim.bag import open_bag

from system_helpers import largest_engine_difference, load_report, run_scenario

SCHEDULE = load_schedule()
#: Simulated seconds per scenario: long enough to include its first events.
#: `disturbance`'s first force acts from 10 to 16 s; 4 s later, before the
#: next one, the shipped fo_ib is back within 0.4 cm (at 18 s it was 3.1 cm
#: off, beyond the 2 cm criterion: its cost scores the deviation, not the
#: recovery time).
SHORT_S = {'constant_mass': 8.0, 'airdrop': 22.0, 'spraying': 25.0, 'disturbance': 20.0,
           'rectangle': 16.0, 'spiral': 16.0}


def _missing_ticks(bag_dir, topic: str, every_ticks: int, last_tick: int) -> str:
    """Which due ticks of a stamped topic the bag lacks (start, middle or end of the run)."""
    stamps = set()
    for message in open_bag(bag_dir).messages([topic]):
        stamp = message.deserialize().header.stamp
        stamps.add(stamp.sec * 1_000_000_000 + stamp.nanosec)
    due = range(0, last_tick + 1, every_ticks)
    missing = [k for k in due if SCHEDULE.tick_time_ns(k) not in stamps]
    return f'{len(missing)} due ticks missing: {missing[:3]} .. {missing[-3:]}'


@pytest.mark.parametrize('name', sorted(SHORT_S))
def test_scenario_completes_records_and_passes(name, tmp_path):
    duration_s = SHORT_S[name]
    result = run_scenario(tmp_path, name, '--controller', 'fo_ib', '--duration',
                          str(duration_s))
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'

    ticks = round(duration_s / SCHEDULE.tick_period_s)
    position_ticks = ticks // SCHEDULE.position_every_ticks
    counts = {topic: info.message_count for topic, info in
              open_bag(tmp_path / 'bag').topics.items()}
    # The simulator publishes ticks 0..N; each controller answers every due tick,
    # and the recorder loses none of it.
    assert counts['/clock'] == ticks + 1
    assert counts['/quad/odom'] == ticks + 1
    assert counts['/quad/rotor_speeds'] == ticks + 1
    assert counts['/quad/wrench_cmd'] == ticks + 1
    for topic in ('/quad/attitude_setpoint', '/quad/thrust_setpoint', '/quad/mass_estimate',
                  '/quad/disturbance_estimate', '/quad/position_controller/altitude_terms',
                  '/quad/position_controller/tracking_errors'):
        assert counts[topic] == position_ticks + 1, \
            f'{topic}: {counts[topic]} recorded; ' \
            f'{_missing_ticks(tmp_path / "bag", topic, SCHEDULE.position_every_ticks, ticks)}\n' \
            f'{result.stdout[-3000:]}'
    assert counts['/quad/true_mass'] >= ticks // SCHEDULE.truth_every_ticks
    assert counts['/quad/setpoint/pose'] >= 1
    # The nodes and the offline engine run the same kernels on the same schedule.
    assert largest_engine_difference(tmp_path / 'bag', name, 'fo_ib', duration_s) <= 1e-9

    report = load_report(tmp_path)
    failed = [c for c in report['criteria'] if c['status'] == 'fail']
    assert not failed, f'{name}: failed criteria {failed}'
    assert report['missed_deadlines'] == 0
    # Exit 0 said the criteria passed; the console says which, and no warning.
    applicable = [c for c in report['criteria'] if c['status'] != 'n/a']
    assert f'  verdict: PASS ({len(applicable)} of {len(applicable)} criteria passed' in \
        result.stdout, result.stdout
    assert result.stdout.count('  PASS  ') == len(applicable), result.stdout   # one a line
    # The one warning a clean run may print: the take-off's full-load climb
    # saturates the rotors for 0.12 s with the shipped gains (the mixer cuts
    # the wrench; the tuning's cost does not price it).
    for line in (ln for ln in result.stdout.splitlines() if 'WARNING' in ln):
        saturated = re.search(r'WARNING: quad_sim: the rotors saturated on \d+ ticks '
                              r'\(([0-9.]+) s of sim time\)', line)
        assert saturated and float(saturated.group(1)) <= 0.2, result.stdout
