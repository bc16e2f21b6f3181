"""A pre-imported parent that forks a run's node processes: start-up without the imports.

A node process started afresh runs the interpreter twice (the ROS wheels'
start-up hook re-executes it with the library path set), imports numpy,
rclpy and its messages, numba and its package, and loads its compiled
kernels, before its rclpy context exists: 0.9-1.0 CPU-s per controller,
estimator or simulator process, 0.4-0.5 for the player and the recorder
(measured on the 2-core build machine), most of a multi-process run's
start-up (docs/benchmarks.md).

``run_scenario`` starts this server once instead (``python -m
quad_sim.forkserver``, :class:`ForkServer`). It imports every node module
and loads every kernel a run flies (:func:`preload`), then forks one child
per node on request. A child is a node process like any other: its own pid,
log file, working directory, environment (its run's ROS domain), command
line and exit code; its own rclpy context and participant, created after the
fork. Only the imports are inherited.

Forking is safe because the server never initialises rclpy: there are no
middleware threads, sockets or shared-memory segments a child could inherit
half-used (the other threads, OpenBLAS's, are re-created at fork).

The protocol is JSON lines.

- The client writes requests on the server's stdin: ``{"id", "entry",
  "argv", "env", "cwd", "log"}`` (``entry``: a console script's name).
- The server answers on its stdout: ``{"ready": preload_s}`` once, then
  ``{"id", "pid"}`` or ``{"id", "error"}`` per request, and ``{"exit": pid,
  "code": code}`` when a child ends (``-N`` for signal N, as ``subprocess``).
- It ends when its stdin closes, once its children have.

Signals: the server ignores SIGINT (a terminal's Ctrl-C reaches the nodes,
which stop, and their parent stays to reap them); it dies with its parent,
as its children die with it (PR_SET_PDEATHSIG, SIGTERM).
``QUAD_FORKSERVER=0`` starts every node afresh instead (the benchmarks'
baseline).
"""

from __future__ import annotations

import functools
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

#: ``QUAD_FORKSERVER=0``: no server; every node process starts afresh.
ENABLE_ENV = 'QUAD_FORKSERVER'
#: Wall time to wait for the server's preload before starting nodes afresh, s.
READY_TIMEOUT_S = 60.0


class ForkServerError(RuntimeError):
    """The server could not start a process (or is gone); the text says why."""


# -- the client ------------------------------------------------------------------------
def _ended(pid: int) -> bool:
    """Whether an orphaned child (its parent, the server, is dead) has ended.

    A zombie has: it waits for the init process to reap it, which this
    machine's does seconds later (2.4 s for an orphan measured here).
    """
    try:
        with open(f'/proc/{pid}/stat') as stat:
            # The state follows the command name, which is in parentheses.
            return stat.read().rsplit(')', 1)[1].split()[0] == 'Z'
    except FileNotFoundError:
        return True
    except (OSError, IndexError):
        return False


class ForkedProcess:
    """A child of the fork server, with the part of ``subprocess.Popen`` a run uses."""

    def __init__(self, server: 'ForkServer', pid: int, args: list[str]):
        self._server = server
        self.pid = pid
        self.args = args
        self.returncode: Optional[int] = None

    def poll(self) -> Optional[int]:
        """The exit code, or None while it runs."""
        if self.returncode is None:
            self._server.collect(0.0)
            self.returncode = self._server.exit_code(self.pid)
        return self.returncode

    def wait(self, timeout: Optional[float] = None) -> int:
        """Block until it exits; ``subprocess.TimeoutExpired`` after ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = 0.1 if deadline is None else deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            self._server.collect(min(left, 0.1))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        """Signal it, unless it has exited (then its pid may be someone else's)."""
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """The client side: starts the server, asks it for processes, hears their exits.

    ``env``: the server's environment (that of the nodes, but their ROS
    domain, which each request sets: environment variables read at import,
    such as numba's, must be the nodes').
    """

    def __init__(self, env: Optional[dict] = None):
        from quad_common.isolation import stop_with_parent
        self._process = subprocess.Popen(
            [sys.executable, '-m', 'quad_sim.forkserver'], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=None, env=env,
            preexec_fn=functools.partial(stop_with_parent, os.getpid()))
        self._buffer = b''
        self._replies: dict[int, dict] = {}
        self._exits: dict[int, int] = {}
        self._children: set[int] = set()       # every pid forked, exited or not
        self._next_id = 0
        self._gone = False
        #: Wall time the server took to import and load the kernels, s (None before).
        self.preload_s: Optional[float] = None

    # -- the pipe --
    def collect(self, timeout_s: float) -> None:
        """Read what the server said within ``timeout_s``."""
        if self._gone:
            return
        out = self._process.stdout.fileno()
        readable, _, _ = select.select([out], [], [], max(0.0, timeout_s))
        if not readable:
            return
        chunk = os.read(out, 65536)
        if not chunk:
            self._server_gone()
            return
        self._buffer += chunk
        *lines, self._buffer = self._buffer.split(b'\n')
        for line in lines:
            message = json.loads(line)
            if 'exit' in message:
                self._exits[message['exit']] = message['code']
            elif 'ready' in message:
                self.preload_s = message['ready']
            else:
                self._replies[message['id']] = message

    def _server_gone(self) -> None:
        # Its children were sent SIGTERM (they die with it): report them so once gone.
        self._gone = True
        for pid in self._children - self._exits.keys():
            if _ended(pid):
                self._exits[pid] = -signal.SIGTERM

    def exit_code(self, pid: int) -> Optional[int]:
        if pid not in self._exits and self._gone:
            self._server_gone()
        return self._exits.get(pid)

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> float:
        """Block until the preload is done; its wall time, s. ForkServerError if not."""
        deadline = time.monotonic() + timeout_s
        while self.preload_s is None:
            if self._gone or time.monotonic() > deadline:
                raise ForkServerError('the fork server did not come up (exit code '
                                      f'{self._process.poll()}) in {timeout_s:g} s')
            self.collect(0.1)
        return self.preload_s

    # -- processes --
    def start(self, argv: list[str], env: dict, log_path: Path,
              cwd: Optional[str] = None) -> ForkedProcess:
        """Fork console script ``argv[0]`` (a path or a name) with ``argv``.

        Its stdout and stderr go to ``log_path`` (truncated), its stdin is
        /dev/null. ForkServerError if the server is gone or refused.
        """
        self.wait_ready()
        self._next_id += 1
        request = {'id': self._next_id, 'entry': Path(argv[0]).name,
                   'argv': [str(a) for a in argv], 'env': env,
                   'cwd': cwd or os.getcwd(), 'log': str(log_path)}
        try:
            self._process.stdin.write(json.dumps(request).encode() + b'\n')
            self._process.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise ForkServerError(f'the fork server is gone: {exc}') from exc
        deadline = time.monotonic() + 10.0
        while self._next_id not in self._replies:
            if self._gone or time.monotonic() > deadline:
                raise ForkServerError(f'the fork server did not answer for {argv[0]}')
            self.collect(0.1)
        reply = self._replies.pop(self._next_id)
        if 'error' in reply:
            raise ForkServerError(reply['error'])
        self._children.add(reply['pid'])
        return ForkedProcess(self, reply['pid'], request['argv'])

    @property
    def forked(self) -> int:
        """How many processes it forked."""
        return len(self._children)

    def kill(self) -> None:
        """End the server at once (it has no children)."""
        if self._process.poll() is None:
            self._process.kill()
            self._process.wait()
        self._process.stdin.close()
        self._process.stdout.close()

    def close(self, timeout_s: float = 10.0) -> None:
        """End the server (after its children: stop them first)."""
        if self._process.poll() is None:
            try:
                self._process.stdin.close()
            except OSError:
                pass
            try:
                self._process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._process.stdout.close()


class NodeLauncher:
    """How ``run_scenario`` starts node processes: forked by one :class:`ForkServer`.

    Afresh instead with ``QUAD_FORKSERVER=0``, or once the server failed
    (said once on ``stream``): a run does not fail for it. A context manager;
    at its end the server goes (stop its children first).
    """

    def __init__(self, stream=sys.stderr):
        self._stream = stream
        self._server: Optional[ForkServer] = None
        self._failed = False
        if os.environ.get(ENABLE_ENV, '1') != '0':
            try:
                self._server = ForkServer({**os.environ, 'PYTHONUNBUFFERED': '1'})
            except OSError as exc:
                self._fall_back(f'cannot start it: {exc}')

    @property
    def forking(self) -> bool:
        """True while new processes are forked (not started afresh)."""
        return self._server is not None and not self._failed

    def spawn(self, command: list[str], env: dict, log_path: Path):
        """Start ``command`` (``quad_common.isolation.start_node``'s ``spawn``)."""
        from quad_common.isolation import spawn_fresh
        if self.forking:
            try:
                return self._server.start(command, env, log_path)
            except ForkServerError as exc:
                self._fall_back(str(exc))
        return spawn_fresh(command, env, log_path)

    def _fall_back(self, why: str) -> None:
        # The children already forked stay the server's: it is closed at the end only.
        self._failed = True
        self._stream.write(f'  note: {why}; node processes are started afresh\n')
        self._stream.flush()

    def close(self) -> None:
        if self._server is None:
            return
        if self._server.forked == 0:
            self._server.kill()        # nothing forked (a usage error): do not wait for it
        else:
            self._server.close()
        self._server = None

    def __enter__(self) -> 'NodeLauncher':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- the server ------------------------------------------------------------------------
def preload() -> None:
    """Import every node module of a run and load every kernel it flies
    (building :func:`quad_sim.warm.flown_runs`: each stage loads its kernels
    when it is built, as a node's does)."""
    import importlib

    from quad_common.config import load_schedule, load_vehicle
    from quad_sim.nodes import container
    from quad_sim.warm import flown_runs
    for module, _ in container.NODE_CLASSES.values():
        importlib.import_module(module)
    flown_runs(1, load_vehicle(), load_schedule())


def _console_scripts() -> dict[str, str]:
    """Console script name -> ``module:function``."""
    from importlib.metadata import entry_points
    return {ep.name: ep.value for ep in entry_points(group='console_scripts')}


def _entry_function(value: str):
    import importlib
    module, _, attribute = value.partition(':')
    target = importlib.import_module(module)
    for part in attribute.split('.'):
        target = getattr(target, part)
    return target


def _exit_code(code) -> int:
    """What ``sys.exit(code)`` makes of ``code``."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def _child(request: dict, entry: str, keep_closed: list[int], server_pid: int) -> None:
    """In the forked child: become the requested node process; never returns."""
    code = 1
    try:
        from quad_common.isolation import stop_with_parent
        stop_with_parent(server_pid)     # first: the server may be killed at any moment
        for fd in keep_closed:
            os.close(fd)
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        log = os.open(request['log'], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        os.chdir(request['cwd'])
        os.environ.clear()
        os.environ.update(request['env'])
        sys.argv = list(request['argv'])
        code = _exit_code(_entry_function(entry)())
    except SystemExit as exc:
        code = _exit_code(exc.code)
    except BaseException:           # what an interpreter prints for an uncaught exception
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        try:
            import atexit
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def serve() -> int:
    """The server's loop (``python -m quad_sim.forkserver``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    requests = sys.stdin.fileno()
    # Answers on their own descriptor: nothing else printed may land in them.
    answers = os.fdopen(os.dup(sys.stdout.fileno()), 'wb', buffering=0)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, sys.stdout.fileno())
    os.close(null)

    def answer(message: dict) -> None:
        answers.write(json.dumps(message).encode() + b'\n')

    started = time.monotonic()
    preload()
    scripts = _console_scripts()
    # The preload's objects, frozen before the forks: no child's collector scans them
    # (nor, scanning, copies their pages); a realtime node freezes its own as well.
    from quad_common.scheduling import freeze_startup_objects
    freeze_startup_objects()
    wake_read, wake_write = os.pipe()
    os.set_blocking(wake_read, False)
    os.set_blocking(wake_write, False)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    signal.set_wakeup_fd(wake_write)
    answer({'ready': round(time.monotonic() - started, 3)})
    children: set[int] = set()
    buffer = b''
    listening = True
    while listening or children:
        watched = [wake_read, requests] if listening else [wake_read]
        readable, _, _ = select.select(watched, [], [])
        if wake_read in readable:
            try:
                os.read(wake_read, 512)
            except BlockingIOError:
                pass
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            children.discard(pid)
            answer({'exit': pid, 'code': os.waitstatus_to_exitcode(status)})
        if requests in readable:
            chunk = os.read(requests, 65536)
            if not chunk:
                listening = False
                continue
            buffer += chunk
            *lines, buffer = buffer.split(b'\n')
            for line in lines:
                request = json.loads(line)
                entry = scripts.get(request['entry'])
                if entry is None:
                    answer({'id': request['id'],
                            'error': f'no console script {request["entry"]!r}'})
                    continue
                sys.stderr.flush()
                server_pid = os.getpid()
                pid = os.fork()
                if pid == 0:
                    _child(request, entry, [wake_read, wake_write, answers.fileno()],
                           server_pid)
                children.add(pid)
                answer({'id': request['id'], 'pid': pid})
    return 0


if __name__ == '__main__':
    sys.exit(serve())
