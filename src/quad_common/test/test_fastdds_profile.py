"""The project's Fast DDS profile (config/fastdds.xml) is loaded and parses; a restarted
node's copy of it gives the node the participant id it names."""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from quad_common.isolation import restart_profile

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def test_environment_points_at_the_profile_with_a_100_ms_heartbeat():
    path = Path(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])
    root = ET.parse(path).getroot()
    writer = root.find(f'{NS}data_writer')
    assert writer.get('is_default_profile') == 'true'
    period = writer.find(f'{NS}times/{NS}heartbeatPeriod')
    seconds = int(period.find(f'{NS}sec').text) + int(period.find(f'{NS}nanosec').text) * 1e-9
    assert seconds == 0.1


def test_fast_dds_accepts_the_profile(tmp_path):
    code = ('import rclpy; from std_msgs.msg import Bool; rclpy.init(); '
            'n = rclpy.create_node("profile_check"); n.create_publisher(Bool, "x", 1); '
            'print("created")')
    env = dict(os.environ, ROS_DOMAIN_ID='231')
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60)
    output = result.stdout + result.stderr   # Fast DDS logs its errors to stdout
    assert result.returncode == 0 and 'created' in result.stdout, output
    assert 'XMLPARSER' not in output, output
    # A broken profile is reported, so the check above can fail.
    broken = tmp_path / 'broken.xml'
    broken.write_text('<profiles><data_writer')
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(broken)
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60)
    assert 'XMLPARSER' in result.stdout + result.stderr


def test_a_restart_profile_keeps_the_project_profile_and_sets_the_participant_id(tmp_path):
    path = restart_profile(37, tmp_path / 'restart.xml')
    root = ET.parse(path).getroot()
    period = root.find(f'{NS}data_writer/{NS}times/{NS}heartbeatPeriod/{NS}nanosec')
    assert period.text == '100000000'                  # config/fastdds.xml's writer
    (participant,) = [p for p in root.iter(f'{NS}participant')
                      if p.get('is_default_profile') == 'true']
    assert participant.find(f'{NS}rtps/{NS}participantID').text == '37'
    # A base with a default participant profile of its own gets the id there.
    again = restart_profile(38, tmp_path / 'again.xml', base=path)
    participants = list(ET.parse(again).getroot().iter(f'{NS}participant'))
    assert [p.find(f'{NS}rtps/{NS}participantID').text for p in participants] == ['38']


def test_a_process_started_with_a_restart_profile_takes_that_participant_id(tmp_path, lease):
    """Its shared-memory port is the one RTPS assigns to that id (7400 + 250 d + 11 + 2 id)."""
    code = ('import rclpy, time; from std_msgs.msg import Bool; rclpy.init(); '
            'n = rclpy.create_node("restart_check"); n.create_publisher(Bool, "x", 1); '
            'print(sorted({l.split()[-1] for l in open("/proc/self/maps") '
            'if "fastrtps_port" in l}))')
    env = lease.env()
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(restart_profile(41, tmp_path / 'r.xml'))
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    port = 7400 + 250 * lease.domain_id + 11 + 2 * 41
    assert f'/dev/shm/fastrtps_port{port}' in result.stdout, \
        result.stdout
