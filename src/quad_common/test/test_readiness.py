"""The readiness check of quad_common.readiness, on stand-in endpoints."""

import pytest

from quad_common.config import ConfigError
from quad_common.readiness import LinkCheck, parse_link_counts, ready_topic_of


class Endpoint:
    """Reports fixed match counts, like an rclpy publisher or subscription."""

    def __init__(self, matched):
        self.matched = matched

    def get_subscription_count(self):
        return self.matched

    def get_publisher_count(self):
        return self.matched


def test_parse_link_counts():
    assert parse_link_counts(['attitude_setpoint=2', '', 'a/b=0'], 'p') == {
        'attitude_setpoint': 2, 'a/b': 0}
    for bad in ('attitude_setpoint', '=2', 'x=-1', 'x=two'):
        with pytest.raises(ConfigError, match=f'p.*{bad}'):
            parse_link_counts([bad], 'p')


def test_link_check_reports_the_first_unmatched_end():
    check = LinkCheck()
    odom, wrench = Endpoint(0), Endpoint(1)
    check.expect_publishers('odom', odom)
    check.expect_subscribers('wrench_cmd', wrench, 2)
    assert check.missing() == 'a publisher of odom'
    odom.matched = 1
    assert check.missing() == '2 subscriptions of wrench_cmd (1 matched)'
    wrench.matched = 3
    assert check.missing() is None


def test_link_check_counts_expected_publishers():
    """A second, foreign publisher must not stand in for the real one (test_fuzz.py):
    where the run expects two, one matched is not enough."""
    check = LinkCheck()
    drop = Endpoint(1)
    check.expect_publishers('payload_drop', drop, 2)
    assert check.missing() == '2 publishers of payload_drop (1 matched)'
    drop.matched = 2
    assert check.missing() is None


def test_link_check_waits_for_the_expected_messages():
    """Matched links are not enough where the program must be in: the position
    controller counts the player's setpoints before it reports ready."""
    check = LinkCheck()
    setpoints = Endpoint(1)
    received = [0]
    check.expect_publishers('setpoint/pose', setpoints)
    check.expect_messages('setpoint/pose', lambda: received[0], 2)
    assert check.missing() == '2 messages on setpoint/pose (0 received)'
    received[0] = 1
    assert check.missing() == '2 messages on setpoint/pose (1 received)'
    received[0] = 3         # a resent setpoint counts again: at least is enough
    assert check.missing() is None


def test_ready_topic_is_in_the_node_namespace():
    assert ready_topic_of('attitude_controller') == 'attitude_controller/ready'
