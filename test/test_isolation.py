"""Two runs at once do not hear each other: each has its own ROS domain."""

import re

from quad_common import topics
from quad_common.config import load_schedule, load_vehicle

from quad_sim.bag import open_bag
from quad_sim.scenario import PoseSetpoint, load_scenario

from system_helpers import start_run_scenario

SCHEDULE = load_schedule()
#: Different scenarios and durations, so that every foreign message would show.
RUNS = {'constant_mass': 3.0, 'rectangle': 4.0}


def test_two_concurrent_runs_record_only_their_own_messages(tmp_path):
    runs = {name: start_run_scenario(tmp_path / name, name, '--duration', str(duration_s),
                                     '--no-report')
            for name, duration_s in RUNS.items()}
    try:
        codes = {name: run.wait(300) for name, run in runs.items()}
    finally:
        for run in runs.values():
            if run.poll() is None:
                run.kill()
    logs = {name: (tmp_path / name / 'run.log').read_text() for name in RUNS}
    assert codes == {name: 0 for name in RUNS}, logs
    domains = {name: int(re.search(r'on ROS domain (\d+)', logs[name]).group(1))
               for name in RUNS}
    assert len(set(domains.values())) == 2, domains

    vehicle = load_vehicle()
    for name, duration_s in RUNS.items():
        bag = open_bag(tmp_path / name / 'bag')
        assert bag.metadata['custom_data']['scenario'] == name
        counts = {topic: info.message_count for topic, info in bag.topics.items()}
        # Only contract topics, and the tick streams hold exactly this run's ticks.
        assert set(t for t, c in counts.items() if c) <= set(topics.TOPIC_TYPES), counts
        ticks = round(duration_s / SCHEDULE.tick_period_s)
        for topic in ('/clock', '/quad/odom', '/quad/rotor_speeds', '/quad/wrench_cmd'):
            assert counts[topic] == ticks + 1, (name, topic, counts[topic])
        assert counts['/quad/mass_estimate'] == ticks // SCHEDULE.estimator_every_ticks + 1
        # Setpoints and events are this scenario's program, nothing of the other's.
        program = load_scenario(name, vehicle).program
        poses = [m.deserialize() for m in bag.messages(topics=['/quad/setpoint/pose'])]
        expected = [s for s in program.setpoints if isinstance(s, PoseSetpoint)]
        assert len(poses) == len(expected), name
        for msg, setpoint in zip(poses, expected):
            position = msg.pose.position
            assert [position.x, position.y, position.z] == list(setpoint.position_m)
        assert counts['/quad/setpoint/trajectory'] == len(program.setpoints) - len(expected)
        assert counts['/quad/payload/drop'] == len(program.drops)
        assert counts['/quad/disturbance/force'] == len(program.forces)
