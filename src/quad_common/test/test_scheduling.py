"""quad_common.scheduling: SCHED_FIFO for every thread of a process."""

import json
import subprocess
import sys
import textwrap

import pytest

from quad_common import scheduling

# Run in a child process: this test process must not itself become real-time.
_CHILD = textwrap.dedent('''
    import json, os, sys, threading
    from quad_common import scheduling
    ready, done = threading.Event(), threading.Event()
    def worker():
        ready.set()
        done.wait()
    thread = threading.Thread(target=worker)
    thread.start()
    ready.wait()
    problem = scheduling.set_fifo_priority(int(sys.argv[1]))
    later = threading.Thread(target=done.wait)   # started after: inherits the scheduler
    later.start()
    priorities = [scheduling.fifo_priority_of(t) for t in scheduling.thread_ids()]
    done.set()
    print(json.dumps({'problem': problem, 'priorities': priorities}))
''')


def _child(priority):
    out = subprocess.run([sys.executable, '-c', _CHILD, str(priority)], check=True,
                         capture_output=True, text=True, timeout=30)
    return json.loads(out.stdout)


def test_every_thread_of_the_process_gets_the_priority_or_a_reason_why_not():
    result = _child(7)
    assert len(result['priorities']) >= 3      # main, the worker, the one started after
    if result['problem'] is None:
        assert result['priorities'] == [7] * len(result['priorities'])
    else:
        # An unprivileged user: nothing changed, and the message says what is needed.
        assert 'CAP_SYS_NICE' in result['problem'] and 'ulimit -r' in result['problem']
        assert set(result['priorities']) == {0}


def test_priority_zero_leaves_the_normal_scheduler():
    result = _child(0)
    assert result['problem'] is None
    assert set(result['priorities']) == {0}


@pytest.mark.parametrize('priority', [-1, 100])
def test_a_priority_out_of_range_is_refused(priority):
    with pytest.raises(ValueError, match=r'realtime.priority is .*must be in \[0, 99\]'):
        scheduling.set_fifo_priority(priority)
