"""The lockstep tick helper: due ticks, waiting by stamp, deadlines, events."""

import pytest

from quad_common.config import Schedule
from quad_common.lockstep import (MAX_STREAM_LEAD_NS, Arrival, EventQueue, InputRule, Offset,
                                  OutOfOrderEvent, TickGate, lead_refusal)

SCHEDULE = Schedule(tick_period_s=0.002, physics_substeps=2, attitude_every_ticks=1,
                    position_every_ticks=5, estimator_every_ticks=5, truth_every_ticks=10,
                    deadline_timeout_s=2.0)
NS = SCHEDULE.tick_ns


def t(k):
    return k * NS


def attitude_gate():
    """The attitude controller: odom every tick, setpoints from a 5-tick producer."""
    return TickGate(SCHEDULE, 1, [InputRule('odom'),
                                  InputRule('setpoint', producer_every_ticks=5)],
                    trigger='odom')


def test_needed_ticks_same_and_previous():
    same = InputRule('sp', producer_every_ticks=5)
    assert [same.needed_tick(k) for k in range(7)] == [0, None, None, None, None, 5, None]
    prev = InputRule('terms', producer_every_ticks=5, offset=Offset.PREVIOUS_DUE)
    assert [prev.needed_tick(k) for k in (0, 5, 10, 11)] == [None, 0, 5, 10]
    assert InputRule('x', wait=False).needed_tick(3) is None


def test_waits_for_setpoint_at_producer_ticks_only():
    gate = attitude_gate()
    gate.offer('odom', t(0), 'odom0', wall_s=0.0)
    assert gate.poll(0.0) == []                       # tick 0 needs setpoint_0
    assert gate.waiting_for() == ('setpoint',)
    gate.offer('setpoint', t(0), 'sp0', wall_s=0.0)
    (release,) = gate.poll(0.0)
    assert (release.tick, release.stamp_ns, release.inputs) == (0, 0, ('odom0', 'sp0'))
    assert not release.missed_deadline
    # Ticks 1..4 use the newest setpoint without waiting.
    for k in range(1, 5):
        gate.offer('odom', t(k), f'odom{k}', wall_s=0.0)
        (release,) = gate.poll(0.0)
        assert release.inputs == (f'odom{k}', 'sp0')
    gate.offer('odom', t(5), 'odom5', wall_s=0.0)
    assert gate.poll(0.0) == []
    gate.offer('setpoint', t(5), 'sp5', wall_s=0.0)
    assert gate.poll(0.0)[0].inputs == ('odom5', 'sp5')


def test_consumer_rate_opens_only_due_ticks():
    gate = TickGate(SCHEDULE, 5, [InputRule('odom')], trigger='odom')
    released = []
    for k in range(12):
        gate.offer('odom', t(k), k, wall_s=0.0)
        released += [r.tick for r in gate.poll(0.0)]
    assert released == [0, 5, 10]


def test_previous_due_rule_uses_last_period_output():
    gate = TickGate(SCHEDULE, 5, [InputRule('odom'),
                                  InputRule('terms', 5, Offset.PREVIOUS_DUE)], trigger='odom')
    gate.offer('odom', t(0), 'o0', 0.0)
    assert gate.poll(0.0)[0].inputs == ('o0', None)   # nothing earlier exists
    gate.offer('terms', t(0), 'terms0', 0.0)
    gate.offer('odom', t(5), 'o5', 0.0)
    assert gate.poll(0.0)[0].inputs == ('o5', 'terms0')
    gate.offer('odom', t(10), 'o10', 0.0)
    assert gate.poll(1.0) == []                       # waits for terms stamped t_5
    gate.offer('terms', t(5), 'terms5', 1.0)
    assert gate.poll(1.0)[0].inputs == ('o10', 'terms5')


def test_missed_deadline_releases_with_newest_and_counts():
    gate = attitude_gate()
    gate.offer('setpoint', t(0), 'sp0', 0.0)
    gate.offer('odom', t(0), 'o0', 0.0)
    for k in range(1, 5):
        gate.offer('odom', t(k), f'o{k}', 0.0)
    assert len(gate.poll(0.0)) == 5
    gate.offer('odom', t(5), 'o5', wall_s=10.0)
    assert gate.poll(11.9) == []                      # within the 2 s timeout
    (release,) = gate.poll(12.0)
    assert release.missed_deadline and release.missing == ('setpoint',)
    assert release.inputs == ('o5', 'sp0')            # holds the last command
    assert gate.missed_deadlines == 1
    gate.offer('setpoint', t(5), 'sp5-late', 12.1)
    assert gate.late_inputs == 1


def test_previous_due_inputs_arriving_after_a_release_are_not_late():
    gate = TickGate(SCHEDULE, 5, [InputRule('odom'),
                                  InputRule('terms', 5, Offset.PREVIOUS_DUE)], trigger='odom')
    gate.offer('odom', t(0), 'o0', 0.0)
    gate.poll(0.0)
    gate.offer('terms', t(0), 'terms0', 0.0)     # produced after tick 0 was released
    assert gate.late_inputs == 0


def test_ticks_release_in_order_and_owner_opened():
    gate = TickGate(SCHEDULE, 1, [InputRule('wrench')])
    gate.open_tick(0, 0.0)
    gate.open_tick(1, 0.0)
    gate.offer('wrench', t(1), 'w1', 0.0)
    assert gate.poll(0.0) == []                       # tick 0 still missing
    gate.offer('wrench', t(0), 'w0', 0.0)
    assert [r.inputs for r in gate.poll(0.0)] == [('w0',), ('w1',)]
    gate.open_tick(1, 0.0)                            # re-opening a released tick is a no-op
    assert gate.pending_ticks == ()


def test_gate_joining_mid_run_starts_at_the_first_trigger_tick():
    # A controller restarted at tick 1003 (run_scenario --restart-on-failure):
    # it must compute tick 1003 at once, not wait out ticks 0..1002.
    gate = attitude_gate()
    gate.offer('setpoint', t(1000), 'sp1000', wall_s=0.0)
    gate.offer('odom', t(1003), 'odom1003', wall_s=0.0)
    (release,) = gate.poll(0.0)
    assert (release.tick, release.inputs, release.missing) == (1003, ('odom1003', 'sp1000'), ())
    gate.offer('odom', t(1004), 'odom1004', wall_s=0.0)
    assert [r.tick for r in gate.poll(0.0)] == [1004]
    assert gate.missed_deadlines == 0


def test_gate_joining_mid_run_at_a_not_due_tick_waits_for_the_next_due_one():
    # The position controller (every 5th tick) restarted when odometry is at 1003.
    gate = TickGate(SCHEDULE, 5, [InputRule('odom')], trigger='odom')
    gate.offer('odom', t(1003), 'odom1003', wall_s=0.0)
    assert gate.pending_ticks == () and gate.poll(0.0) == []
    gate.offer('odom', t(1005), 'odom1005', wall_s=0.0)
    assert [(r.tick, r.inputs) for r in gate.poll(0.0)] == [(1005, ('odom1005',))]


def test_the_first_valid_message_per_stamp_wins():
    # A foreign publisher's copy stamped at the current tick must not displace the real one.
    gate = TickGate(SCHEDULE, 1, [InputRule('wrench')])
    assert gate.offer('wrench', t(0), 'real', 0.0) is Arrival.ON_TIME
    assert gate.offer('wrench', t(0), 'foreign', 0.0) is Arrival.DUPLICATE
    gate.open_tick(0, 0.0)
    assert gate.poll(0.0)[0].inputs == ('real',)
    assert gate.duplicate_inputs == 1
    # Also once the tick is released, and for the newest stamp after pruning.
    assert gate.offer('wrench', t(0), 'foreign', 0.0) is Arrival.DUPLICATE
    assert gate.duplicate_inputs == 2


def test_a_stream_message_far_ahead_of_the_clock_is_refused_with_its_lead():
    # Refused (invalid) messages are never offered to the gate; one from the far future
    # would open every tick up to its stamp, whose inputs never come.
    assert lead_refusal(t(10) + MAX_STREAM_LEAD_NS, t(10), 'the clock') is None
    text = lead_refusal(t(10) + MAX_STREAM_LEAD_NS + 1, t(10), 'the clock')
    assert text == ('header.stamp is 1.020000 s: more than 1 s after the clock, 0.020000 s')


def test_history_is_pruned():
    gate = TickGate(SCHEDULE, 1, [InputRule('odom')], trigger='odom')
    for k in range(1000):
        gate.offer('odom', t(k), k, 0.0)
        gate.poll(0.0)
    assert len(gate._buffers[0].stamps) <= 3


def test_gate_rejects_bad_configuration():
    with pytest.raises(ValueError, match='unique'):
        TickGate(SCHEDULE, 1, [InputRule('a'), InputRule('a')])
    with pytest.raises(ValueError, match='trigger'):
        TickGate(SCHEDULE, 1, [InputRule('a')], trigger='b')


def test_event_queue_applies_at_first_tick_at_or_after_stamp():
    queue = EventQueue()
    assert queue.push(t(3) + 1, 'drop', processed_ns=-1) is False   # between ticks 3 and 4
    assert queue.push(t(2), 'flow', processed_ns=-1) is False
    assert queue.pop_due(t(2)) == ['flow']
    assert queue.pop_due(t(3)) == []
    assert queue.pop_due(t(4)) == ['drop']


def test_event_queue_zero_stamp_and_late_and_order():
    queue = EventQueue()
    assert queue.push(0, 'now', processed_ns=t(10)) is False
    assert queue.push(t(4), 'late', processed_ns=t(10)) is True
    assert queue.push(t(10), 'just late', processed_ns=t(10)) is True
    queue.push(t(12), 'first', processed_ns=t(10))
    queue.push(t(12), 'second', processed_ns=t(10))
    assert queue.pop_due(t(10)) == []
    assert queue.pop_due(t(11)) == ['now', 'late', 'just late']
    assert queue.pop_due(t(12)) == ['first', 'second']
    assert len(queue) == 0


def test_inputs_out_of_time_order_are_refused_late_ones_kept():
    gate = attitude_gate()
    for k in range(6):
        if k % 5 == 0:
            assert gate.offer('setpoint', t(k), f'sp{k}', 0.0) is Arrival.ON_TIME
        assert gate.offer('odom', t(k), f'o{k}', 0.0) is Arrival.ON_TIME
    assert len(gate.poll(0.0)) == 6
    # Older than the newest odometry and the newest tick released: refused, not buffered.
    assert gate.offer('odom', t(3), 'old', 0.0) is Arrival.OUT_OF_ORDER
    assert gate.out_of_order_inputs == 1
    gate.offer('odom', t(6), 'o6', 0.0)
    assert gate.poll(0.0)[0].inputs == ('o6', 'sp5')
    assert gate.out_of_order_inputs == 1


def test_late_setpoint_after_missed_deadline_is_kept_as_newest():
    gate = attitude_gate()
    gate.offer('setpoint', t(0), 'sp0', 0.0)
    for k in range(6):
        gate.offer('odom', t(k), f'o{k}', 0.0)
    gate.poll(0.0)
    (release,) = gate.poll(10.0)                         # tick 5: missed deadline
    assert release.missing == ('setpoint',)
    assert gate.offer('setpoint', t(5), 'sp5', 10.1) is Arrival.LATE
    gate.offer('odom', t(6), 'o6', 10.1)
    assert gate.poll(10.1)[0].inputs == ('o6', 'sp5')   # used from the next tick on


def test_state_events_older_than_the_newest_applied_are_refused():
    queue = EventQueue()
    queue.push(t(5), 'force A', processed_ns=-1, key='force')
    queue.push(t(3), 'force B', processed_ns=-1, key='force')   # both still ahead: fine
    assert queue.pop_due(t(5)) == ['force B', 'force A']
    with pytest.raises(OutOfOrderEvent, match=r'header.stamp is 0.004000 s: older than the '
                                              r'force stamped 0.010000 s already applied'):
        queue.push(t(2), 'force C', processed_ns=t(5), key='force')
    assert len(queue) == 0
    # Late but newer than the applied one: due at once, reported late.
    assert queue.push(t(5) + 1, 'force D', processed_ns=t(6), key='force') is True
    # Other kinds, keyless events and zero stamps are not affected.
    assert queue.push(t(1), 'drop', processed_ns=t(6)) is True
    assert queue.push(t(1), 'flow', processed_ns=t(6), key='flow') is True
    assert queue.push(0, 'force now', processed_ns=t(6), key='force') is False
    assert queue.pop_due(t(7)) == ['force D', 'drop', 'flow', 'force now']
