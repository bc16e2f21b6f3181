"""``run_scenario``: start every node of a run as a separate process, fly, record, report.

    run_scenario NAME [--controller fo_ib|pid] [--compare] [--mode lockstep|realtime]
                 [--conditions ideal|realistic|FILE] [--duration S] [--out DIR]
                 [--estimator lyapunov|kalman] [--no-report] [--compose]
                 [--restart-on-failure] [--silence-timeout S] [--rt-priority P]
                 [--params-file FILE]... [--no-fail-on-criteria]

What a run does (there is no ``launch`` here, so this is the launch file):

1. Validates the vehicle, the schedule, the scenario and the controller set's
   parameter file (``config/<set>.yaml``: YAML syntax, unknown parameters,
   invalid values) before anything starts, so that a typo fails at once with
   a message naming file, key and problem (exit 2, no node started). Each
   ``--params-file`` is validated the same way, merged over the set's file
   in order (:func:`controller_parameters`); the merge is written to
   ``DIR/params.yaml``, the one parameter file the controller nodes read.
   ``--conditions`` (:mod:`quad_sim.conditions`, default ``ideal``) is loaded
   and checked here too and given to the simulator; with ``--compare`` both
   sets fly the same conditions.
2. Leases a private ROS domain (localhost discovery: concurrent runs do not
   hear each other) and starts, each as its own process with its output in
   ``DIR/logs/<node>.log``: the recorder, the simulator, the mass estimator
   (``fo_ib`` only), the position and attitude controllers and the scenario
   player. Each process is forked from the fork server that the entry point
   (:mod:`quad_sim.run_scenario`) started first, which imported every node
   module and loaded its kernels once (:mod:`quad_sim.forkserver`): here a
   run reached tick 0 in 2.0 s instead of 6.2 s with every node started
   afresh (docs/benchmarks.md). In lockstep the simulator does not tick
   before every peer is up (its start barrier). With ``--compose`` the same
   nodes, with the same parameters, run in one process instead
   (``node_container``, :mod:`quad_sim.nodes.container`; its log
   ``DIR/logs/node_container.log``): it ticked about twice as fast, and the
   bag is the same, byte for byte; only the container is supervised then,
   and nothing can be restarted.
3. Shows the progress (:class:`Progress`: sim time, real-time factor, ETA)
   while the simulator flies the scenario's duration; it exits by itself at
   the end. Meanwhile it watches every node (below).
4. Stops every node (SIGINT, then SIGKILL for what will not stop), the
   recorder last so that it has everything, collects each node's summary
   (ticks, missed deadlines, rejected messages, restarts; printed one
   readable line per node, kept as JSON in ``DIR/summaries.json``), warns
   of every non-zero safety counter (:data:`SAFETY_COUNTERS`), writes the
   report and figures from the bag (``DIR/report.json``, ``DIR/figures/``)
   and prints the scenario's pass criteria and the verdict.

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
completed (and passed its criteria). Never restarted: the simulator (its
state is the plant; a new one would be a new flight from the ground at
t = 0) and the recorder (a bag cannot be continued by another process;
``bag_info --recover`` reads the one it left up to its last complete
chunk): either one dying ends the run.

The scenario player exiting after the simulator's first tick is not a
failure in lockstep: the start barrier waited for its whole program, which
was delivered before tick 0; the run notes it and flies on. (A restarted
position controller then gets no setpoints again and holds where it is.)

Exit status (:data:`EXIT_CODES`): 0 the run completed and passed its
criteria (or none applied, or ``--no-report``), 1 the run failed (a node
died or stopped answering), 2 configuration or usage error (nothing
started), 3 the run completed and failed its criteria (0 with
``--no-fail-on-criteria``), 130 interrupted.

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
import contextlib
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
from quad_common.interrupts import DeferredInterrupt
from quad_common.isolation import (PROFILES_ENV, RESTART_PARTICIPANT_IDS, DomainLease,
                                   NodeProcess, OwnContext, restart_profile, start_node)
from quad_common.node_base import SUMMARY_MARKER
from quad_common.summary import summary_line

from quad_sim import fuzz
from quad_sim.analysis.ablation import COMBINATIONS, overrides_of
from quad_sim.conditions import DEFAULT_CONDITIONS, load_conditions
from quad_sim.engine.offline import build_controller_set, params_file
from quad_sim.forkserver import NodeLauncher
from quad_sim.analysis.metrics import FAIL, NOT_APPLICABLE, PASS
from quad_sim.scenario import (CONTROLLER_SETS, FlowEvent, PoseSetpoint, Scenario,
                               TrajectorySetpoint, load_scenario)

ESTIMATORS = ('lyapunov', 'kalman')
LOG_TAIL_LINES = 15

#: ``run_scenario``'s exit status and what it means.
#: The scenario a live session starts with: take off and hover (config/scenarios/live.yaml).
LIVE_SCENARIO = 'live'

EXIT_CODES = {0: 'the run completed and passed its pass criteria (or none applied, or '
                 '--no-report)',
              1: 'the run failed: a node died or stopped answering, or it did not finish',
              2: 'configuration or usage error (nothing was started)',
              3: 'the run completed and failed its pass criteria (--no-fail-on-criteria: 0)',
              130: 'interrupted (Ctrl-C): the nodes were stopped, the bag so far is kept'}
EXIT_FAILED_CRITERIA = 3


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


def validate_controller_set(controller_set: str, scenario: Scenario, estimator: str) -> None:
    """Build the set's controllers from its parameter file exactly as the nodes will.

    Raises ConfigError naming the file and the key before anything starts.
    """
    path = params_file(controller_set)
    if not path.exists():
        raise ConfigError(str(path), '', 'parameter file of the controller set is missing')
    build_controller_set(controller_set, load_vehicle(), load_schedule(), path, estimator,
                         nominal_mass_kg=scenario.initial_mass_kg)


def controller_nodes(controller_set: str) -> tuple[str, ...]:
    """The nodes of a controller set that read its parameter file, in start order."""
    estimator = ('mass_estimator',) if controller_set == 'fo_ib' else ()
    return (*estimator, 'position_controller', 'attitude_controller')


#: The run's own option for a parameter it sets on the command line (for the
#: message refusing it in a ``--params-file``).
_COMMAND_LINE_OPTIONS = {'method': '--estimator', 'mode': '--mode',
                         'realtime.priority': '--rt-priority',
                         'nominal_mass_kg': "the scenario's initial mass",
                         'config_dir': '$QUAD_CONFIG_DIR', 'use_sim_time': '--mode'}


@dataclass(frozen=True)
class ControllerParameters:
    """The parameters a run's controller nodes fly with: their files merged, and the command line.

    Attributes
    ----------
    controller_set : str
    sources : tuple of pathlib.Path
        The set's file, then each ``--params-file``, in the order applied (a
        later file's value wins, as with several ``--params-file`` in ROS 2).
    nodes : dict of str to dict
        Node name -> its parameters from the files (dotted names), less those
        in ``command_line``.
    command_line : dict of str to dict
        Node name -> the parameters ``run_scenario`` gives it with ``-p``,
        which win over any parameter file.
    """

    controller_set: str
    sources: tuple
    nodes: dict
    command_line: dict = field(default_factory=dict)

    def text(self) -> str:
        """A ROS 2 parameter file, one section per node (what ``DIR/params.yaml`` holds)."""
        import yaml
        sources = ', then '.join(str(p) for p in self.sources)
        lines = [f'# Parameters the {self.controller_set} controller nodes flew with, written '
                 'by run_scenario:', f'# {sources} (a later file wins).',
                 f'# Fly them again: run_scenario SCENARIO --controller {self.controller_set} '
                 '--params-file <this file>']
        for node, values in self.nodes.items():
            given = {k: v for k, v in self.command_line.get(node, {}).items()
                     if not k.startswith('start_barrier.')}   # wiring, not flight
            if given:
                lines.append(f'# {node} also gets, on its command line (winning over this '
                             'file): ' + ', '.join(f'{k} {v}' for k, v in given.items()))
            lines.append(yaml.safe_dump({f'/quad/{node}': {'ros__parameters': values}},
                                        sort_keys=False, default_flow_style=False,
                                        width=1000).rstrip())
        return '\n'.join(lines) + '\n'

    def write(self, path: Path) -> Path:
        path.write_text(self.text(), encoding='utf-8')
        return path


def controller_parameters(controller_set: str, scenario: Scenario, estimator: str,
                          extra_files=(), command_line: Optional[dict] = None
                          ) -> ControllerParameters:
    """Validate the set's parameter file and each extra one, merged in order.

    The set's file is validated by :func:`validate_controller_set`. Each file
    of ``extra_files`` (``--params-file``) must be a ROS 2 parameter file
    whose sections are ``/**`` or nodes of the set; its values are checked
    against the node's parameter specs as the set's are (unknown name, type,
    range), and the set is built again with every file so far merged in, so
    that a value valid alone but not with the rest is blamed on the file that
    brought it. A parameter of ``command_line`` (node -> what ``run_scenario``
    passes with ``-p``) or ``use_sim_time`` in an extra file is refused: the
    command line wins, so the file's value would silently not fly.

    Raises ConfigError naming the file, the node's section and the key.
    """
    from fo_attitude_controller import parameters as attitude_parameters
    from ib_position_controller import stage as position_stage
    from mass_estimator import stage as estimator_stage
    from quad_common.config import load_yaml_file
    from quad_common.param_spec import load_node_parameters, resolve

    from quad_sim.engine.offline import COMMON_PARAMETERS

    validate_controller_set(controller_set, scenario, estimator)
    command_line = command_line or {}
    specs = {module.NODE_NAME: module.PARAMETERS
             for module in (attitude_parameters, position_stage, estimator_stage)}
    nodes = controller_nodes(controller_set)
    set_path = params_file(controller_set)
    sections = {'/**', *(f'/quad/{n}' for n in nodes), *(f'quad/{n}' for n in nodes)}
    merged = {node: load_node_parameters(set_path, f'/quad/{node}') for node in nodes}
    given: dict[str, dict] = {node: {} for node in nodes}    # from the extra files so far
    vehicle, schedule = load_vehicle(), load_schedule()
    sources = [set_path]
    for index, path in enumerate(Path(f) for f in extra_files):
        if not path.is_file():
            raise ConfigError(str(path), '', 'no such parameter file')
        data = load_yaml_file(path)
        if not isinstance(data, dict):
            raise ConfigError(str(path), '', 'a parameter file must map node names to sections')
        for key in data:
            if key not in sections:
                raise ConfigError(str(path), str(key), f'no node of the {controller_set} set '
                                  'reads this section (its controller nodes: '
                                  f'{", ".join("/quad/" + n for n in nodes)}; or /**)')
        for node in nodes:
            source = f'{path} [/quad/{node}]'
            values = load_node_parameters(path, f'/quad/{node}')
            for key in values:
                if key in command_line.get(node, {}) or key == 'use_sim_time':
                    option = _COMMAND_LINE_OPTIONS.get(key)
                    raise ConfigError(source, key, 'set by run_scenario on the node\'s command '
                                      f'line{f" ({option})" if option else ""}, which wins '
                                      'over any parameter file')
            resolve(specs[node], values, source, ignore=COMMON_PARAMETERS)
            given[node].update(values)
        try:
            build_controller_set(controller_set, vehicle, schedule, set_path, estimator,
                                 nominal_mass_kg=scenario.initial_mass_kg, overrides=given)
        except ConfigError as exc:
            section = exc.source[len(str(set_path)):] \
                if exc.source.startswith(str(set_path)) else ''
            over = set_path.name + (' and the files before it' if index else '')
            raise ConfigError(f'{path}{section}', exc.key,
                              f'{exc.problem} (merged over {over})') from exc
        sources.append(path)
    for node in nodes:
        merged[node].update(given[node])
        merged[node] = {k: v for k, v in merged[node].items()
                        if k not in command_line.get(node, {})}
    return ControllerParameters(controller_set, tuple(sources), merged,
                                {n: dict(command_line.get(n, {})) for n in nodes})


#: Outputs of the simulator the recorder alone subscribes (besides /quad/odom).
SIM_RECORDED = (topics.CLOCK, topics.GROUND_TRUTH_ODOM, topics.ROTOR_SPEEDS, topics.TRUE_MASS,
                topics.TRUE_DISTURBANCE)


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

#: ``--compose``: the process every node of the run shares (quad_sim.nodes.container).
CONTAINER = 'node_container'
#: A run's start-barrier settle time, s (the simulator's own default, for nodes
#: started by hand, is 0.5). What the settle used to cover, the player's setpoints
#: still in flight to the position controller, its ready flag now proves
#: (``start_barrier.received``, :func:`received_counts`).
SETTLE_S = 0.1

#: Default ``--silence-timeout``, wall seconds.
SILENCE_TIMEOUT_S = 10.0


def wiring(controller_set: str, estimator: str, watched: bool = True,
           fuzzer: bool = False) -> dict[str, dict[str, int]]:
    """The lockstep nodes of a run, each with its outputs and their subscriber counts.

    A count includes the recorder and, with ``watched``, the orchestrator's
    subscription of the node's heartbeat (:data:`HEARTBEATS`); with
    ``fuzzer``, the fuzzer's subscription of each stream topic
    (:data:`quad_sim.fuzz.STREAM_TOPICS`). Each node waits for its outputs
    to match these counts before it reports ready (:mod:`quad_common.readiness`).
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
    if fuzzer:
        for outputs in nodes.values():
            for topic in outputs.keys() & set(fuzz.STREAM_TOPICS):
                outputs[topic] += 1
    return nodes


def fuzzer_publishers(node: str, fuzzer: bool) -> dict:
    """``start_barrier.publishers`` of ``node``: with the fuzzer, two on each topic
    it fuzzes for that node (the real producer and the fuzzer), so that the fuzzer's
    match cannot stand in for the real one, nor its first messages be lost."""
    if not fuzzer:
        return {}
    return {'start_barrier.publishers': [f'{topic}=2' for topic, nodes in
                                         fuzz.INPUT_TOPICS.items() if node in nodes]}


def conditions_argument(name_or_path: str) -> str:
    """What the simulator's ``conditions`` parameter gets: a shipped name as it
    is, a file as an absolute path (a node's working directory is not ours)."""
    text = str(name_or_path)
    if text.endswith(('.yaml', '.yml')) or '/' in text:
        return str(Path(text).resolve())
    return text


def received_counts(scenario: Scenario, topic_kinds: dict[str, type]) -> list[str]:
    """``start_barrier.received`` of a lockstep node: per topic, how many of the
    player's program messages it takes (one per setpoint or event of the
    topic's kind), for the topics with any."""
    program = (*scenario.program.setpoints, *scenario.program.flows)
    counts = {topic: sum(isinstance(item, kind) for item in program)
              for topic, kind in topic_kinds.items()}
    return [f'{topic}={count}' for topic, count in counts.items() if count]


def _ready_params(outputs: dict[str, int]) -> dict:
    return {'start_barrier.subscribers': [f'{topic}={count}' for topic, count in outputs.items()]}


def plan_run(scenario: Scenario, controller_set: str, mode: str, duration_s: float,
             bag_dir: Path, estimator: str, watched: bool = True,
             rt_priority: int = 0, params_path: Optional[Path] = None,
             conditions: str = DEFAULT_CONDITIONS, fuzzer: bool = False,
             compose: bool = False) -> list[NodePlan]:
    """The processes of one run, in start order (recorder first).

    ``compose``: the nodes will share one process (``node_container``).

    Lockstep: the position controller (and an estimator that takes the
    flows) reports ready only once the player's setpoints (flows) are in
    (:func:`received_counts`), so the simulator's barrier settles for
    :data:`SETTLE_S` only.

    ``fuzzer``: the start barrier also waits for the links of a fuzzer on
    the run's domain (test/test_fuzz.py: it publishes on every topic of
    :data:`quad_sim.fuzz.INPUT_TOPICS` and subscribes ``/clock`` and every
    stream topic), counted besides the real peers (:func:`wiring`,
    :func:`fuzzer_publishers`). The flight is the same.

    ``conditions``: the simulator's flight conditions, a shipped name or a
    file (given to it as :func:`conditions_argument`); the bag's metadata
    names them.

    ``params_path``: the parameter file of the controller nodes (default: the
    set's, ``config/<set>.yaml``; a run gives them ``DIR/params.yaml``).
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
    lockstep = mode == 'lockstep'
    # Put after **common: only the nodes with a control period get it.
    fast = {'realtime.priority': rt_priority} if rt_priority else {}
    slow = {'realtime.priority': max(1, rt_priority - 1)} if rt_priority else {}
    wires = wiring(controller_set, estimator, watched, fuzzer)
    ticked = sorted(wires)
    peers = [*ticked, 'scenario_player', 'bag_recorder']
    odom_subscribers = len(ticked) + 1 + fuzzer   # with the recorder (and the fuzzer)
    links = [topic for node in ticked for topic, count in wires[node].items() if count > 1]
    plans = [NodePlan('bag_recorder', 'quad_sim', 'bag_record',
                      params={'use_sim_time': lockstep, 'mode': mode},
                      args=('-o', str(bag_dir), '--custom-data', f'scenario={scenario.name}',
                            f'controller={controller_set}', f'mode={mode}',
                            f'conditions={load_conditions(conditions).name}'))]
    plans.append(NodePlan('quad_sim', 'quad_sim', 'quad_sim_node', params={
        **common, 'conditions': conditions_argument(conditions), 'duration_s': duration_s,
        'initial_payload_kg': scenario.initial_payload_kg,
        'start_barrier.nodes': peers,
        'start_barrier.odom_subscribers': odom_subscribers,
        'start_barrier.topics': links,
        'start_barrier.ready_nodes': ticked,
        # The recorder, and on /clock the orchestrator's watcher (and the fuzzer) besides.
        'start_barrier.subscribers': [f'{topic}={2 + fuzzer if topic == topics.CLOCK else 1}'
                                      for topic in SIM_RECORDED],
        **fuzzer_publishers('quad_sim', fuzzer),
        'start_barrier.scenario_player': True,
        # Realtime too: the vehicle's clock starts when every node is up.
        'start_barrier.realtime': not lockstep, **fast,
        'start_barrier.settle_s': SETTLE_S}))
    set_file = ('--ros-args', '--params-file', str(params_path or params_file(controller_set)))
    # Eq. (33)'s a from the commanded flows: the estimator listens to the player too.
    knows_flow = controller_set == 'fo_ib' and scenario.known_mass_rate == 'flow'
    flow_link = knows_flow and bool(scenario.program.flows)
    if controller_set == 'fo_ib':
        estimator_params = {**common, 'method': estimator,
                            **_ready_params(wires['mass_estimator']),
                            **fuzzer_publishers('mass_estimator', fuzzer), **slow}
        if knows_flow:
            estimator_params['mass_rate_from_flow'] = True
        if flow_link:
            estimator_params['start_barrier.publishers'] = [
                *estimator_params.get('start_barrier.publishers', ()), f'{topics.PAYLOAD_FLOW}=1']
            if lockstep:
                estimator_params['start_barrier.received'] = received_counts(
                    scenario, {topics.PAYLOAD_FLOW: FlowEvent})
        plans.append(NodePlan('mass_estimator', 'mass_estimator', 'mass_estimator_node',
                              params=estimator_params, args=set_file))
    position_params = {**common, **_ready_params(wires['position_controller']),
                       **fuzzer_publishers('position_controller', fuzzer), **slow}
    setpoints = received_counts(scenario, {topics.SETPOINT_POSE: PoseSetpoint,
                                           topics.SETPOINT_TRAJECTORY: TrajectorySetpoint})
    if lockstep and setpoints:
        position_params['start_barrier.received'] = setpoints
    if controller_set == 'pid':
        # The PID baseline flies with the mass it was told at take-off.
        position_params['nominal_mass_kg'] = scenario.initial_mass_kg
    plans.append(NodePlan('position_controller', 'ib_position_controller',
                          'position_controller_node', params=position_params, args=set_file))
    plans.append(NodePlan('attitude_controller', 'fo_attitude_controller',
                          'attitude_controller_node',
                          params={**common, **_ready_params(wires['attitude_controller']),
                                  **fuzzer_publishers('attitude_controller', fuzzer),
                                  # Failsafe hover thrust until (pid: without) an m_hat.
                                  'nominal_mass_kg': scenario.initial_mass_kg, **fast},
                          args=set_file))
    player_params = {**common, 'scenario': scenario.source,
                     'min_subscribers': 2}     # the receiver and the recorder
    if flow_link:
        player_params['subscribers'] = [f'{topics.PAYLOAD_FLOW}=3']   # and the estimator
    plans.append(NodePlan('scenario_player', 'quad_sim', 'scenario_player',
                          params=player_params))
    return plans


def command_line_parameters(scenario: Scenario, controller_set: str, mode: str, estimator: str,
                            watched: bool = True, rt_priority: int = 0) -> dict[str, dict]:
    """Controller node -> the parameters :func:`plan_run` gives it with ``-p``."""
    nodes = controller_nodes(controller_set)
    return {plan.name: dict(plan.params)
            for plan in plan_run(scenario, controller_set, mode, scenario.duration_s,
                                 Path('bag'), estimator, watched, rt_priority)
            if plan.name in nodes}


def _start(lease: DomainLease, plan: NodePlan, log_dir: Path, restart: int = 0,
           extra_params: Optional[dict] = None, spawn=None,
           participant_id: Optional[int] = None) -> NodeProcess:
    """Start one planned node; restart N logs to ``<node>.restart-N.log``.

    ``spawn``: what starts the process (:func:`quad_common.isolation.start_node`).
    ``participant_id``: its Fast DDS participant id (a restart's own, written
    to ``<node>.restart-N.fastdds.xml``: :func:`quad_common.isolation.restart_profile`).
    """
    log_name = f'{plan.name}.restart-{restart}' if restart else plan.name
    env = None
    if participant_id is not None:
        profile = restart_profile(participant_id, log_dir / f'{log_name}.fastdds.xml')
        env = {PROFILES_ENV: str(profile)}
    return start_node(lease, plan.package, plan.executable, log_dir,
                      params={**plan.params, **(extra_params or {})},
                      args=list(plan.args), name=log_name, spawn=spawn, env=env)


def _tail(process: NodeProcess, lines: int = LOG_TAIL_LINES) -> str:
    text = process.log().rstrip().splitlines()[-lines:]
    return '\n'.join(f'    {line}' for line in text)


def summaries(processes: dict[str, NodeProcess]) -> dict[str, dict]:
    """Each node's QUAD_SUMMARY line, parsed, by the node's name (several in a container)."""
    out = {}
    for name, process in processes.items():
        for line in process.log().splitlines():
            if line.startswith(SUMMARY_MARKER):
                summary = json.loads(line[len(SUMMARY_MARKER):])
                out[summary.get('node', name)] = summary
    return out


#: After the simulator's last tick, a moment for the progress line to catch up.
#: No sample is lost by stopping then: each node, at shutdown, waits until the
#: recorder acknowledged what it published (``wait_for_acknowledgements``).
DRAIN_S = 0.2


def _stop_all(processes: dict[str, NodeProcess]) -> None:
    """SIGINT every node, the recorder last; SIGKILL what will not stop.

    The nodes other than the recorder are signalled all at once: each may
    spend up to :data:`quad_common.node_base.ACK_TIMEOUT_S` waiting for a dead
    reader's acknowledgements (after a kill), and one after the other those waits would add up.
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
    """The progress of a flight: sim time, real-time factor and ETA.

    On a terminal a bar redrawn in place (every :attr:`TTY_PERIOD_S`);
    elsewhere (a log, a pipe) one line per :attr:`LOG_PERIOD_S` of wall time.
    The real-time factor and the ETA come from the rate since the simulator
    first moved, so the start-up (nodes importing, discovery) does not skew
    them; before that there is no ETA. Cheap: between lines :meth:`update`
    reads the clock and returns.
    """

    LOG_PERIOD_S = 1.0
    TTY_PERIOD_S = 0.2
    BAR_WIDTH = 24

    def __init__(self, duration_s: float, stream=sys.stdout):
        self.duration_s = duration_s
        self.stream = stream
        self.tty = bool(getattr(stream, 'isatty', lambda: False)())
        self.period_s = self.TTY_PERIOD_S if self.tty else self.LOG_PERIOD_S
        self.start = time.monotonic()
        self._due = self.start    # next output, on a grid of periods from the start
        self._moving: Optional[tuple[float, float]] = None   # (wall, sim) s when sim first moved
        self._drawn = 0           # characters of the bar now on the terminal line

    def update(self, sim_time_s: float, force: bool = False) -> None:
        """Show ``sim_time_s`` (s) if a period passed; ``force``: now, and end the line."""
        now = time.monotonic()
        if self._moving is None and sim_time_s > 0.0:
            self._moving = (now, sim_time_s)
        if not force and now < self._due - 1e-6:
            return
        # On the grid, not a period after the last output: the caller's loop
        # (0.2 s plus its work) would otherwise stretch every period.
        self._due += self.period_s * max(1, math.floor((now - self._due) / self.period_s) + 1)
        sim_time_s = min(sim_time_s, self.duration_s)   # realtime: the simulator's exit
        wall_s = now - self.start
        rtf = eta = None
        if self._moving is not None and now > self._moving[0] and sim_time_s > self._moving[1]:
            rtf = (sim_time_s - self._moving[1]) / (now - self._moving[0])
            eta = (self.duration_s - sim_time_s) / rtf
        rtf_text = '  -- ' if rtf is None else f'{rtf:5.2f}'
        eta_text = '--' if eta is None else _duration_text(eta)
        if not self.tty:
            self.stream.write(f'  sim {sim_time_s:7.2f} / {self.duration_s:g} s | wall '
                              f'{wall_s:6.1f} s | real-time factor {rtf_text} | ETA {eta_text}\n')
            self.stream.flush()
            return
        done = sim_time_s / self.duration_s if self.duration_s > 0 else 1.0
        filled = int(round(done * self.BAR_WIDTH))
        line = (f'  [{"#" * filled}{"." * (self.BAR_WIDTH - filled)}] {100 * done:3.0f} %  '
                f'sim {sim_time_s:.2f} / {self.duration_s:g} s  real-time factor {rtf_text}  '
                f'ETA {eta_text}  wall {wall_s:.1f} s')
        # Pad over a longer previous line; the cursor stays on the line until the end.
        self.stream.write('\r' + line.ljust(self._drawn) + ('\n' if force else ''))
        self._drawn = 0 if force else len(line)
        self.stream.flush()

    def newline(self) -> None:
        """End the bar being drawn, so that other output starts on a line of its own."""
        if self._drawn:
            self.stream.write('\n')
            self._drawn = 0


class LiveStatus:
    """The status line of a live session (``quad_cmd status``'s, from inside the run).

    Same interface as :class:`Progress`: on a terminal redrawn in place, else
    one line per second. It reads the run's domain with its own node
    (:class:`quad_sim.command.Commander`).
    """

    def __init__(self, domain_id: int, stream=sys.stdout):
        from quad_sim.command import Commander, StatusView
        self.stream = stream
        self.tty = bool(getattr(stream, 'isatty', lambda: False)())
        self.period_s = Progress.TTY_PERIOD_S * 2.5 if self.tty else Progress.LOG_PERIOD_S
        self.commander = Commander(timeout_s=10.0, domain_id=domain_id)
        self.view = StatusView(self.commander)
        self._due = time.monotonic() + self.period_s
        self._drawn = 0

    def update(self, sim_time_s: float, force: bool = False) -> None:
        """Take the messages that came in; show the line if a period passed."""
        self.commander.spin_some()
        now = time.monotonic()
        if not force and now < self._due:
            return
        self._due = now + self.period_s
        line = '  ' + self.view.line()
        if self.tty:
            self.stream.write('\r' + line.ljust(self._drawn))
            self._drawn = len(line)
        else:
            self.stream.write(line + '\n')
        self.stream.flush()

    def newline(self) -> None:
        if self._drawn:
            self.stream.write('\n')
            self._drawn = 0

    def close(self) -> None:
        self.commander.close()


def live_banner(domain_id: int, duration_s: float) -> str:
    """How to command a live session from another terminal."""
    until = f'for {duration_s:g} s' if duration_s > 0 else 'until Ctrl-C'
    cmd = f'ROS_DOMAIN_ID={domain_id} scripts/ros2run quad_sim quad_cmd'
    return (f'  live session on ROS domain {domain_id}, {until} (Ctrl-C ends it; the bag and '
            'the report are kept). From another terminal:\n'
            f'    {cmd} goto 1 1 2          # fly to (1, 1, 2) m\n'
            f'    {cmd} drop 2.5            # release 2.5 kg\n'
            f'    {cmd} status              # the live line, in that terminal\n')


def _duration_text(seconds: float) -> str:
    """``95.2`` -> ``1 min 35 s``; under a minute ``12.3 s``."""
    if seconds < 60.0:
        return f'{seconds:.1f} s'
    minutes, rest = divmod(int(round(seconds)), 60)
    return f'{minutes} min {rest:02d} s'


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
                 lockstep: bool, interrupt=None):
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                               ReliabilityPolicy)
        from rosgraph_msgs.msg import Clock
        self.tick_ns = tick_ns
        self.lockstep = lockstep
        # interrupt (a DeferredInterrupt, armed): Ctrl-C raised between spins.
        self.own = OwnContext(domain_id, 'run_scenario_watcher', topics.NAMESPACE,
                              interrupt=interrupt)
        self.node = self.own.node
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
            self.own.spin_once(0.0)
            if self.taken == taken:
                break
        if not self.lockstep and self.ticking_since is not None:
            # Realtime has no /clock: the progress is the wall time since the
            # simulator's output was first heard here (after discovery).
            self.sim_time_s = time.monotonic() - self.ticking_since

    def close(self) -> None:
        """Destroy the node and shut its context down (idempotent)."""
        self.own.close()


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
        supervision: Supervision = Supervision(), rt_priority: int = 0,
        parameters: Optional[ControllerParameters] = None, live: bool = False,
        conditions: str = DEFAULT_CONDITIONS, fuzzer: bool = False,
        compose: bool = False, launcher: Optional[NodeLauncher] = None) -> dict:
    """Run one scenario with one controller set; return the node summaries.

    ``launcher``: what starts the node processes (:mod:`quad_sim.forkserver`:
    forked from a pre-imported parent); None: each afresh.

    ``compose``: every node in one process (``node_container``,
    :mod:`quad_sim.nodes.container`) instead of one process each; the same
    nodes, parameters, topics and bag. Only the simulator's ``/clock`` is
    watched then (the one process either answers or not), and nothing is
    restarted.

    ``fuzzer``: wait for test_fuzz.py's fuzzer at the start barrier (:func:`plan_run`).

    ``conditions``: the flight conditions the simulator flies, a shipped name
    or a conditions file (:mod:`quad_sim.conditions`).

    ``parameters``: what the controller nodes fly with (default: the set's
    file alone), written to ``out_dir/params.yaml``, the file they read. The
    summaries are written to ``out_dir/summaries.json`` as well.

    ``live`` (realtime mode): a live session. ``duration_s`` 0 flies until
    Ctrl-C (SIGINT), which ends the session like the end of a run (every
    node stopped, the bag closed, the summaries returned); the progress line
    is the live status (:class:`LiveStatus`) and the domain is printed with
    a ``quad_cmd`` example, for commands from another terminal.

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
    if compose and supervision.restart_on_failure:
        raise ConfigError('--restart-on-failure', '', 'restarts one node\'s process; with '
                          '--compose every node shares one')
    # Composed, the watcher subscribes /clock only: the nodes' heartbeats are not links.
    heartbeat_links = watched and not compose
    if parameters is None:
        parameters = controller_parameters(
            controller_set, scenario, estimator, (),
            command_line_parameters(scenario, controller_set, mode, estimator,
                                    heartbeat_links, rt_priority))
    params_path = parameters.write(out_dir / 'params.yaml')
    flight_conditions = load_conditions(conditions)
    plans = {plan.name: plan for plan in plan_run(scenario, controller_set, mode, duration_s,
                                                  bag_dir, estimator, heartbeat_links,
                                                  rt_priority, params_path, conditions,
                                                  fuzzer, compose)}
    every_ticks = {'quad_sim': 1, 'attitude_controller': schedule.attitude_every_ticks,
                   'position_controller': schedule.position_every_ticks,
                   'mass_estimator': schedule.estimator_every_ticks}
    heartbeats = {name: HEARTBEATS[name] for name in plans if name in HEARTBEATS} \
        if heartbeat_links else {}
    if watched and mode == 'realtime':
        heartbeats['quad_sim'] = topics.TRUE_MASS    # no /clock in realtime
    watched_every = {name: every_ticks[name] for name in ('quad_sim', *heartbeats)} \
        if watched else {}
    lease = DomainLease()
    processes: dict[str, NodeProcess] = {}
    restarts: dict[str, int] = {}
    ended: set[str] = set()      # nodes whose exit is not a failure (see below)
    watcher = None
    progress = None             # Progress, or LiveStatus in a live session
    interrupt = DeferredInterrupt()     # armed while a live session is watched
    endless = live and duration_s <= 0
    # The process the simulator runs in, and what the run calls it.
    sim_name = CONTAINER if compose else 'quad_sim'
    spawn = launcher.spawn if launcher is not None else None

    def write_pids() -> None:
        # For tools and tests that need to signal one node of a running run.
        (out_dir / 'pids.json').write_text(json.dumps(
            {name: p.process.pid for name, p in processes.items()}))

    def fail_or_restart(name: str, problem: str) -> None:
        if compose:
            name = CONTAINER        # every node is in it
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
            # Each restart its own participant id: not the dead process's (see
            # restart_profile), nor an earlier restart's, which may be dead too.
            participant_id = RESTART_PARTICIPANT_IDS[sum(restarts.values()) - 1]
            processes[name] = _start(lease, plans[name], log_dir, count + 1, extra, spawn,
                                     participant_id)
            watcher.forget(name, RESTART_GRACE_S)
            write_pids()
            progress.newline()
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

    def watch(sim: NodeProcess, wall_limit: float) -> None:
        """Until the simulator exits: restart or fail dead and silent nodes, show progress."""
        while sim.process.poll() is None:
            interrupt.check()           # a live session's Ctrl-C, taken here, between spins
            for name in list(processes):
                code = processes[name].process.poll()
                if code is None or name == sim_name or name in ended:
                    continue
                if (name == 'scenario_player' and mode == 'lockstep'
                        and watcher.ticking_since is not None):
                    # Lockstep: the simulator's start barrier waited for all of the
                    # player's events, so its program was delivered before tick 0.
                    ended.add(name)
                    progress.newline()
                    stream.write(f'  note: scenario_player exited with code {code} at sim '
                                 f'time {watcher.sim_time_s:.2f} s, after its program was '
                                 'delivered; flying on\n')
                    continue
                fail_or_restart(name, f'exited with code {code}')
            # After its last tick the simulator publishes nothing more while it
            # shuts down (waiting, up to ACK_TIMEOUT_S, for the acknowledgements
            # of readers that died): that is not silence.
            if endless:
                flown = False
            elif mode == 'lockstep':
                flown = watcher.sim_time_s >= duration_s - 0.5 * schedule.tick_period_s
            else:
                flown = (watcher.ticking_since is not None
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

    try:
        if compose:
            from quad_sim.nodes.container import write_plan
            plan_path = write_plan(out_dir / 'plan.json', plans.values())
            processes[CONTAINER] = start_node(lease, 'quad_sim', CONTAINER, log_dir,
                                              args=[str(plan_path)], spawn=spawn)
            where = f'{len(plans)} nodes in one process ({CONTAINER})'
        else:
            for plan in plans.values():
                processes[plan.name] = _start(lease, plan, log_dir, spawn=spawn)
            where = f'{len(processes)} nodes'
        write_pids()
        # After the nodes: the watcher's participant announces itself while theirs come
        # up. Before them, its first announcements were over when the forked nodes
        # started, and each of them that waits for the watcher's subscription learnt of
        # it at its next periodic announcement only.
        watcher = RunWatcher(lease.domain_id, heartbeats, schedule.tick_ns,
                             lockstep=mode == 'lockstep', interrupt=interrupt)
        stream.write(f'{scenario.name} / {controller_set} ({mode}, {flight_conditions.name} '
                     f'conditions): {where} on ROS domain {lease.domain_id}, '
                     f'logs in {log_dir}\n'
                     f'  parameters: {", then ".join(str(p) for p in parameters.sources)}; '
                     f'as flown: {params_path}\n')
        if live:
            stream.write(live_banner(lease.domain_id, duration_s))
            progress = LiveStatus(lease.domain_id, stream)
        else:
            progress = Progress(duration_s, stream)
        stream.flush()
        sim = processes[sim_name]
        wall_limit = (math.inf if endless else
                      time.monotonic() + max(600.0, 60.0 * duration_s) if mode == 'lockstep'
                      else time.monotonic() + duration_s + 60.0)
        # A live session defers Ctrl-C to the loop: raised inside an rclpy take, the
        # KeyboardInterrupt comes out as a RuntimeError ("Unable to convert call argument").
        if live:
            interrupt.arm()
        try:
            watch(sim, wall_limit)
        except KeyboardInterrupt:
            if not live:
                raise
            progress.newline()
            stream.write('  Ctrl-C: ending the live session (nodes stopped, bag closed, '
                         'report written)\n')
            interrupted = True
        else:
            interrupted = False
        finally:
            interrupt.disarm()          # stopping the nodes: Ctrl-C at once
        if not interrupted:
            progress.update(watcher.sim_time_s, force=True)
            if sim.process.returncode != 0:
                raise RunFailed(f'node {sim_name} exited with code {sim.process.returncode} at '
                                f'sim time {watcher.sim_time_s:.2f} s; its last log lines:\n'
                                f'{_tail(sim)}')
            watcher.spin(DRAIN_S)
    finally:
        if progress is not None:
            progress.newline()
            if isinstance(progress, LiveStatus):
                progress.close()
        _stop_all(processes)
        if watcher is not None:
            watcher.close()
        lease.release()
    result = summaries(processes)
    for name, count in restarts.items():
        result.setdefault(name, {'node': name})['restarts'] = count
    (out_dir / 'summaries.json').write_text(json.dumps(result, indent=2) + '\n')
    return result


# -- what a run prints at its end --------------------------------------------------------
def _count(n: int, word: str, plural: Optional[str] = None) -> str:
    return f'{n} {word if n == 1 else plural or word + "s"}'


def _sim_ticks(n: int, schedule) -> str:
    return f'{_count(n, "tick")} ({n * schedule.tick_period_s:.3f} s of sim time)'


#: Summary counters that say a flight did not go as planned, each with the
#: sentence of its warning, from (count, the node's summary, the schedule); a
#: sentence of None says nothing (said by another counter's warning). A node
#: without a counter has nothing to warn about.
SAFETY_COUNTERS = {
    'failsafe_activations': lambda n, s, schedule: (
        f'the land failsafe took over {_count(n, "time")} (no valid wrench command in time) '
        f'and flew the level descent for {_sim_ticks(int(s.get("failsafe_ticks", 0)), schedule)}'),
    'failsafe_ticks': lambda n, s, schedule: None if s.get('failsafe_activations') else (
        f'the land failsafe flew the level descent for {_sim_ticks(n, schedule)}'),
    'saturated_ticks': lambda n, s, schedule: (
        f'the rotors saturated on {_sim_ticks(n, schedule)}: the commanded wrench was more '
        'than the four rotors can produce at once, and the mixer cut it down'),
    'rejected_messages': lambda n, s, schedule: (
        f'refused {_count(n, "invalid message")} and flew on with the last valid values'),
    'core_faults': lambda n, s, schedule: (
        f'its control core computed a non-finite value {_count(n, "time")} and held its last '
        'good output'),
    'missed_deadlines': lambda n, s, schedule: (
        f'missed {_count(n, "deadline")}: an input it waits for did not come within '
        f'{schedule.deadline_timeout_s:g} s of wall time, and it went on with the last one'),
    'restarts': lambda n, s, schedule: (
        f'was restarted {_count(n, "time")} after it died or stopped answering (its counters '
        'are those since its last restart)'),
    'geofence_breaches': lambda n, s, schedule: (
        f'the vehicle left the flight box {_count(n, "time")}, and the geofence abandoned the '
        'mission and held inside the box'),
    'time_mode_refusals': lambda n, s, schedule: (
        f'refused to command {_count(n, "time")} because its time mode differs from the '
        "simulator's (lockstep or realtime)"),
    'lost_messages': lambda n, s, schedule: (
        f'{_count(n, "message")} never reached it: their publishers dropped them from their '
        'keep-last history before the recorder took them, so the bag has gaps (its log names '
        'the topics)'),
}


def safety_warnings(summary: dict[str, dict], schedule, log_dir: Optional[Path] = None
                    ) -> list[str]:
    """``WARNING:`` sentences for every non-zero :data:`SAFETY_COUNTERS` counter of every node."""
    lines = []
    for name, s in summary.items():
        for counter, sentence in SAFETY_COUNTERS.items():
            n = s.get(counter)
            if isinstance(n, bool) or not isinstance(n, (int, float)) or n <= 0:
                continue
            text = sentence(int(n), s, schedule)
            if text:
                where = f'; see {_log_of(log_dir, name)}' if log_dir is not None else ''
                lines.append(f'WARNING: {name}: {text}{where}')
    return lines


def _log_of(log_dir: Path, node: str) -> Path:
    """The log a node wrote: its own, or the container's in a ``--compose`` run."""
    own = log_dir / f'{node}.log'
    container = log_dir / f'{CONTAINER}.log'
    return container if not own.exists() and container.exists() else own


#: The pass criteria in words (a criterion not listed shows its key).
_CRITERION_LABELS = {
    'final_position_error_m': 'final position error',
    'max_altitude_deviation_after_mass_change_m': 'altitude deviation after mass change',
    'mass_estimate_error_ratio': 'mass estimate error',
    'path_rms_error_m': 'path RMS error',
    'max_missed_deadlines': 'missed deadlines',
}


def _criterion_quantity(name: str, value: Optional[float]) -> str:
    """A criterion's value or bound with its unit (a ratio as %)."""
    if value is None:
        return 'n/a'
    if name.endswith('_ratio'):
        return f'{100.0 * value:.4g} %'
    if name.endswith('_m'):
        return f'{value:.4g} m'
    if name == 'max_missed_deadlines':
        return f'{value:.0f}'
    return f'{value:.4g}'


def verdict_lines(report: dict) -> list[str]:
    """A report's pass criteria (value, bound, PASS/FAIL/N/A) and verdict, from ``report_bag``."""
    criteria = report.get('criteria') or []
    if not criteria:
        lines = [f'pass criteria: none (scenario {report.get("scenario")} has none)']
    else:
        rows = [(_CRITERION_LABELS.get(c['name'], c['name']),
                 _criterion_quantity(c['name'], c['value']),
                 '<= ' + _criterion_quantity(c['name'], c['threshold']),
                 c['status'].upper(), c['detail']) for c in criteria]
        widths = [max(len(row[i]) for row in rows) for i in range(4)]
        lines = [f'pass criteria of {report.get("scenario")}:']
        lines += [f'  {label:<{widths[0]}}  {value:>{widths[1]}} {bound:<{widths[2]}}  '
                  f'{status:<{widths[3]}}  {detail}'
                  for label, value, bound, status, detail in rows]
    applicable = [c for c in criteria if c['status'] != NOT_APPLICABLE]
    failed = [_CRITERION_LABELS.get(c['name'], c['name']) for c in applicable
              if c['status'] == FAIL]
    not_applicable = len(criteria) - len(applicable)
    extra = f', {not_applicable} not applicable' if not_applicable else ''
    if report.get('verdict') == FAIL:
        lines.append(f'verdict: FAIL ({len(failed)} of {len(applicable)} criteria failed: '
                     f'{", ".join(failed)}{extra})')
    elif report.get('verdict') == PASS:
        lines.append(f'verdict: PASS ({len(applicable)} of {len(applicable)} criteria '
                     f'passed{extra})')
    else:
        lines.append('verdict: N/A (no pass criterion applies to this run)')
    return lines


def conclude(scenario: Scenario, summary: dict[str, dict], out_dir: Path, no_report: bool,
             stream, conditions: str = DEFAULT_CONDITIONS) -> Optional[dict]:
    """After a flight: its summary lines, warnings, report and verdict; return the report.

    None with ``no_report`` (no report, so no verdict). The node summaries go
    into ``report.json`` too (``node_summaries``), and the flight conditions
    (``conditions``: name and description).
    """
    for name, s in summary.items():
        stream.write(f'  {summary_line(name, s)}\n')
    missed = sum(int(s.get('missed_deadlines', 0)) for s in summary.values())
    stream.write(f'  missed deadlines: {missed}; bag: {out_dir / "bag"}\n')
    for line in safety_warnings(summary, load_schedule(), out_dir / 'logs'):
        stream.write(f'  {line}\n')
    if no_report:
        stream.write('  verdict: none (--no-report: no report, so the pass criteria were not '
                     'checked)\n')
        stream.flush()
        return None
    from quad_sim.analysis.report import report_bag
    report = report_bag(out_dir / 'bag', out_dir, scenario=scenario, missed_deadlines=missed)
    report['node_summaries'] = summary
    flown = load_conditions(conditions)
    report['conditions'] = {'name': flown.name, 'description': flown.description}
    (out_dir / 'report.json').write_text(json.dumps(report, indent=2, allow_nan=False) + '\n',
                                         encoding='utf-8')
    for line in verdict_lines(report):
        stream.write(f'  {line}\n')
    stream.write(f'  report: {out_dir / "report.json"}, figures in {out_dir / "figures"}\n')
    stream.flush()
    return report


def _compare(reports: dict[str, dict], out_root: Path, stream,
             conditions: str = DEFAULT_CONDITIONS) -> None:
    from quad_sim.analysis.report import compare_reports, load_run, write_figures
    table = compare_reports(list(reports.values()), list(reports))
    flown = load_conditions(conditions)
    comparison = out_root / 'comparison'
    comparison.mkdir(parents=True, exist_ok=True)
    (comparison / 'table.md').write_text(table + '\n')
    # Both runs overlaid in each figure, from the two bags.
    write_figures([load_run(out_root / s / 'bag', label=s) for s in reports],
                  comparison / 'figures')
    stream.write(f'\nunder {flown.name} conditions ({flown.description}):\n{table}\n\n'
                 f'comparison: {comparison}/table.md and figures/\n')


def exit_status(reports: dict[str, Optional[dict]], fail_on_criteria: bool, stream) -> int:
    """0, or :data:`EXIT_FAILED_CRITERIA` if a flown run failed its criteria (and that counts)."""
    failed = [name for name, report in reports.items()
              if report is not None and report['verdict'] == FAIL]
    if not failed:
        return 0
    runs = ' and '.join(failed)
    if not fail_on_criteria:
        stream.write(f'note: {runs} failed the pass criteria; exit status 0 '
                     '(--no-fail-on-criteria)\n')
        return 0
    print(f'run_scenario: {runs} completed but failed the pass criteria (exit status '
          f'{EXIT_FAILED_CRITERIA}; --no-fail-on-criteria exits 0)', file=sys.stderr)
    return EXIT_FAILED_CRITERIA


def validate(args: argparse.Namespace) -> tuple[Scenario, list[str], dict]:
    """Everything a run needs, checked before any node starts: (scenario, sets, parameters).

    ``parameters``: set -> its :class:`ControllerParameters`. Raises ConfigError
    (also for ``--conditions``: an unknown name or a bad file).
    """
    conditions = getattr(args, 'conditions', DEFAULT_CONDITIONS)
    try:
        load_conditions(conditions)
    except ConfigError as exc:
        raise ConfigError(f'--conditions {conditions}', '', str(exc)) from exc
    vehicle = load_vehicle()
    schedule = load_schedule()
    if 0 < args.silence_timeout <= schedule.deadline_timeout_s:
        # A node waiting for a silent peer answers once per deadline: a shorter
        # silence timeout would blame it instead of the peer.
        raise ConfigError('--silence-timeout', '', f'{args.silence_timeout:g} s must exceed '
                          f'schedule.deadline_timeout_s ({schedule.deadline_timeout_s:g} s) '
                          'or be 0 (off)')
    scenario = load_scenario(args.scenario, vehicle)
    _resolve_combination(args, scenario)
    sets = list(CONTROLLER_SETS) if args.compare else [args.controller or scenario.controller]
    watched = args.silence_timeout > 0
    parameters = {s: controller_parameters(
        s, scenario, args.estimator, args.params_files,
        command_line_parameters(scenario, s, args.mode, args.estimator, watched,
                                args.rt_priority)) for s in sets}
    return scenario, sets, parameters


#: The ablation's combinations that are not a shipped set (quad_sim.analysis.ablation).
ABLATION_SETS = {c.name: c for c in COMBINATIONS if c.name not in CONTROLLER_SETS}


def _resolve_combination(args: argparse.Namespace, scenario: Scenario) -> None:
    """``--controller NAME`` of an ablation combination: its base set, its estimator (it
    wins over ``--estimator``) and its overrides as the first ``--params-file`` (a file
    written for the run and removed when the process exits; what flew is in the run's
    ``params.yaml`` as always)."""
    combination = ABLATION_SETS.get(args.controller or '')
    if combination is None:
        return
    import atexit
    import shutil
    import tempfile

    from quad_sim.tuning.output import parameter_sections_text
    sections = {f'/quad/{node}': values for node, values in
                overrides_of(combination, scenario.initial_mass_kg).items()}
    header = [f'{combination.name}: the {combination.base_set} set with {combination.attitude} '
              f'attitude and {combination.position} (quad_sim.analysis.ablation)']
    scratch = Path(tempfile.mkdtemp(prefix=f'{combination.name}-'))
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)   # the nodes have read it
    path = scratch / f'{combination.name}.yaml'
    path.write_text(parameter_sections_text(sections, header), encoding='utf-8')
    print(f'{combination.name}: the {combination.base_set} set, {combination.attitude} '
          f'attitude, {combination.position} (its overrides go into the run\'s params.yaml)')
    args.controller = combination.base_set
    args.estimator = combination.estimator
    args.params_files = [str(path), *args.params_files]


def run(args: argparse.Namespace, stream=sys.stdout,
        launcher: Optional[NodeLauncher] = None) -> int:
    """The command: validate, fly one or two controller sets, report; return the exit status.

    ``launcher``: what starts the node processes; None: a :class:`NodeLauncher`
    of this run's, started first, so that its fork server imports while the run
    is validated and planned (a usage error kills it).
    """
    with (contextlib.nullcontext(launcher) if launcher is not None
          else NodeLauncher(stream)) as launcher:
        scenario, sets, parameters = validate(args)
        return _fly_sets(args, stream, launcher, scenario, sets, parameters)


def _fly_sets(args: argparse.Namespace, stream, launcher: NodeLauncher, scenario: Scenario,
              sets: list[str], parameters: dict) -> int:
    supervision = Supervision(args.restart_on_failure, args.silence_timeout)
    if getattr(args, 'live', False):
        duration_s = args.duration or 0.0       # 0: until Ctrl-C
    else:
        duration_s = args.duration if args.duration else scenario.duration_s
    conditions = getattr(args, 'conditions', DEFAULT_CONDITIONS)
    name = load_conditions(conditions).name
    # Ideal keeps runs/<scenario>; other conditions get a directory of their own.
    default_out = Path('runs') / (scenario.name if name == DEFAULT_CONDITIONS
                                  else f'{scenario.name}-{name}')
    out_root = Path(args.out) if args.out else default_out
    reports: dict[str, Optional[dict]] = {}
    for controller_set in sets:
        out_dir = out_root / controller_set if args.compare else out_root
        summary = fly(scenario, controller_set, args.mode, duration_s, out_dir,
                      args.estimator, stream, supervision, args.rt_priority,
                      parameters[controller_set], live=getattr(args, 'live', False),
                      conditions=conditions, fuzzer=getattr(args, 'fuzzer', False),
                      compose=getattr(args, 'compose', False), launcher=launcher)
        reports[controller_set] = conclude(scenario, summary, out_dir, args.no_report, stream,
                                           conditions)
    if args.compare and not args.no_report:
        _compare(reports, out_root, stream, conditions)
    return exit_status(reports, args.fail_on_criteria, stream)


def main(argv: Optional[list[str]] = None, launcher: Optional[NodeLauncher] = None) -> int:
    """The ``run_scenario`` command (its entry point, :mod:`quad_sim.run_scenario`,
    starts the ``launcher``'s fork server first; None: a fork server of its own)."""
    parser = argparse.ArgumentParser(
        prog='run_scenario', description='Fly one of the paper\'s scenarios with all nodes '
        'as separate processes, record it to a bag and report from the bag.',
        epilog='exit status:\n' + '\n'.join(f'  {code:<4} {meaning}'
                                             for code, meaning in EXIT_CODES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('scenario', nargs='?',
                        help='scenario name (config/scenarios/<name>.yaml) or path '
                        f'(with --live: default {LIVE_SCENARIO!r})')
    parser.add_argument('--controller', choices=(*CONTROLLER_SETS, *ABLATION_SETS),
                        help='controller set (default: the scenario\'s), or a combination of '
                        'the ablation (docs/ablation.md): attitude x position x mass')
    parser.add_argument('--compare', action='store_true',
                        help='fly fo_ib and pid one after the other and print both side by side')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'),
                        help='time mode of every node (default lockstep; realtime with --live)')
    parser.add_argument('--live', action='store_true',
                        help='a live session: realtime, until Ctrl-C (or --duration), the '
                        'scenario\'s program first, then commands from quad_cmd in another '
                        'terminal; the bag, report and summaries are written at the end')
    parser.add_argument('--conditions', default=DEFAULT_CONDITIONS, metavar='NAME',
                        help='flight conditions: a name of config/conditions/ (ideal, '
                        'realistic) or a conditions file; the sensor errors on /quad/odom and '
                        'the vehicle that flies (default: %(default)s; --compare flies both '
                        'sets under them)')
    parser.add_argument('--duration', type=float, help='simulated seconds (default: the '
                        'scenario\'s)')
    parser.add_argument('--out', help='output directory (default: runs/<scenario>, '
                        'runs/<scenario>-<conditions> under other conditions than ideal)')
    parser.add_argument('--estimator', choices=ESTIMATORS, default='lyapunov',
                        help='mass estimator of the fo_ib set')
    parser.add_argument('--no-report', action='store_true',
                        help='skip report, figures and the pass criteria (no verdict)')
    parser.add_argument('--no-fail-on-criteria', dest='fail_on_criteria', action='store_false',
                        help='exit 0 when a run completed but failed its pass criteria '
                        f'(default: exit {EXIT_FAILED_CRITERIA})')
    parser.add_argument('--params-file', action='append', default=[], dest='params_files',
                        metavar='FILE', help='a ROS 2 parameter file for the controller nodes '
                        '(e.g. tune_gains\' attitude_gains_fopid.yaml), merged over the set\'s '
                        'config/<set>.yaml and validated like it; repeatable, a later file '
                        'wins; what was flown is written to DIR/params.yaml')
    parser.add_argument('--compose', action='store_true',
                        help='every node in one process under one executor (like a ROS 2 '
                        'component container: the same nodes, parameters, topics and bag); '
                        'starts and flies faster; no --restart-on-failure or --rt-priority')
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
    parser.add_argument('--fuzzer', action='store_true',
                        help='a fuzzer joins the run (test/test_fuzz.py; make fuzz): the start '
                        'barrier also waits for its links, so that it cannot stand in for a '
                        'real peer (lockstep, one fo_ib run with the lyapunov estimator)')
    args = parser.parse_args(argv)
    if args.fuzzer and (args.compare or args.live or args.mode == 'realtime'
                        or args.estimator != 'lyapunov'
                        or (args.controller or 'fo_ib') != 'fo_ib'):
        parser.error('--fuzzer: the fuzzer\'s topic table (quad_sim.fuzz.INPUT_TOPICS) is '
                     'the wiring of one lockstep fo_ib run with the lyapunov estimator')
    if args.live:
        if args.mode == 'lockstep':
            parser.error('--live flies in realtime (commands come from a terminal, on the wall '
                         'clock); drop --mode lockstep')
        if args.compare:
            parser.error('--live flies one controller set; drop --compare')
        args.mode = 'realtime'
        args.scenario = args.scenario or LIVE_SCENARIO
    elif args.scenario is None:
        parser.error('the scenario is required (or --live)')
    args.mode = args.mode or 'lockstep'
    if args.duration is not None and args.duration <= 0:
        parser.error('--duration must be > 0')
    if args.silence_timeout < 0:
        parser.error('--silence-timeout must be >= 0')
    if not 0 <= args.rt_priority <= 99:
        parser.error('--rt-priority must be in [0, 99]')
    if args.rt_priority and args.mode != 'realtime':
        parser.error('--rt-priority applies to --mode realtime only (lockstep waits for '
                     'messages, not for the clock)')
    if args.compose and (args.restart_on_failure or args.rt_priority or args.fuzzer):
        parser.error('--compose runs every node in one process: --restart-on-failure (one '
                     'node\'s process), --rt-priority (one priority per rate) and --fuzzer '
                     'need a process per node')
    if args.params_files and args.compare:
        # A gains file is for one controller (it sets `controller:` and that
        # controller's gains): over the other set it would fly something else.
        parser.error('--params-file cannot be used with --compare: the two sets fly different '
                     'controllers, and one file would make the second set fly the first one\'s '
                     'controller or leave it unchanged; fly each set with --controller SET '
                     '--params-file FILE --out DIR and compare the bags with bag_report')
    # SIGTERM (a process manager, `kill`) ends a run like Ctrl-C: nodes stopped,
    # the bag closed; a live session also writes its report.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run(args, sys.stdout, launcher)     # the stdout of now, not of import time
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
