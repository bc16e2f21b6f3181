"""Real-time scheduling of a node's process (realtime mode).

A 500 Hz loop on a shared machine misses its period when its process waits
for a core behind other processes: on the 2-core development machine the
six processes of a realtime run keep about 1.5 cores busy, and the attitude
loop's period error had a p99 of 2.5-2.7 ms under the normal scheduler
(docs/benchmarks.md). Under ``SCHED_FIFO`` a woken thread preempts every
normally scheduled one at once, as flight software beside hardware runs.

The parameter ``realtime.priority`` (0 = the normal scheduler, 1-99 =
``SCHED_FIFO`` at that priority) applies to *every* thread of the process:
the executor's thread and the middleware's receive and timer threads, which
deliver each message and timer event to it. Setting it needs root,
``CAP_SYS_NICE`` or an ``rtprio`` limit (``ulimit -r``); without one the node
logs why and runs on under the normal scheduler (a run does not fail for
it). Linux keeps 5 % of each second for normal tasks
(``/proc/sys/kernel/sched_rt_runtime_us``), so a runaway loop cannot lock
up the machine.

Pure apart from the system calls; no ROS here.
"""

from __future__ import annotations

import gc
import os
from typing import Optional

#: The ROS parameter every node declares (see :func:`describe`).
PARAMETER = 'realtime.priority'
MAX_PRIORITY = 99

DESCRIPTION = ('realtime mode: SCHED_FIFO priority of every thread of this process, 1-99 '
               '(0 = the normal scheduler); needs root, CAP_SYS_NICE or an rtprio limit, '
               'else a warning and the normal scheduler')


def thread_ids(pid: Optional[int] = None) -> list[int]:
    """The thread ids of process ``pid`` (default: this one), from /proc."""
    task_dir = f'/proc/{pid or os.getpid()}/task'
    return sorted(int(tid) for tid in os.listdir(task_dir))


def set_fifo_priority(priority: int, pid: Optional[int] = None) -> Optional[str]:
    """Put every thread of ``pid`` (default: this process) under SCHED_FIFO.

    Returns None on success, else why it could not be done (the threads
    then keep their scheduler). ``priority`` 0 does nothing.
    """
    if not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f'{PARAMETER} is {priority}; must be in [0, {MAX_PRIORITY}]')
    if priority == 0:
        return None
    if not hasattr(os, 'sched_setscheduler'):
        return 'this platform has no sched_setscheduler'
    param = os.sched_param(priority)
    try:
        for tid in thread_ids(pid):
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:
                continue    # a thread that ended meanwhile
    except PermissionError:
        return (f'SCHED_FIFO priority {priority} is not permitted for this user '
                f'(needs root, CAP_SYS_NICE or `ulimit -r` >= {priority})')
    except OSError as exc:
        return f'SCHED_FIFO priority {priority} failed: {exc.strerror}'
    return None


def fifo_priority_of(tid: int) -> int:
    """SCHED_FIFO priority of thread ``tid``, 0 when it is not under SCHED_FIFO."""
    if os.sched_getscheduler(tid) != os.SCHED_FIFO:
        return 0
    return os.sched_getparam(tid).sched_priority


def freeze_startup_objects() -> None:
    """Move every object alive now out of the cyclic garbage collector's reach.

    The nodes allocate their messages and controller state at start-up; in
    flight they make short-lived objects only. Frozen, the start-up objects
    are no longer traversed by the full collections that Python runs every
    few hundred thousand allocations, which otherwise take milliseconds and
    land in a control period (``gc.freeze``, Python >= 3.7).
    """
    gc.collect()
    gc.freeze()
