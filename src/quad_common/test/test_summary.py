"""quad_common.summary: one line per node summary, the same at a node's exit and in a run."""

from quad_common.summary import summary_line


def test_a_node_line_at_exit_names_the_node_and_closes_with_its_mode():
    summary = {'node': 'attitude_controller', 'mode': 'lockstep', 'ticks': 5000,
               'missed_deadlines': 0, 'core_faults': 1, 'median_period_ms': 2.0,
               'final_mass_kg': None, 'ready': True}
    assert summary_line(None, summary, with_mode=True) == (
        'attitude_controller: 5000 ticks, 0 missed deadlines, 1 core faults, '
        'median period 2 ms, ready (lockstep)')
    # run_scenario says the mode once, above its lines.
    assert summary_line('attitude_controller', summary).endswith('ready')


def test_an_empty_summary_says_so():
    assert summary_line(None, {'node': 'x'}) == 'x: no counters'
