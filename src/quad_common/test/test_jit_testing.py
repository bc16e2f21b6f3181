"""quad_common.jit_testing: the two interpreters really differ in NUMBA_DISABLE_JIT."""

import pytest

from quad_common import jit_testing


def jit_state() -> list:
    """Whether numba compiles in this interpreter, and a value computed by a kernel."""
    import numba
    from numba.core import config

    @numba.njit
    def twice(x):
        return 2.0 * x

    return [bool(config.DISABLE_JIT), twice(0.1), type(twice).__name__]


def fail() -> None:
    raise ArithmeticError('on purpose')


def test_each_way_runs_in_its_own_interpreter_with_its_own_setting():
    compiled, plain = jit_testing.call_both_ways('test_jit_testing:jit_state')
    assert compiled[0] is False and plain[0] is True
    assert compiled[1] == plain[1] == 0.2
    assert jit_testing.largest_difference(compiled[1:2], plain[1:2]) == 0.0


def test_a_failing_child_says_why():
    with pytest.raises(RuntimeError, match='ArithmeticError: on purpose'):
        jit_testing.call('test_jit_testing:fail')


def test_largest_difference_of_nested_lists():
    assert jit_testing.largest_difference([[1.0, 2.0], [3.0]], [[1.0, 2.5], [2.0]]) == 1.0
    with pytest.raises(ValueError, match='shape'):
        jit_testing.largest_difference([1.0], [1.0, 2.0])
