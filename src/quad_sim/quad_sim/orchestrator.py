"""``run_scenario``: start every node of a run as a separate process, fly, record, report.

    run_scenario NAME [--controller fo_ib|pid] [--compare] [--mode lockstep|realtime]
                 [--duration S] [--out DIR] [--estimator lyapunov|kalman] [--no-report]
                 [--restart-on-failure] [--silence-timeout S] [--rt-priority P]

What a run does (there is no ``launch`` here, so this is the launch file):

1. Validates the vehicle, the schedule, the scenario and the controller set's
   parameter file (``config/<set>.yaml``: YAML syntax, unknown parameters,
   invalid values) before anything starts, so that a typo fails at once with
   a message naming file, key and problem (exit 2, no node started).
2. Leases a private ROS domain (localhost discovery: concurrent runs do not
   hear each other) and starts, each as its own process with its output in
   ``DIR/logs/<node>.log``: the recorder, the simulator, the mass estimator
   (``fo_ib`` only), the position and attitude controllers and the scenario
   player. In lockstep the simulator does not tick before every peer is up
   (its start barrier).
3. Prints a progress line (sim time, wall time, real-time factor) while the
   simulator flies the scenario's duration; it exits by itself at the end.
   Meanwhile it watches every node (below).
4. Stops every node (SIGINT, then SIGKILL for what will not stop), the
   recorder last so that it has everything, collects each node's summary
   (ticks, missed deadlines, rejected messages, restarts) and writes the
   report and figures from the bag (``DIR/report.json``, ``DIR/figures/``).

Failures. A node is dead when its process exits, or when it stops answering:
:class:`RunWatcher` subscribes one output of each node (:data:`HEARTBEATS`;
the simulator's ``/clock``) and a node is silent when that output stayed
away for ``--silence-timeout`` wall seconds (default
:data:`SILENCE_TIMEOUT_S`, 0 = off, must exceed the schedule's
``deadline_timeout_s``) while the simulator moved more than one of the node's
periods past its newest one. In lockstep a node that waits for a silent peer
still answers once per deadline, so the silent node is the one named, not
its neighbours. A silent process is killed (a stopped or hung one would not
obey SIGINT). Without ``--restart-on-failure`` a dead node ends the run:
exit 1, a message naming the node and why, with its last log lines, and the
bag recorded so far closed and readable.

``--restart-on-failure`` restarts a dead attitude controller, position
controller or mass estimator (:data:`RESTARTABLE`, at most
:data:`MAX_RESTARTS` times each) from the same plan and parameters, logging
to ``DIR/logs/<node>.restart-N.log``; a restarted estimator starts from the
last estimate seen (``initial_mass_kg``; from the silence watch's
subscription, so not with ``--silence-timeout 0``), a restarted position controller
gets the setpoints again from the scenario player. The restarted node's gate
opens at the first tick it sees (:class:`quad_common.lockstep.TickGate`); the
simulator holds the last command meanwhile, and the missed deadlines that
costs are counted in the summaries, not fatal. The run exits 0 if it
completed. Never restarted: the simulator (its state is the plant; a new one
would be a new flight from the ground at t = 0) and the recorder (a bag
cannot be continued by another process; ``bag_info --recover`` reads the one
it left up to its last complete chunk): either one dying ends the run.

The scenario player exiting after the simulator's first tick is not a
failure in lockstep: the start barrier waited for its whole program, which
was delivered before tick 0; the run notes it and flies on. (A restarted
position controller then gets no setpoints again and holds where it is.)
Exit 0 only if the run completed.

Realtime scheduling. ``--rt-priority P`` (realtime mode only) puts every
thread of the simulator and the attitude controller (500 Hz) under SCHED_FIFO
priority P and the position controller and estimator (100 Hz) at P - 1
(rate-monotonic; :mod:`quad_common.scheduling`), so that a loop that wakes
preempts the recorder, anything else on the machine and the slower loops;
where the user may not do that, each node logs why and flies on under the
normal scheduler.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from quad_common import topics
from quad_common.config import ConfigError, config_dir, load_schedule, load_vehicle
from quad_common.isolation import DomainLease, NodeProcess, start_node
from quad_common.node_base import SUMMARY_MARKER

from quad_sim.engine import build_controller_set
from quad_sim.scenario import CONTROLLER_SETS, Scenario, load_scenario

ESTIMATORS = ('lyapunov', 'kalman')
LOG_TAIL_LINES = 15


@dataclass(frozen=True)
class NodePlan:
    """One process of a run."""

    name: str            # node name (also the log file name)
    package: str
    executable: str
    params: dict = field(default_factory=dict)
    args: tuple = ()


class RunFailed(RuntimeError):
    """A run did not complete; the message says which node and why."""


def params_file(controller_set: str) -> Path:
    """The ROS 2 parameter file of a controller set."""
    return config_dir() / f'{controller_set}.yaml'


def validate_controller_set(controller_set: str, scenario: Scenario, estimator: str) -> None:
    """Build the set's controllers from its parameter file exactly as the nodes will.

    Raises ConfigError naming the file and the key before anything starts.
    """
    path = params_file(controller_set)
    if not path.exists():
        raise ConfigError(str(path), '', 'parameter file of the controller set is missing')
    build_controller_set(controller_set, load_vehicle(), load_schedule(), path, estimator,
                         nominal_mass_kg=scenario.initial_mass_kg)


#: Outputs of the simulator the recorder alone subscribes (besides /quad/odom).
SIM_RECORDED = (topics.CLOCK, topics.ROTOR_SPEEDS, topics.TRUE_MASS, topics.TRUE_DISTURBANCE)


#: The output of each node that the orchestrator watches for silence: a
#: lockstep node publishes it at every tick it is due at, a realtime one at its
#: rate. The simulator's is ``/clock`` (lockstep) or ``/quad/true_mass`` (realtime).
HEARTBEATS = {'attitude_controller': topics.WRENCH_CMD,
              'position_controller': topics.DISTURBANCE_ESTIMATE,
              'mass_estimator': topics.MASS_ESTIMATE}

#: Nodes ``--restart-on-failure`` restarts. Not the simulator (its state is the
#: plant: a new one would start a new flight on the ground at t = 0), not the
#: recorder (a bag cannot be continued by another process: the run's record
#: would be split), not the scenario player (in lockstep it delivered its whole
#: program before tick 0; a new one would send every event again).
RESTARTABLE = ('attitude_controller', 'position_controller', 'mass_estimator')

#: How often ``--restart-on-failure`` restarts one node before giving up.
MAX_RESTARTS = 3

#: Default ``--silence-timeout``, wall seconds.
SILENCE_TIMEOUT_S = 10.0


def wiring(controller_set: str, estimator: str,
           watched: bool = True) -> dict[str, dict[str, int]]:
    """The lockstep nodes of a run, each with its outputs and their subscriber counts.

    A count includes the recorder and, with ``watched``, the orchestrator's
    subscription of the node's heartbeat (:data:`HEARTBEATS`). Each node
    waits for its outputs to match these counts before it reports ready
    (:mod:`quad_common.readiness`).
    """
    recorder = 1
    fo_ib = controller_set == 'fo_ib'
    kalman = fo_ib and estimator == 'kalman'
    position = {topics.ATTITUDE_SETPOINT: 1 + recorder, topics.THRUST_SETPOINT: 1 + recorder,
                topics.DISTURBANCE_ESTIMATE: recorder, topics.POSITION_CTRL_ERRORS: recorder}
    wrench_consumers = 1 + (1 if kalman else 0)   # the simulator (and the Kalman filter)
    nodes = {'position_controller': position,
             'attitude_controller': {topics.WRENCH_CMD: wrench_consumers + recorder}}
    if fo_ib:
        position[topics.POSITION_CTRL_ALTITUDE_TERMS] = (0 if kalman else 1) + recorder
        # The position controller's gated input and the attitude controller's
        # failsafe thrust (a plain subscription): miss one and the estimator
        # could start before the recorder matched it.
        nodes['mass_estimator'] = {topics.MASS_ESTIMATE: 2 + recorder}
    if watched:
        for name, outputs in nodes.items():
            outputs[HEARTBEATS[name]] += 1
    return nodes


def _ready_params(outputs: dict[str, int]) -> dict:
    return {'start_barrier.subscribers': [f'{topic}={count}' for topic, count in outputs.items()]}


def plan_run(scenario: Scenario, controller_set: str, mode: str, duration_s: float,
             bag_dir: Path, estimator: str, watched: bool = True,
             rt_priority: int = 0) -> list[NodePlan]:
    """The processes of one run, in start order (recorder first).

    ``watched``: the orchestrator subscribes the nodes' heartbeats (the
    readiness counts include it). ``rt_priority`` (realtime mode): the
    SCHED_FIFO priority of the 500 Hz simulator and attitude controller;
    the 100 Hz position controller and estimator get one less (rate-monotonic
    order: the shorter period preempts the longer). 0 = the normal
    scheduler (:mod:`quad_common.scheduling`). The recorder and the player,
    which nothing waits for, stay under the normal scheduler: at a real-time
    priority a recorder's disk writes and compression would hold ordinary
    processes off a core.
    """
    common = {'mode': mode, 'config_dir': str(config_dir())}
    # Put after **common: only the nodes with a control period get it.
    fast = {'realtime.priority': rt_priority} if rt_priority else {}
    slow = {'realtime.priority': max(1, rt_priority - 1)} if rt_priority else {}
    wires = wiring(controller_set, estimator, watched)
    ticked = sorted(wires)
    peers = [*ticked, 'scenario_player', 'bag_recorder']
    odom_subscribers = len(ticked) + 1   # with the recorder
    links = [topic for node in ticked for topic, count in wires[node].items() if count > 1]
    plans = [NodePlan('bag_recorder', 'quad_sim', 'bag_record',
                      params={'use_sim_time': mode == 'lockstep', 'mode': mode},
                      args=('-o', str(bag_dir), '--custom-data', f'scenario={scenario.name}',
                            f'controller={controller_set}', f'mode={mode}'))]
    plans.append(NodePlan('quad_sim', 'quad_sim', 'quad_sim_node', params={
        **common, 'duration_s': duration_s,
        'initial_payload_kg': scenario.initial_payload_kg,
        'start_barrier.nodes': peers,
        'start_barrier.odom_subscribers': odom_subscribers,
        'start_barrier.topics': links,
        'start_barrier.ready_nodes': ticked,
        # The recorder, and on /clock the orchestrator's watcher besides.
        'start_barrier.subscribers': [f'{topic}={2 if topic == topics.CLOCK else 1}'
                                      for topic in SIM_RECORDED],
        'start_barrier.scenario_player': True, **fast}))
    set_file = ('--ros-args', '--params-file', str(params_file(controller_set)))
    if controller_set == 'fo_ib':
        plans.append(NodePlan('mass_estimator', 'mass_estimator', 'mass_estimator_node',
                              params={**common, 'method': estimator,
                                      **_ready_params(wires['mass_estimator']), **slow},
                              args=set_file))
    position_params = {**common, **_ready_params(wires['position_controller']), **slow}
    if controller_set == 'pid':
        # The PID baseline flies with the mass it was told at take-off.
        position_params['nominal_mass_kg'] = scenario.initial_mass_kg
    plans.append(NodePlan('position_controller', 'ib_position_controller',
                          'position_controller_node', params=position_params, args=set_file))
    plans.append(NodePlan('attitude_controller', 'fo_attitude_controller',
                          'attitude_controller_node',
                          params={**common, **_ready_params(wires['attitude_controller']),
                                  # Failsafe hover thrust until (pid: without) an m_hat.
                                  'nominal_mass_kg': scenario.initial_mass_kg, **fast},
                          args=set_file))
    plans.append(NodePlan('scenario_player', 'quad_sim', 'scenario_player',
                          params={**common, 'scenario': scenario.source,
                                  'min_subscribers': 2}))   # the receiver and the recorder
    return plans


def _start(lease: DomainLease, plan: NodePlan, log_dir: Path, restart: int = 0,
           extra_params: Optional[dict] = None) -> NodeProcess:
    """Start one planned node; restart N logs to ``<node>.restart-N.log``."""
    log_name = f'{plan.name}.restart-{restart}' if restart else plan.name
    return start_node(lease, plan.package, plan.executable, log_dir,
                      params={**plan.params, **(extra_params or {})},
                      args=list(plan.args), name=log_name)


def _tail(process: NodeProcess, lines: int = LOG_TAIL_LINES) -> str:
    text = process.log().rstrip().splitlines()[-lines:]
    return '\n'.join(f'    {line}' for line in text)


def summaries(processes: dict[str, NodeProcess]) -> dict[str, dict]:
    """Each node's QUAD_SUMMARY line, parsed."""
    out = {}
    for name, process in processes.items():
        for line in process.log().splitlines():
            if line.startswith(SUMMARY_MARKER):
                out[name] = json.loads(line[len(SUMMARY_MARKER):])
    return out


#: After the simulator's last tick, a moment for the progress line to catch up.
#: No sample is lost by stopping then: each node, at shutdown, waits until the
#: recorder acknowledged what it published (``wait_for_acknowledgements``).
DRAIN_S = 0.2


def _stop_all(processes: dict[str, NodeProcess]) -> None:
    """SIGINT every node, the recorder last; SIGKILL what will not stop.

    The nodes other than the recorder are signalled all at once: each may
    spend up to :data:`quad_common.node_base.ACK_TIMEOUT_S` waiting for a dead reader's acknowledgements
    (after a kill), and one after the other those waits would add up.
    """
    others = [p for name, p in processes.items() if name != 'bag_recorder']
    for process in others:
        if process.process.poll() is None:
            process.process.send_signal(signal.SIGINT)
    for process in others:
        process.stop(timeout_s=10.0)
    if 'bag_recorder' in processes:
        processes['bag_recorder'].stop(timeout_s=20.0)


class Progress:
    """One progress line, rewritten in place on a terminal."""

    def __init__(self, duration_s: float, stream=sys.stdout):
        self.duration_s = duration_s
        self.stream = stream
        self.start = time.monotonic()
        self._last_print = 0.0

    def update(self, sim_time_s: float, force: bool = False) -> None:
        now = time.monotonic()
        # A terminal gets a line rewritten every second; a log file one per 10 s.
        period_s = 1.0 if self.stream.isatty() else 10.0
        if not force and now - self._last_print < period_s:
            return
        self._last_print = now
        sim_time_s = min(sim_time_s, self.duration_s)   # realtime: the simulator's exit
        wall = now - self.start
        rtf = sim_time_s / wall if wall > 0 else 0.0
        end = '\r' if self.stream.isatty() and not force else '\n'
        self.stream.write(f'  sim {sim_time_s:7.2f} / {self.duration_s:g} s | wall '
                          f'{wall:6.1f} s | real-time factor {rtf:5.2f}{end}')
        self.stream.flush()


class RunWatcher:
    """The orchestrator's node on the run's domain: /clock and each node's heartbeat.

    ``/clock`` gives the progress line. Each watched node's heartbeat topic
    (:data:`HEARTBEATS`) is subscribed raw (never deserialized: the callback
    keeps the bytes and the wall time), so that the orchestrator can tell
    which node stopped answering (:meth:`silent`).

    Only the newest sample of each topic matters, so every subscription
    keeps one and :meth:`spin` takes them a few times a second rather than
    as they come: spinning on each of the 1,000-1,500 samples per second
    (``/clock`` and the 500 Hz wrench) took a third of a core on the
    2-core machine the whole run shares (measured with ``top``-style
    CPU sampling in realtime mode: 35 % before, see bench/NOTES.md).
    """

    def __init__(self, domain_id: int, heartbeats: dict[str, str], tick_ns: int,
                 lockstep: bool):
        import rclpy
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                               ReliabilityPolicy)
        from rosgraph_msgs.msg import Clock
        self._rclpy = rclpy
        self.tick_ns = tick_ns
        self.lockstep = lockstep
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('run_scenario_watcher', namespace=topics.NAMESPACE,
                                      context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0
        self.clock_ns: Optional[int] = None       # newest /clock, None before tick 0
        self.ticking_since: Optional[float] = None
        self.last_wall: dict[str, float] = {}     # node -> wall time of its newest output
        self.last_data: dict[str, bytes] = {}     # node -> its newest output (CDR)
        self.topics = dict(heartbeats)
        self.taken = 0                            # samples taken (see spin)
        self.node.create_subscription(
            Clock, topics.CLOCK, self._on_clock,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        # Reliable, so that a heartbeat the transport dropped is not mistaken
        # for silence; depth 1: only the newest one matters.
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        for name, topic in heartbeats.items():
            msg_type = _message_class(topics.TOPIC_TYPES[topics.absolute(topic)])
            self.node.create_subscription(
                msg_type, topic, lambda data, name=name: self._on_heartbeat(name, data),
                reliable, raw=True)

    def _on_clock(self, msg) -> None:
        self.taken += 1
        self.clock_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        self.sim_time_s = self.clock_ns * 1e-9
        if self.ticking_since is None:
            self.ticking_since = time.monotonic()
        self.last_wall['quad_sim'] = time.monotonic()

    def _on_heartbeat(self, name: str, data: bytes) -> None:
        self.taken += 1
        now = time.monotonic()
        self.last_data[name] = data
        self.last_wall[name] = now
        if name == 'quad_sim' and self.ticking_since is None:
            self.ticking_since = now

    def forget(self, name: str, grace_s: float = 0.0) -> None:
        """A node was restarted: its silence counts from ``grace_s`` from now."""
        self.last_wall[name] = time.monotonic() + grace_s
        self.last_data.pop(name, None)

    def last_stamp_ns(self, name: str) -> Optional[int]:
        """Stamp of the newest heartbeat of ``name`` (header.stamp), or None."""
        from quad_common.cdr import CdrError, stamp_ns_of
        data = self.last_data.get(name)
        if data is None:
            return None
        try:
            return stamp_ns_of(data)
        except CdrError:
            return None

    def silent(self, every_ticks: dict[str, int], timeout_s: float) -> Optional[tuple[str, float]]:
        """The first node that stopped answering and for how long (s), else None.

        Nothing is silent before the simulator's first tick (the start barrier
        has its own timeout). The simulator is silent when ``/clock`` (realtime:
        its truth topic) did not move for ``timeout_s``: a missing command
        costs it ``deadline_timeout_s``, never more. Another node is silent
        when it published no heartbeat for ``timeout_s`` and, in lockstep, the
        simulator has moved more than one of the node's periods past its newest
        one: a node that waits for a silent peer still answers each tick after
        its deadline, and one that is due only every 5th tick may well be quiet
        for 5 deadlines while the simulator waits for another node.
        """
        if self.ticking_since is None:
            return None
        now = time.monotonic()
        for name, every in every_ticks.items():
            quiet_s = now - self.last_wall.get(name, self.ticking_since)
            if quiet_s <= timeout_s:
                continue
            if self.lockstep and name != 'quad_sim' and self.clock_ns is not None:
                stamp_ns = self.last_stamp_ns(name)
                newest_tick = -1 if stamp_ns is None else stamp_ns // self.tick_ns
                if self.clock_ns // self.tick_ns <= newest_tick + every:
                    continue
            return name, quiet_s
        return None

    def spin(self, duration_s: float) -> None:
        """Sleep ``duration_s``, then take the newest sample of every topic."""
        time.sleep(duration_s)
        # One ready sample per subscription at most (depth 1); the bound only
        # guards against a publisher faster than this loop.
        for _ in range(4 * (len(self.topics) + 1)):
            taken = self.taken
            self.executor.spin_once(timeout_sec=0.0)
            if self.taken == taken:
                break
        if not self.lockstep and self.ticking_since is not None:
            # Realtime has no /clock: the progress is the wall time since the
            # simulator's output was first heard here (after discovery).
            self.sim_time_s = time.monotonic() - self.ticking_since

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class."""
    import importlib
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _last_mass_estimate_kg(data: Optional[bytes]) -> Optional[float]:
    """m-hat of a serialized /quad/mass_estimate (InertiaStamped), or None."""
    if data is None:
        return None
    from geometry_msgs.msg import InertiaStamped
    from rclpy.serialization import deserialize_message
    mass_kg = deserialize_message(data, InertiaStamped).inertia.m
    return mass_kg if math.isfinite(mass_kg) and mass_kg > 0 else None


@dataclass(frozen=True)
class Supervision:
    """What a run does about a node that dies or stops answering.

    Attributes
    ----------
    restart_on_failure : bool
        Restart a failed node of :data:`RESTARTABLE` (at most
        :data:`MAX_RESTARTS` times each) instead of ending the run.
    silence_timeout_s : float
        Wall seconds without a heartbeat after which a node counts as dead
        (:meth:`RunWatcher.silent`); 0 turns the check off and the heartbeat
        subscriptions with it. Must exceed the schedule's deadline timeout.
    """

    restart_on_failure: bool = False
    silence_timeout_s: float = SILENCE_TIMEOUT_S


#: A restarted node is not checked for silence for this long (wall s): a
#: Python node needs a few seconds to import, start and be discovered, more
#: on a loaded machine.
RESTART_GRACE_S = 20.0


def fly(scenario: Scenario, controller_set: str, mode: str, duration_s: float, out_dir: Path,
        estimator: str = 'lyapunov', stream=sys.stdout,
        supervision: Supervision = Supervision(), rt_priority: int = 0) -> dict:
    """Run one scenario with one controller set; return the node summaries.

    Raises RunFailed if a node died or stopped answering (and was not
    restarted) or the simulator did not finish. A restarted node's summary
    (its counters since the restart) gets ``restarts``.
    """
    bag_dir = out_dir / 'bag'
    log_dir = out_dir / 'logs'
    if bag_dir.exists():
        shutil.rmtree(bag_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    schedule = load_schedule()
    watched = supervision.silence_timeout_s > 0
    plans = {plan.name: plan for plan in plan_run(scenario, controller_set, mode, duration_s,
                                                  bag_dir, estimator, watched, rt_priority)}
    every_ticks = {'quad_sim': 1, 'attitude_controller': schedule.attitude_every_ticks,
                   'position_controller': schedule.position_every_ticks,
                   'mass_estimator': schedule.estimator_every_ticks}
    heartbeats = {name: HEARTBEATS[name] for name in plans if name in HEARTBEATS} \
        if watched else {}
    if watched and mode == 'realtime':
        heartbeats['quad_sim'] = topics.TRUE_MASS    # no /clock in realtime
    watched_every = {name: every_ticks[name] for name in ('quad_sim', *heartbeats)} \
        if watched else {}
    lease = DomainLease()
    processes: dict[str, NodeProcess] = {}
    restarts: dict[str, int] = {}
    ended: set[str] = set()      # nodes whose exit is not a failure (see below)
    watcher = None

    def write_pids() -> None:
        # For tools and tests that need to signal one node of a running run.
        (out_dir / 'pids.json').write_text(json.dumps(
            {name: p.process.pid for name, p in processes.items()}))

    def fail_or_restart(name: str, problem: str) -> None:
        process = processes[name]
        if process.process.poll() is None:
            # Silent: stopped (SIGSTOP) or hung, it would not obey SIGINT either.
            process.process.kill()
            process.process.wait()
        when = f'at sim time {watcher.sim_time_s:.2f} s'
        count = restarts.get(name, 0)
        if supervision.restart_on_failure and name in RESTARTABLE and count < MAX_RESTARTS:
            process.stop()
            restarts[name] = count + 1
            extra = {}
            if name == 'mass_estimator':
                # Warm start: a restarted estimator goes on from the last estimate
                # rather than from the airframe mass (the vehicle would sink).
                mass_kg = _last_mass_estimate_kg(watcher.last_data.get(name))
                if mass_kg is not None:
                    extra['initial_mass_kg'] = mass_kg
            processes[name] = _start(lease, plans[name], log_dir, count + 1, extra)
            watcher.forget(name, RESTART_GRACE_S)
            write_pids()
            stream.write(f'  node {name} {problem} {when}; restarted ({count + 1} of at most '
                         f'{MAX_RESTARTS}), log {processes[name].log_path}\n')
            stream.flush()
            return
        why = ''
        if supervision.restart_on_failure:
            why = (f' (restarted {count} times already)' if name in RESTARTABLE
                   else f' ({name} is not restartable)')
        if name == 'bag_recorder':
            why += (f'; the bag was not closed: read it with bag_info --recover {bag_dir} '
                    '(up to its last complete chunk)')
        raise RunFailed(f'node {name} {problem} {when}{why}; its last log lines:\n'
                        f'{_tail(process)}')

    try:
        watcher = RunWatcher(lease.domain_id, heartbeats, schedule.tick_ns,
                             lockstep=mode == 'lockstep')
        for plan in plans.values():
            processes[plan.name] = _start(lease, plan, log_dir)
        write_pids()
        stream.write(f'{scenario.name} / {controller_set} ({mode}): {len(processes)} nodes on '
                     f'ROS domain {lease.domain_id}, logs in {log_dir}\n')
        progress = Progress(duration_s, stream)
        sim = processes['quad_sim']
        wall_limit = time.monotonic() + max(600.0, 60.0 * duration_s) if mode == 'lockstep' \
            else time.monotonic() + duration_s + 60.0
        while sim.process.poll() is None:
            for name in list(processes):
                code = processes[name].process.poll()
                if code is None or name == 'quad_sim' or name in ended:
                    continue
                if (name == 'scenario_player' and mode == 'lockstep'
                        and watcher.ticking_since is not None):
                    # Lockstep: the simulator's start barrier waited for all of the
                    # player's events, so its program was delivered before tick 0.
                    ended.add(name)
                    stream.write(f'  note: scenario_player exited with code {code} at sim '
                                 f'time {watcher.sim_time_s:.2f} s, after its program was '
                                 'delivered; flying on\n')
                    continue
                fail_or_restart(name, f'exited with code {code}')
            # After its last tick the simulator publishes nothing more while it
            # shuts down (waiting, up to ACK_TIMEOUT_S, for the acknowledgements
            # of readers that died): that is not silence.
            flown = (watcher.sim_time_s >= duration_s - 0.5 * schedule.tick_period_s
                     if mode == 'lockstep' else watcher.ticking_since is not None
                     and time.monotonic() - watcher.ticking_since >= duration_s)
            if watched and not flown:
                quiet = watcher.silent(watched_every, supervision.silence_timeout_s)
                if quiet is not None:
                    name, quiet_s = quiet
                    topic = '/clock' if name == 'quad_sim' and mode == 'lockstep' \
                        else topics.absolute(heartbeats[name])
                    fail_or_restart(name, f'stopped answering (nothing on {topic} for '
                                    f'{quiet_s:.1f} s of wall time)')
            if time.monotonic() > wall_limit:
                raise RunFailed(f'the run did not finish in time (sim time '
                                f'{watcher.sim_time_s:.2f} s); simulator log:\n{_tail(sim)}')
            watcher.spin(0.2)
            progress.update(watcher.sim_time_s)
        progress.update(watcher.sim_time_s, force=True)
        if sim.process.returncode != 0:
            raise RunFailed(f'node quad_sim exited with code {sim.process.returncode} at sim '
                            f'time {watcher.sim_time_s:.2f} s; its last log lines:\n'
                            f'{_tail(sim)}')
        watcher.spin(DRAIN_S)
    finally:
        _stop_all(processes)
        if watcher is not None:
            watcher.close()
        lease.release()
    result = summaries(processes)
    for name, count in restarts.items():
        result.setdefault(name, {'node': name})['restarts'] = count
    return result


def _print_summary(summary: dict[str, dict], stream) -> int:
    """One line per node; return the total of missed deadlines."""
    missed = 0
    for name, s in summary.items():
        missed += int(s.get('missed_deadlines', 0))
        fields = ', '.join(f'{k} {v}' for k, v in s.items() if k not in ('node', 'mode'))
        stream.write(f'  {name}: {fields}\n')
    return missed


def run(args: argparse.Namespace, stream=sys.stdout) -> int:
    """The command: validate, fly one or two controller sets, report."""
    vehicle = load_vehicle()
    schedule = load_schedule()
    if 0 < args.silence_timeout <= schedule.deadline_timeout_s:
        # A node waiting for a silent peer answers once per deadline: a shorter
        # silence timeout would blame it instead of the peer.
        raise ConfigError('--silence-timeout', '', f'{args.silence_timeout:g} s must exceed '
                          f'schedule.deadline_timeout_s ({schedule.deadline_timeout_s:g} s) '
                          'or be 0 (off)')
    supervision = Supervision(args.restart_on_failure, args.silence_timeout)
    scenario = load_scenario(args.scenario, vehicle)
    sets = list(CONTROLLER_SETS) if args.compare else [args.controller or scenario.controller]
    for controller_set in sets:
        validate_controller_set(controller_set, scenario, args.estimator)
    duration_s = args.duration if args.duration else scenario.duration_s
    out_root = Path(args.out) if args.out else Path('runs') / scenario.name
    reports = {}
    for controller_set in sets:
        out_dir = out_root / controller_set if args.compare else out_root
        summary = fly(scenario, controller_set, args.mode, duration_s, out_dir,
                      args.estimator, stream, supervision, args.rt_priority)
        missed = _print_summary(summary, stream)
        stream.write(f'  missed deadlines: {missed}; bag: {out_dir / "bag"}\n')
        if not args.no_report:
            from quad_sim.report import report_bag
            reports[controller_set] = report_bag(out_dir / 'bag', out_dir, scenario=scenario,
                                                 missed_deadlines=missed)
    if len(reports) == 2:
        from quad_sim.report import compare_reports, load_run, write_figures
        table = compare_reports(list(reports.values()), list(reports))
        comparison = out_root / 'comparison'
        comparison.mkdir(parents=True, exist_ok=True)
        (comparison / 'table.md').write_text(table + '\n')
        # Both runs overlaid in each figure, from the two bags.
        write_figures([load_run(out_root / s / 'bag', label=s) for s in reports],
                      comparison / 'figures')
        stream.write(f'\n{table}\n\ncomparison: {comparison}/table.md and figures/\n')
    return 0


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``run_scenario``."""
    parser = argparse.ArgumentParser(
        prog='run_scenario', description='Fly one of the paper\'s scenarios with all nodes '
        'as separate processes, record it to a bag and report from the bag.')
    parser.add_argument('scenario', help='scenario name (config/scenarios/<name>.yaml) or path')
    parser.add_argument('--controller', choices=CONTROLLER_SETS,
                        help='controller set (default: the scenario\'s)')
    parser.add_argument('--compare', action='store_true',
                        help='fly fo_ib and pid one after the other and print both side by side')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--duration', type=float, help='simulated seconds (default: the '
                        'scenario\'s)')
    parser.add_argument('--out', help='output directory (default: runs/<scenario>)')
    parser.add_argument('--estimator', choices=ESTIMATORS, default='lyapunov',
                        help='mass estimator of the fo_ib set')
    parser.add_argument('--no-report', action='store_true', help='skip report and figures')
    parser.add_argument('--restart-on-failure', action='store_true',
                        help='restart a controller or the estimator that died or stopped '
                        f'answering (at most {MAX_RESTARTS} times each) and fly on')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='P',
                        help='realtime mode: run the 500 Hz simulator and attitude controller '
                        'under SCHED_FIFO priority P, the 100 Hz position controller and '
                        'estimator at P - 1 (1-99; needs root, CAP_SYS_NICE or `ulimit -r`; '
                        'default 0 = the normal scheduler)')
    parser.add_argument('--silence-timeout', type=float, default=SILENCE_TIMEOUT_S,
                        metavar='S', help='wall seconds without output after which a node '
                        f'counts as dead (default {SILENCE_TIMEOUT_S:g}; 0 = no check)')
    args = parser.parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        parser.error('--duration must be > 0')
    if args.silence_timeout < 0:
        parser.error('--silence-timeout must be >= 0')
    if not 0 <= args.rt_priority <= 99:
        parser.error('--rt-priority must be in [0, 99]')
    if args.rt_priority and args.mode != 'realtime':
        parser.error('--rt-priority applies to --mode realtime only (lockstep waits for '
                     'messages, not for the clock)')
    try:
        return run(args)
    except ConfigError as exc:
        print(f'run_scenario: configuration error: {exc}', file=sys.stderr)
        return 2
    except RunFailed as exc:
        print(f'run_scenario: run failed: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('run_scenario: interrupted; nodes stopped, the bag so far is kept',
              file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
