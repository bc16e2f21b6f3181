"""Helpers shared by the benchmarks (not a test, not installed).

* :func:`machine_facts`: what ``docs/benchmarks.md`` says about the machine.
* :func:`write_json`: a benchmark's ``--json`` output.
* :func:`time_calls`: wrap a method so that each call's wall time is kept.
* :func:`stage_step_costs`: microseconds per ``step()`` of each controller
  stage, stepped as its node steps it on the inputs of a real flight.
* :class:`ScenarioRun`: one ``run_scenario`` as a subprocess, sampling the
  resident memory (RSS) of every node process while it flies.
* :func:`stream_audit`: per topic of a bag, messages recorded and the stamps
  missing from the topic's periodic sequence (what was published but not
  recorded).
"""

from __future__ import annotations

import json
import os
import platform
import struct
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parents[1]


def machine_facts() -> dict:
    """CPU count, CPU model, memory, Python, kernel, load average (strings)."""
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    mem_gib = ''
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemTotal'):
                mem_gib = f'{int(line.split()[1]) / 2**20:.1f} GiB'
    except OSError:
        pass
    return {'cpus': str(os.cpu_count()),
            'cpus_usable': str(len(os.sched_getaffinity(0))),
            'cpu_model': model or platform.processor(), 'memory': mem_gib,
            'python': platform.python_version(), 'kernel': platform.release(),
            'load_average': ' '.join(f'{v:.2f}' for v in os.getloadavg())}


def write_json(path: Optional[Path], figures) -> None:
    """Write a benchmark's figures to ``path`` (its ``--json``), if one was given."""
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(figures, indent=1) + '\n')


def time_calls(obj, attr: str, sink: list) -> None:
    """Replace ``obj.attr`` by a wrapper that appends each call's wall time (s) to ``sink``."""
    inner = getattr(obj, attr)
    clock = time.perf_counter

    def wrapper(*args, **kwargs):
        t0 = clock()
        out = inner(*args, **kwargs)
        sink.append(clock() - t0)
        return out
    setattr(obj, attr, wrapper)


def stage_step_costs(controller_set: str, estimator: str = 'lyapunov',
                     scenario_name: str = 'constant_mass', duration_s: float = 10.0) -> dict:
    """Median us per ``step()`` of each stage of a set, and its number of calls.

    The flight is flown first on the offline engine; a fresh set of the
    stages is then stepped as the nodes step theirs on that flight's
    odometry (the estimator and the position controller every 5th tick, the
    attitude controller every tick, each on what the others computed), each
    ``step`` timed. Only the public stage API is used, so the same code
    measures any revision (``bench_versus.py``).
    """
    import statistics
    from quad_common.config import load_vehicle
    from quad_common.rotations import (euler_to_quaternion, quaternion_to_euler,
                                       rotate_world_to_body, unit_quaternion)
    from quad_sim.engine import OfflineRun      # a module before the engine was a package
    from quad_sim.scenario import load_scenario
    vehicle = load_vehicle()
    scenario = load_scenario(scenario_name, vehicle)

    def built() -> OfflineRun:
        return OfflineRun(scenario, controller_set, duration_s=duration_s, estimator=estimator,
                          vehicle=vehicle)

    flown = built().run()
    run = built()
    attitude, position, mass = run.stages.attitude, run.stages.position, run.stages.estimator
    schedule = run.schedule
    samples = {'attitude': [], 'position': [], 'estimator': []}
    time_calls(attitude, 'step', samples['attitude'])
    time_calls(position, 'step', samples['position'])
    if mass is not None:
        time_calls(mass, 'step', samples['estimator'])
    terms = mass_kg = attitude_sp = thrust_sp = None
    for k in range(len(flown.time_s) - 1):
        stamp_ns = k * schedule.tick_ns
        raw = tuple(flown.quaternion_xyzw[k])
        odometry = (tuple(flown.position_m[k]), unit_quaternion(raw, 'orientation'),
                    rotate_world_to_body(raw, flown.velocity_m_s[k]),
                    tuple(flown.body_rates_rad_s[k]))
        if mass is not None and k % schedule.estimator_every_ticks == 0:
            mass_kg = mass.step(stamp_ns, odometry, terms).mass_kg
            attitude.set_hover_thrust(mass_kg * vehicle.gravity_m_s2)
        if k % schedule.position_every_ticks == 0:
            command = position.step(stamp_ns, odometry, mass_kg).command
            rpy = command.attitude_setpoint_rpy_rad
            decoded = unit_quaternion(euler_to_quaternion(*rpy), 'quaternion')
            attitude_sp = (stamp_ns, quaternion_to_euler(*decoded))
            thrust_sp = (stamp_ns, float(command.thrust_n))
            z = command.altitude_terms
            if z is not None:
                terms = (stamp_ns, z.z8_m_s, z.bracket_z_m_s2, z.z7_m)
        wrench = attitude.step(stamp_ns, odometry, attitude_sp, thrust_sp).wrench
        if mass is not None:
            mass.add_wrench(stamp_ns, wrench, odometry)
    return {kind: {'median_us': statistics.median(v) * 1e6 if v else None, 'calls': len(v)}
            for kind, v in samples.items()}


def rss_mib(pid: int) -> Optional[float]:
    """Resident set size of a process, MiB (None if it is gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        return None
    return None


def cpu_s(pid: int) -> Optional[float]:
    """User + system CPU time of a process so far, s (None if it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks


@dataclass
class ScenarioRun:
    """Result of one ``run_scenario`` subprocess.

    ``rss_start_mib`` is each node's RSS at the first sample taken once the
    simulator is ticking (start-up done); ``rss_end_mib`` the last sample
    before the simulator exited; ``rss_max_mib`` the largest sample.
    ``cpu_cores`` is each process's CPU time (user + system) between those
    two samples divided by the wall time between them: the cores it kept
    busy while the run ticked (``run_scenario`` itself included).
    """

    out_dir: Path
    wall_s: float
    returncode: int
    summaries: dict
    rss_start_mib: dict = field(default_factory=dict)
    rss_end_mib: dict = field(default_factory=dict)
    rss_max_mib: dict = field(default_factory=dict)
    stdout: str = ''
    cpu_cores: dict = field(default_factory=dict)


#: ``run_scenario --compose``'s one process (its log: logs/node_container.log).
CONTAINER = 'node_container'
#: The log and the process the simulator runs in: its own, or ``--compose``'s container.
SIMULATOR_PROCESSES = ('quad_sim', CONTAINER)


def _ticking(out_dir: Path) -> bool:
    for name in SIMULATOR_PROCESSES:
        try:
            text = (out_dir / 'logs' / f'{name}.log').read_text(errors='replace')
        except OSError:
            continue
        # The simulator logs this once every peer is up, just before tick 0.
        return 'start barrier met' in text
    return False


def run_scenario(name: str, out_dir: Path, duration_s: float, controller: str = 'fo_ib',
                 mode: str = 'lockstep', env: Optional[dict] = None,
                 sample_period_s: float = 1.0, extra_args: tuple = ()) -> ScenarioRun:
    """Run ``run_scenario NAME`` (recorder on, no report) and sample node RSS."""
    exe = ROOT / 'install' / 'quad_sim' / 'lib' / 'quad_sim' / 'run_scenario'
    cmd = [str(exe), name, '--controller', controller, '--mode', mode,
           '--duration', str(duration_s), '--out', str(out_dir), '--no-report', *extra_args]
    full_env = dict(os.environ)
    full_env.update(env or {})
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=full_env)
    pids: dict = {}
    rss_start, rss_end, rss_max = {}, {}, {}
    cpu_start, cpu_end = {}, {}     # name -> (wall s, CPU s)
    pids_file = out_dir / 'pids.json'
    while proc.poll() is None:
        time.sleep(sample_period_s)
        if not pids and pids_file.exists():
            try:
                pids = json.loads(pids_file.read_text())
            except ValueError:
                pids = {}
        if not pids:
            continue
        sim_pid = next((pids[n] for n in SIMULATOR_PROCESSES if n in pids), -1)
        sim_alive = rss_mib(sim_pid) is not None
        if not sim_alive:
            continue
        sample = {n: rss_mib(p) for n, p in pids.items()}
        now = time.perf_counter()
        cpu = {n: cpu_s(p) for n, p in {**pids, 'run_scenario': proc.pid}.items()}
        cpu = {n: (now, v) for n, v in cpu.items() if v is not None}
        if not rss_start and _ticking(out_dir):
            rss_start = {n: v for n, v in sample.items() if v is not None}
            cpu_start = cpu
        if rss_start:
            rss_end = {n: v for n, v in sample.items() if v is not None}
            cpu_end = cpu
            for n, v in rss_end.items():
                rss_max[n] = max(v, rss_max.get(n, 0.0))
    stdout = proc.stdout.read() if proc.stdout else ''
    wall_s = time.perf_counter() - start
    summaries = {}
    for log in (out_dir / 'logs').glob('*.log'):
        for line in log.read_text(errors='replace').splitlines():
            if line.startswith('QUAD_SUMMARY '):
                summary = json.loads(line.split(' ', 1)[1])   # a container's: several
                summaries[summary.get('node', log.stem)] = summary
    cpu_cores = {n: (cpu_end[n][1] - cpu_start[n][1]) / (cpu_end[n][0] - cpu_start[n][0])
                 for n in cpu_start if n in cpu_end and cpu_end[n][0] > cpu_start[n][0]}
    return ScenarioRun(out_dir, wall_s, proc.returncode, summaries, rss_start, rss_end,
                       rss_max, stdout, cpu_cores)


def _stamp_ns(data: bytes) -> int:
    # CDR: 4-byte encapsulation header, then builtin_interfaces/Time (int32 sec,
    # uint32 nanosec): the first field of std_msgs/Header and of Clock.
    sec, nsec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nsec


def stream_audit(bag_dir: Path, periods_ns: dict) -> dict:
    """Per topic: recorded count, distinct stamps, and stamps missing from its sequence.

    ``periods_ns`` maps a topic to its publishing period; its expected
    stamps are every multiple of that period from the first to the last
    recorded stamp (a lost message leaves a hole; one lost at the very end
    is caught by comparing the last stamp with the simulator's last tick).
    """
    import sys
    for pkg in ('quad_common', 'quad_sim'):
        sys.path.insert(0, str(ROOT / 'src' / pkg))
    from quad_sim.bag.reader import open_bag
    bag = open_bag(bag_dir)
    stamps: dict = {}
    for message in bag.messages():
        stamps.setdefault(message.topic, []).append(_stamp_ns(message.data))
    out = {}
    for topic, values in sorted(stamps.items()):
        distinct = sorted(set(values))
        entry = {'recorded': len(values), 'distinct_stamps': len(distinct),
                 'first_s': distinct[0] * 1e-9, 'last_s': distinct[-1] * 1e-9}
        period = periods_ns.get(topic)
        if period:
            on_grid = [s for s in distinct if s % period == 0]
            expected = (distinct[-1] - distinct[0]) // period + 1
            entry['expected_on_grid'] = int(expected)
            entry['missing'] = int(expected - len(on_grid))
        out[topic] = entry
    return out
