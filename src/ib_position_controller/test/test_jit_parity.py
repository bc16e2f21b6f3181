"""The compiled tick and the same source as plain Python (NUMBA_DISABLE_JIT=1) fly alike.

``jit_flight.fly`` is flown in two fresh interpreters. The two differ only
where numba's ``math.hypot`` (the C library's) and CPython's round the last
bit differently; measured: 1.4e-17 (ib) and 9.7e-17 (pid) over 400 ticks.
"""

import pytest

from quad_common.jit_testing import call_both_ways, largest_difference


@pytest.mark.parametrize('controller', ['ib', 'pid'])
def test_compiled_and_plain_python_fly_the_same_flight(controller):
    compiled, plain = call_both_ways('jit_flight:fly', controller)
    assert len(compiled) == len(plain) == 400
    difference = largest_difference(compiled, plain)
    print(f'\n{controller}: largest difference compiled vs plain Python {difference:.3g}')
    assert difference < 1e-12
    # The flight went somewhere: it took off and followed the setpoints.
    assert max(row[3] for row in compiled) > 200.0
    assert compiled[-1][-3:] == [0.2, 0.3, 1.0]
