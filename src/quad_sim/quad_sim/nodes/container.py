"""``node_container``: every node of a run in one process, like a ROS 2 component container.

    node_container PLAN.json

``run_scenario --compose`` writes ``PLAN.json`` (the run's nodes in start
order, each with the parameters and arguments its own process would get:
:func:`write_plan`) and starts this instead of one process per node. Each
node is the same rclpy ``Node`` class, built with those arguments as its own
``cli_args``, so it declares and validates the same parameters and opens the
same topics (none of them subscribes ``/clock``: a lockstep node's clock
follows its own ticks, :class:`quad_common.node_base.TickedNode`); the run
records the same bag and, in lockstep, flies the same floats
(test/test_determinism.py holds every topic of the two runs' bags equal,
byte for byte).

Why: between processes every message wakes a sleeping process (about
90 us of reader and 120 us of writer CPU per delivery on the 2-core build
machine, docs/benchmarks.md), and each process pays its own interpreter and
imports at start-up. Here a delivery is a call within one executor.

How it runs:

- one ``EventsExecutor`` for the simulator, the controllers, the estimator
  and the scenario player, spun by this process's main thread: first the
  player's subscriber wait and delivery (:func:`quad_sim.nodes.player.start`),
  then the simulator's loop (:func:`quad_sim.nodes.sim_node.fly`), which
  spins it between ticks;
- the recorder polled from the same thread: its subscriptions are in no
  executor, and a timer of this process's own node (``node_container``)
  takes their backlog every 2 ms (``BagRecorderNode(polled=True)``). The
  EventsExecutor cannot hand a raw message its info, which the recorder
  needs to count lost messages; a second executor in a thread would hold
  the interpreter lock from the nodes while it rebuilds its wait set.

When the simulator's loop ends (its duration flown, SIGINT or SIGTERM) every
node's summary is printed as its own process would print it (the
``QUAD_SUMMARY`` line carries the node's name), the recorder takes what is
left and closes the bag, and the process exits with the simulator's code
(1 if the player never matched its subscribers or the bag could not be
written, 2 for a configuration error, before any node joins the graph).
Not here: a restart of one node (one process), realtime scheduling
priorities (one process holds every rate).
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path
from typing import Optional

#: executable -> (module, node class) of each node a run starts.
NODE_CLASSES = {
    'quad_sim_node': ('quad_sim.nodes.sim_node', 'QuadSimNode'),
    'scenario_player': ('quad_sim.nodes.player', 'ScenarioPlayer'),
    'bag_record': ('quad_sim.nodes.recorder', 'BagRecorderNode'),
    'mass_estimator_node': ('mass_estimator.node', 'MassEstimatorNode'),
    'position_controller_node': ('ib_position_controller.node', 'PositionControllerNode'),
    'attitude_controller_node': ('fo_attitude_controller.node', 'AttitudeControllerNode'),
}
SIMULATOR = 'quad_sim_node'
#: After the simulator's loop: wall seconds in which the nodes answer its last tick
#: (``run_scenario`` leaves separate processes as long: its ``DRAIN_S``).
LAST_TICK_S = 0.2
#: The node that hosts the recorder's timers, and how often it takes its backlog, s.
HOST_NODE = 'node_container'
RECORDER_POLL_S = 0.002
PLAYER = 'scenario_player'
RECORDER = 'bag_record'


class PlanError(ValueError):
    """A plan file this container cannot run: the text names the file and what is wrong."""


def write_plan(path: Path, plans) -> Path:
    """Write the run's nodes (objects with name, executable, params, args) as JSON."""
    path.write_text(json.dumps([{'name': p.name, 'executable': p.executable,
                                 'params': dict(p.params), 'args': list(p.args)}
                                for p in plans], indent=2) + '\n')
    return path


def read_plan(path: Path) -> list[dict]:
    """The nodes of a plan file, checked: each known, the simulator among them."""
    try:
        plans = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise PlanError(f'{path}: cannot read the plan: {exc}') from exc
    if not isinstance(plans, list) or not all(
            isinstance(p, dict) and {'name', 'executable', 'params', 'args'} <= p.keys()
            for p in plans):
        raise PlanError(f'{path}: a plan is a list of {{name, executable, params, args}}')
    for plan in plans:
        if plan['executable'] not in NODE_CLASSES:
            raise PlanError(f'{path}: node {plan["name"]!r}: unknown executable '
                            f'{plan["executable"]!r} (known: {", ".join(NODE_CLASSES)})')
    if sum(p['executable'] == SIMULATOR for p in plans) != 1:
        raise PlanError(f'{path}: a plan has exactly one {SIMULATOR}')
    return plans


def node_arguments(plan: dict) -> tuple[list[str], list[str]]:
    """(the node's own command-line arguments, its ``cli_args`` for rclpy).

    The same ``--ros-args`` a process of its own gets from
    :func:`quad_common.isolation.start_node`: the plan's ROS arguments (a
    parameter file), then each parameter as ``-p name:=value``.
    """
    from quad_common.isolation import parameter_arguments
    args = [str(a) for a in plan['args']]
    own, ros = (args[:args.index('--ros-args')], args[args.index('--ros-args') + 1:]) \
        if '--ros-args' in args else (args, [])
    return own, ['--ros-args', *ros, *parameter_arguments(plan['params'])]


def build_node(plan: dict):
    """The plan's node, constructed with its arguments (a ConfigError propagates)."""
    module_name, class_name = NODE_CLASSES[plan['executable']]
    module = importlib.import_module(module_name)
    own, cli_args = node_arguments(plan)
    if plan['executable'] == RECORDER:
        return module.BagRecorderNode(module.parse_command_line(own), polled=True,
                                      cli_args=cli_args)
    return getattr(module, class_name)(cli_args=cli_args)


def run(plan_path: Path) -> int:
    """Build the plan's nodes in one process, fly, record; the exit code."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from quad_common.node_base import StopRequest, make_executor
    from quad_common.scheduling import freeze_startup_objects

    try:
        plans = read_plan(plan_path)
    except PlanError as exc:
        print(f'node_container: {exc}', file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=['node_container'], signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    nodes: dict[str, object] = {}
    try:
        for plan in plans:
            try:
                nodes[plan['executable']] = build_node(plan)
            except ValueError as exc:       # ConfigError and the packages' own validation
                print(f'configuration error: {plan["name"]}: {exc}', file=sys.stderr,
                      flush=True)
                return 2
        executor = make_executor()
        # What run_node does for a realtime node, here for every node and both modes:
        # one heap holds them all, and a full collection of it (143,000 objects) took
        # 134 ms of a 60 s composed realtime run, the attitude loop's worst period.
        freeze_startup_objects()
        return _fly(nodes, stop, executor)
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown()


def _fly(nodes: dict, stop, executor) -> int:
    """Spin the built nodes: the player's delivery, the simulator's loop, the bag's end."""
    from rclpy.node import Node

    from quad_common.node_base import STEADY_CLOCK, print_summary
    from quad_sim.nodes import player, recorder, sim_node
    spun = [node for executable, node in nodes.items() if executable != RECORDER]
    bag_recorder = nodes.get(RECORDER)
    host = None
    if bag_recorder is not None:
        # The recorder is polled from this thread (BagRecorderNode, polled): its
        # subscriptions are in no executor, a timer here takes their backlog.
        host = Node(HOST_NODE)
        host.create_timer(RECORDER_POLL_S, bag_recorder.take_backlog, clock=STEADY_CLOCK)
        for period_s, duty in bag_recorder.duties:
            host.create_timer(period_s, duty, clock=STEADY_CLOCK)
        spun.append(host)
    for node in spun:
        executor.add_node(node)
    code = 0
    try:
        scenario_player = nodes.get(PLAYER)
        if scenario_player is not None and not player.start(scenario_player, executor, stop):
            code = 0 if stop else 1
        else:
            code = sim_node.fly(nodes[SIMULATOR], executor, stop)
            # As between processes, the nodes answer the last tick (its odometry
            # went out) before they are stopped: the same messages in the bag.
            answer_until = time.monotonic() + LAST_TICK_S
            while not stop and time.monotonic() < answer_until:
                executor.spin_once(timeout_sec=0.01)
    finally:
        for executable, node in nodes.items():
            if executable != RECORDER and hasattr(node, 'summary'):
                print_summary(node, node.summary())
        if bag_recorder is not None:
            # What bag_record does at its end: take what is left, close the bag.
            code = recorder.finish_bag(bag_recorder, bag_recorder.drain) or code
            print_summary(bag_recorder, bag_recorder.summary())
        if host is not None:
            host.destroy_node()
    return code


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``node_container``."""
    from rclpy.utilities import remove_ros_args
    argv = remove_ros_args(list(sys.argv if args is None else ['node_container', *args]))
    if len(argv) == 2 and argv[1] in ('-h', '--help'):
        print(__doc__.split('\n\n', 2)[2].split('\n\n')[0], flush=True)
        return 0
    if len(argv) != 2:
        print('usage: node_container PLAN.json (written by run_scenario --compose)',
              file=sys.stderr, flush=True)
        return 2
    return run(Path(argv[1]))


if __name__ == '__main__':
    sys.exit(main())
