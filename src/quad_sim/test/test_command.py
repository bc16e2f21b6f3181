"""quad_cmd: messages built and checked by the receivers' own parsers before any is sent."""

import math
import subprocess
import textwrap

import pytest

from quad_common.config import load_vehicle
from quad_common.conversions import payload_flow_from_msg, stamp_to_ns
from quad_common.isolation import find_executable
from quad_common.limits import DEFAULT_MAX_DISTURBANCE_FORCE_N, DEFAULT_MAX_FLOW_RATE_KG_S
from quad_common.rotations import quaternion_to_euler
from ib_position_controller.conversions import trajectory_from_msg

from quad_sim.command import (CommandError, drop_msg, goto_msg, main, parser, path_msg,
                              push_msg, spray_msg)

VEHICLE = load_vehicle()


def test_goto_is_a_zero_stamped_world_pose_with_the_yaw():
    msg = goto_msg(1.0, -2.0, 3.0, 90.0)
    assert stamp_to_ns(msg.header.stamp) == 0 and msg.header.frame_id == 'world'
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (1.0, -2.0, 3.0)
    o = msg.pose.orientation
    assert quaternion_to_euler(o.x, o.y, o.z, o.w)[2] == pytest.approx(math.pi / 2)


def test_a_drop_beyond_the_whole_payload_is_refused_in_the_nodes_words():
    assert drop_msg(2.5, VEHICLE.max_payload_kg).inertia.m == 2.5
    with pytest.raises(CommandError, match='more than the vehicle.s whole payload') as err:
        drop_msg(VEHICLE.max_payload_kg + 1.0, VEHICLE.max_payload_kg)
    assert err.value.code == 2
    with pytest.raises(CommandError):
        drop_msg(0.0, VEHICLE.max_payload_kg)


def test_spray_is_a_constant_rate_and_refused_above_the_limit():
    msg = spray_msg(0.2, DEFAULT_MAX_FLOW_RATE_KG_S)
    assert payload_flow_from_msg(msg, DEFAULT_MAX_FLOW_RATE_KG_S) == [(0.0, 0.2)]
    with pytest.raises(CommandError, match='payload'):
        spray_msg(DEFAULT_MAX_FLOW_RATE_KG_S * 2, DEFAULT_MAX_FLOW_RATE_KG_S)


def test_push_is_a_world_force_refused_above_the_limit():
    msg = push_msg((10.0, 0.0, -5.0), DEFAULT_MAX_DISTURBANCE_FORCE_N)
    assert msg.header.frame_id == 'world' and msg.wrench.force.z == -5.0
    with pytest.raises(CommandError, match='magnitude'):
        push_msg((DEFAULT_MAX_DISTURBANCE_FORCE_N + 1, 0.0, 0.0), DEFAULT_MAX_DISTURBANCE_FORCE_N)


def test_a_path_file_of_points_becomes_the_trajectory_the_controller_parses(tmp_path):
    path = tmp_path / 'square.yaml'
    path.write_text(textwrap.dedent("""\
        path:
          type: points
          points:
            - {t_s: 0.0, position_m: [0.0, 0.0, 1.0]}
            - {t_s: 4.0, position_m: [2.0, 0.0, 1.0], yaw_rad: 0.5, velocity_m_s: [0.0, 0.0, 0.0]}
        """))
    msg = path_msg(path)
    stamp_ns, points = trajectory_from_msg(msg)
    assert stamp_ns == 0 and len(points) == 2
    assert points[1][0] == 4.0 and points[1][1] == (2.0, 0.0, 1.0)


def test_a_goto_outside_the_default_box_is_left_to_the_node_but_implausible_is_refused():
    goto_msg(0.0, 0.0, 100.0, 0.0)       # the node's box may be larger than the default
    with pytest.raises(CommandError, match='flight box'):
        goto_msg(0.0, 0.0, 5000.0, 0.0)


def test_a_scenario_style_path_is_accepted(tmp_path):
    path = tmp_path / 'rect.yaml'
    path.write_text('path: {type: rectangle, corners_m: [[0, 0, 1], [1, 0, 1]], leg_s: 2.0}\n')
    assert len(path_msg(path).points) > 2


@pytest.mark.parametrize('text, problem', [
    ('path: {type: points, points: []}\n', 'needs at least one point'),
    ('path: {type: points, points: [{t_s: 0, position_m: [0, 0]}]}\n', 'list of 3 numbers'),
    ('path: {type: points, t_s: 2.0, points: [{t_s: 0, position_m: [0, 0, 1]}]}\n',
     'path.t_s must be 0'),
    ('path: {type: spline}\n', 'must be rectangle, helix or points'),
    ('path: {type: points, points: [{t_s: 1, position_m: [0, 0, 1]}, '
     '{t_s: 1, position_m: [1, 0, 1]}]}\n', 'must be after the previous point'),
])
def test_a_bad_path_file_is_refused_naming_the_key(tmp_path, text, problem):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(CommandError, match=problem) as err:
        path_msg(path)
    assert err.value.code == 2


@pytest.mark.parametrize('argv', [['goto', 'nan', '0', '1'], ['goto', '1', 'inf', '1'],
                                  ['push', '1', '2'], ['spray', '0.1', '--for', '0']])
def test_bad_arguments_exit_2_before_touching_the_graph(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2


def test_a_negative_drop_exits_2_with_the_reason(capsys):
    assert main(['drop', '-1']) == 2
    assert 'inertia.m' in capsys.readouterr().err


def test_the_executable_explains_itself():
    out = subprocess.run([str(find_executable('quad_sim', 'quad_cmd')), '--help'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    for command in ('goto', 'path', 'drop', 'spray', 'push', 'status'):
        assert command in out.stdout
    assert parser().parse_args(['status', '--once']).once
