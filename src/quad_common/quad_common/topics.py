"""Topic names and message types of the contract (docs/design.md section 3).

The one place topic names are written. Names are relative to the ``/quad``
namespace so that a node started with ``--ros-args -r __ns:=/other`` moves as
a whole; :func:`absolute` gives the default fully qualified name (what a bag
records). ``/clock`` is global.

Pure module: types are given as ``pkg/msg/Type`` strings so that the bag
writer and readers can use this table without importing rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

NAMESPACE = '/quad'

CLOCK = '/clock'
ODOM = 'odom'
# The plant's true state (nav_msgs/Odometry, same frames as odom): recorded for the
# reports, never subscribed by a controller or estimator (like true_mass).
GROUND_TRUTH_ODOM = 'ground_truth/odom'
ROTOR_SPEEDS = 'rotor_speeds'
TRUE_MASS = 'true_mass'
TRUE_DISTURBANCE = 'true_disturbance'
SETPOINT_POSE = 'setpoint/pose'
SETPOINT_TRAJECTORY = 'setpoint/trajectory'
PAYLOAD_DROP = 'payload/drop'
PAYLOAD_FLOW = 'payload/flow'
DISTURBANCE_FORCE = 'disturbance/force'
MASS_ESTIMATE = 'mass_estimate'
DISTURBANCE_ESTIMATE = 'disturbance_estimate'
ATTITUDE_SETPOINT = 'attitude_setpoint'
THRUST_SETPOINT = 'thrust_setpoint'
WRENCH_CMD = 'wrench_cmd'

# Controller-internal signals (docs/design.md section 3 allows /quad/<node>/...).
# The position controller publishes the altitude backstepping terms that the
# Lyapunov mass law (Eq. 34) needs: x = z8, y = bracket of Eq. (32), z = z7.
POSITION_CTRL_ALTITUDE_TERMS = 'position_controller/altitude_terms'
# Backstepping errors for analysis: x = z9, y = z11, z = z7 (position errors).
POSITION_CTRL_ERRORS = 'position_controller/tracking_errors'

# The scenario player's count of events sent to the simulator (std_msgs/UInt32,
# latched); the simulator's start barrier waits until it has received them all.
PLAYER_PUBLISHED_EVENTS = 'scenario_player/published_events'

# The simulator's time mode ('lockstep' or 'realtime', std_msgs/String,
# latched): a controller commands only in the same mode (quad_common.time_mode).
TIME_MODE = 'time_mode'

WORLD_FRAME = 'world'
BODY_FRAME = 'base_link'


@dataclass(frozen=True)
class TopicSpec:
    """One contract topic: relative name and ``pkg/msg/Type``."""

    name: str
    type_name: str

    @property
    def absolute(self) -> str:
        """Fully qualified name in the default namespace."""
        return absolute(self.name)


def absolute(name: str) -> str:
    """Fully qualify a contract topic name in the default namespace."""
    return name if name.startswith('/') else f'{NAMESPACE}/{name}'


CONTRACT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(CLOCK, 'rosgraph_msgs/msg/Clock'),
    TopicSpec(ODOM, 'nav_msgs/msg/Odometry'),
    TopicSpec(GROUND_TRUTH_ODOM, 'nav_msgs/msg/Odometry'),
    TopicSpec(ROTOR_SPEEDS, 'sensor_msgs/msg/JointState'),
    TopicSpec(TRUE_MASS, 'geometry_msgs/msg/InertiaStamped'),
    TopicSpec(TRUE_DISTURBANCE, 'geometry_msgs/msg/WrenchStamped'),
    TopicSpec(SETPOINT_POSE, 'geometry_msgs/msg/PoseStamped'),
    TopicSpec(SETPOINT_TRAJECTORY, 'trajectory_msgs/msg/MultiDOFJointTrajectory'),
    TopicSpec(PAYLOAD_DROP, 'geometry_msgs/msg/InertiaStamped'),
    TopicSpec(PAYLOAD_FLOW, 'trajectory_msgs/msg/JointTrajectory'),
    TopicSpec(DISTURBANCE_FORCE, 'geometry_msgs/msg/WrenchStamped'),
    TopicSpec(MASS_ESTIMATE, 'geometry_msgs/msg/InertiaStamped'),
    TopicSpec(DISTURBANCE_ESTIMATE, 'geometry_msgs/msg/Vector3Stamped'),
    TopicSpec(ATTITUDE_SETPOINT, 'geometry_msgs/msg/QuaternionStamped'),
    TopicSpec(THRUST_SETPOINT, 'geometry_msgs/msg/Vector3Stamped'),
    TopicSpec(WRENCH_CMD, 'geometry_msgs/msg/WrenchStamped'),
    TopicSpec(POSITION_CTRL_ALTITUDE_TERMS, 'geometry_msgs/msg/Vector3Stamped'),
    TopicSpec(POSITION_CTRL_ERRORS, 'geometry_msgs/msg/Vector3Stamped'),
)

TOPIC_TYPES: dict[str, str] = {spec.absolute: spec.type_name for spec in CONTRACT_TOPICS}

#: Commands and events (docs/design.md section 3): stamped with the time they take
#: effect, a zero stamp meaning "at the next tick". Every other stamped topic
#: is a stream whose stamp is the tick it belongs to.
EVENT_TOPICS = (SETPOINT_POSE, SETPOINT_TRAJECTORY, PAYLOAD_DROP, PAYLOAD_FLOW,
                DISTURBANCE_FORCE)

# Payload flow: the joint name the simulator looks for (docs/design.md section 3).
PAYLOAD_FLOW_JOINT = 'payload_flow'
ROTOR_JOINT_NAMES = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')
