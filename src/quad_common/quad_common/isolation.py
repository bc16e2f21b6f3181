"""Run isolation: a private ROS domain per run, and node processes started in it.

Every run (``run_scenario``, a test) leases its own ``ROS_DOMAIN_ID`` through
a lock file held for its lifetime, so that parallel runs on one machine never
share a domain, and keeps discovery on localhost. ``OwnContext`` is a node
of a test or a tool on an rclpy context of its own, on one domain;
``RosTestHarness`` is the in-process side of a node test on the leased one.
"""

from __future__ import annotations

import fcntl
import functools
import math
import os
import random
import signal
import sys
import subprocess
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

# Fast DDS on Linux: domain ids 0..101 map to valid port ranges; 0 is the
# default everybody uses, so tests stay clear of it.
_DOMAIN_RANGE = range(10, 101)
_LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'quad_ros_domains'


class DomainLease:
    """Exclusive use of one ROS domain id while the lease is held."""

    def __init__(self):
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = list(_DOMAIN_RANGE)
        random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(candidates)
        for domain_id in candidates:
            handle = open(_LOCK_DIR / f'{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle = handle
            return
        raise RuntimeError(f'no free ROS domain id in {_DOMAIN_RANGE}')

    def env(self, base: Optional[dict] = None) -> dict:
        """A process environment on this domain with localhost discovery."""
        env = dict(os.environ if base is None else base)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['PYTHONUNBUFFERED'] = '1'
        return env

    def release(self) -> None:
        """Give the domain back."""
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


class OwnContext:
    """A node on an rclpy context of its own, on one ROS domain, with its own executor.

    The in-process side of a test or a tool: ``rclpy.init`` on a fresh
    context (``domain_id`` None: the environment's ``ROS_DOMAIN_ID``, as
    every ROS tool), one node (``namespace=None``: the root namespace;
    ``node_options`` go to ``create_node``) and a single-threaded executor.
    rclpy installs no signal handler (``SignalHandlerOptions.NO``): its
    handler shuts the context down on Ctrl-C, also while a spin is inside a
    take (a RuntimeError there). Ctrl-C stays Python's: a KeyboardInterrupt,
    or, given an armed ``interrupt``, one raised by the spins below, between
    two ``spin_once`` (see :mod:`quad_common.interrupts`).

    ``spin_period_s`` is the default ``spin_once`` timeout, s. ``close()``
    (or leaving a ``with``) destroys the node and shuts the context down;
    it is idempotent.
    """

    def __init__(self, domain_id: Optional[int], node_name: str,
                 namespace: Optional[str] = '/quad', spin_period_s: float = 0.02,
                 interrupt=None, **node_options):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self._rclpy = rclpy
        self.spin_period_s = spin_period_s
        self.interrupt = interrupt
        self.node = None
        self.executor = None
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(node_name, namespace=namespace, context=self.context,
                                          **node_options)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    def spin_once(self, timeout_s: Optional[float] = None) -> None:
        """Run at most one ready callback, waiting up to ``timeout_s`` (default the period), s.

        With an ``interrupt``, its request is checked before and after: the
        KeyboardInterrupt is raised here, never inside the take.
        """
        if self.interrupt is not None:
            self.interrupt.check()
        self.executor.spin_once(timeout_sec=self.spin_period_s if timeout_s is None
                                else timeout_s)
        if self.interrupt is not None:
            self.interrupt.check()

    def spin_until(self, predicate: Callable[[], object], timeout_s: Optional[float],
                   period_s: Optional[float] = None) -> bool:
        """Process callbacks until ``predicate()`` holds; whether it holds at the end.

        ``timeout_s`` wall s (None: no limit); ``period_s`` the ``spin_once``
        timeout (default ``spin_period_s``), s.
        """
        deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            self.spin_once(period_s)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time."""
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        """Destroy the node and shut the context down; a second call does nothing."""
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=0.0)
            self.executor = None
        if self.node is not None:
            self.node.destroy_node()
            self.node = None
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'OwnContext':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RosTestHarness(OwnContext):
    """A node in the test process on its own rclpy context, on one ROS domain.

    ``namespace=None`` puts the node in the root namespace. Subclasses add
    their publishers and subscriptions to ``self.node`` and call ``close()``
    when done. ``spin_period_s`` is the ``spin_once`` timeout of the spin
    loops, s (see :class:`OwnContext`).
    """

    def __init__(self, domain_id: int, node_name: str, namespace: Optional[str] = '/quad',
                 spin_period_s: float = 0.02):
        super().__init__(domain_id, node_name, namespace, spin_period_s)

    def play_simulator_time_mode(self, mode: str) -> None:
        """Announce ``mode`` on the latched ``/quad/time_mode``, as the simulator does.

        A controller commands only in the simulator's mode
        (:mod:`quad_common.time_mode`), so a harness that plays the
        simulator announces it; announce before the node starts, so that the
        latched sample it gets is this one.
        """
        from std_msgs.msg import String
        from quad_common.qos import LATCHED_QOS
        if getattr(self, '_time_mode_publisher', None) is None:
            self._time_mode_publisher = self.node.create_publisher(
                String, '/quad/time_mode', LATCHED_QOS)
        self._time_mode_publisher.publish(String(data=mode))

    def watch_ready(self, node_name: str) -> list:
        """Subscribe node ``node_name``'s latched readiness flag; a list of the flags seen."""
        from std_msgs.msg import Bool
        from quad_common.qos import LATCHED_QOS
        from quad_common.readiness import ready_topic_of
        flags: list = []
        self.node.create_subscription(Bool, f'/quad/{ready_topic_of(node_name)}',
                                      lambda msg: flags.append(msg.data), LATCHED_QOS)
        return flags


def find_executable(package: str, executable: str) -> Path:
    """Path of ``lib/<package>/<executable>`` in the colcon install space."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise FileNotFoundError(f'package {package!r} is not in the ament index: '
                                'build the workspace (make setup) and source it') from exc
    path = prefix / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: build the workspace (make setup)')
    return path


@dataclass
class NodeProcess:
    """A node started as a separate process, its output captured to a file."""

    name: str
    process: subprocess.Popen       # or a Popen-like (quad_sim.forkserver.ForkedProcess)
    log_path: Path

    def log(self) -> str:
        """Everything the process printed so far."""
        return self.log_path.read_text(errors='replace')

    def wait_for_log(self, predicate: Callable[[str], bool], timeout_s: float) -> bool:
        """Poll the log until ``predicate(text)`` holds; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.log()):
                return True
            if self.process.poll() is not None:
                return predicate(self.log())
            time.sleep(0.05)
        return False

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT, then SIGKILL if it does not exit; return the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def start_node(lease: DomainLease, package: str, executable: str, log_dir: Path,
               params: Optional[dict] = None, args: Optional[list[str]] = None,
               name: Optional[str] = None,
               spawn: Optional[Callable[[list[str], dict, Path], object]] = None,
               env: Optional[dict] = None) -> NodeProcess:
    """Start ``package``/``executable`` on the lease's domain with ``-p`` parameters.

    ``spawn(command, env, log_path)``: what starts the process instead of a
    fresh ``subprocess.Popen`` (``run_scenario``'s fork server,
    :mod:`quad_sim.forkserver`): a Popen-like object whose output goes to
    ``log_path``. ``env``: variables set for this process only.
    """
    command = [str(find_executable(package, executable))] + list(args or [])
    if params:
        command += ['--ros-args', *parameter_arguments(params)]
    name = name or executable
    log_path = Path(log_dir) / f'{name}.log'
    process = (spawn or spawn_fresh)(command, {**lease.env(), **(env or {})}, log_path)
    return NodeProcess(name, process, log_path)


#: Fast DDS participant ids for restarted node processes (:func:`restart_profile`):
#: clear of the ids a run's own participants get (0, 1, ... in start order), and
#: below 60, so that their ports stay in the domain's range.
RESTART_PARTICIPANT_IDS = range(30, 60)
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
_PROFILES_NS = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'


def restart_profile(participant_id: int, out_path: Path, base: Optional[Path] = None) -> Path:
    """Write a Fast DDS profile file for a restarted node: ``base``'s, with its own participant id.

    ``base`` defaults to the file this process's ``FASTRTPS_DEFAULT_PROFILES_FILE``
    names (config/fastdds.xml), whose profiles are kept; the default
    participant profile gets ``participant_id`` (created if absent).

    Why: Fast DDS gives a new participant the lowest free id, so a node
    restarted after a kill gets its dead predecessor's, and with it the
    shared-memory port the dead one left behind. Opening that port, Fast DDS
    2.14 (these wheels) removes it as a zombie while the other processes go on
    writing into the removed segment, and the new process hears nothing
    (eProsima/Fast-DDS#5053; the fix, PR #4728, is not in 2.14). Measured
    here, a subscriber stopped (SIGSTOP), killed and started again beside a
    500 Hz publisher: 8 of 42 restarts heard nothing with the reused id, 0 of
    32 with an id of their own.
    """
    ET.register_namespace('', _PROFILES_NS)
    if base is None and os.environ.get(PROFILES_ENV):
        base = Path(os.environ[PROFILES_ENV])
    root = (ET.parse(base).getroot() if base is not None
            else ET.Element(f'{{{_PROFILES_NS}}}profiles'))
    participant = next((p for p in root.iter(f'{{{_PROFILES_NS}}}participant')
                        if p.get('is_default_profile') == 'true'), None)
    if participant is None:
        participant = ET.SubElement(root, f'{{{_PROFILES_NS}}}participant',
                                    profile_name='quad_restarted_participant',
                                    is_default_profile='true')
    rtps = participant.find(f'{{{_PROFILES_NS}}}rtps')
    if rtps is None:
        rtps = ET.SubElement(participant, f'{{{_PROFILES_NS}}}rtps')
    element = rtps.find(f'{{{_PROFILES_NS}}}participantID')
    if element is None:
        element = ET.SubElement(rtps, f'{{{_PROFILES_NS}}}participantID')
    element.text = str(int(participant_id))
    ET.indent(root)
    ET.ElementTree(root).write(out_path, encoding='UTF-8', xml_declaration=True)
    return Path(out_path)


def spawn_fresh(command: list[str], env: dict, log_path: Path) -> subprocess.Popen:
    """``command`` as a new process (an interpreter of its own), output to ``log_path``."""
    with open(log_path, 'w') as log_file:       # the child has its own copy
        return subprocess.Popen(command, env=env, stdout=log_file, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL,
                                preexec_fn=functools.partial(stop_with_parent, os.getpid()))


def parameter_arguments(params: dict) -> list[str]:
    """``-p name:=value`` for each parameter (ROS arguments, after ``--ros-args``)."""
    out = []
    for key, value in params.items():
        out += ['-p', f'{key}:={_param_text(value)}']
    return out


def stop_with_parent(parent_pid: Optional[int] = None) -> None:
    """In the child, before exec (or at a fork): SIGTERM it when its parent dies.

    A run killed with SIGKILL cannot stop its nodes; without this a realtime
    node would fly on, orphaned, and load the machine for the next run.
    Linux only (prctl PR_SET_PDEATHSIG). The function was looked up in the
    parent: a child forked from a threaded process must not import or load.
    ``parent_pid`` (the parent's, taken before the fork): a parent that died
    before the signal was armed never sends it, so the child then ends itself.
    """
    if _PRCTL is not None:
        _PRCTL(1, signal.SIGTERM)              # PR_SET_PDEATHSIG = 1
        if parent_pid is not None and os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)


def _find_prctl():
    import ctypes
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _find_prctl() if sys.platform.startswith('linux') else None


def _param_text(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    if isinstance(value, str):
        return f'"{value}"' if value else "''"
    return repr(value)
