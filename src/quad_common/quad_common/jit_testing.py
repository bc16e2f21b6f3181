"""Run one function compiled and as plain Python, for the tests that compare the two.

The per-tick math lives once, in ``numba.njit`` kernels. ``NUMBA_DISABLE_JIT=1``
runs the same source as ordinary Python (for a debugger or a print); numba
reads that variable once, at import, so each way needs its own interpreter.
:func:`call_both_ways` starts two, calls ``module:function`` in each and
returns both results, which the function returns as JSON-able values
(lists of floats, say: ``json`` keeps a float's every bit).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

#: The child's program: call the target, print its result as the last line.
_CHILD = """
import importlib, json, sys
module, _, name = sys.argv[1].partition(':')
result = getattr(importlib.import_module(module), name)(*json.loads(sys.argv[2]))
print(json.dumps(result))
"""


def call(target: str, *args: Any, jit: bool = True, timeout_s: float = 600.0) -> Any:
    """``module:function(*args)`` in a fresh interpreter, compiled or not; its result.

    Raises
    ------
    RuntimeError
        The child failed; the message holds its stderr.
    """
    env = dict(os.environ)
    # The child imports what this interpreter can (pytest puts test/ on sys.path).
    env['PYTHONPATH'] = os.pathsep.join(path for path in sys.path if path)
    env.pop('NUMBA_DISABLE_JIT', None)
    if not jit:
        env['NUMBA_DISABLE_JIT'] = '1'
    done = subprocess.run([sys.executable, '-c', _CHILD, target, json.dumps(list(args))],
                          env=env, capture_output=True, text=True, timeout=timeout_s)
    if done.returncode != 0:
        raise RuntimeError(f'{target} with NUMBA_DISABLE_JIT={"0" if jit else "1"} exited '
                           f'{done.returncode}:\n{done.stderr[-4000:]}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def call_both_ways(target: str, *args: Any) -> tuple[Any, Any]:
    """(compiled result, plain-Python result) of ``module:function(*args)``."""
    return call(target, *args, jit=True), call(target, *args, jit=False)


def largest_difference(a: Any, b: Any) -> float:
    """max |a - b| over two equally nested lists of numbers (0.0 when equal)."""
    if isinstance(a, (list, tuple)):
        if not isinstance(b, (list, tuple)) or len(a) != len(b):
            raise ValueError('the two results differ in shape')
        return max((largest_difference(x, y) for x, y in zip(a, b)), default=0.0)
    return abs(float(a) - float(b))
