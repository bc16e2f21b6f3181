"""Hypothesis strategies and the parser property, shared by the packages' tests.

Every message parser of the workspace has the same property: any message
either parses to values inside the documented ranges or is refused with
:class:`~quad_common.conversions.InvalidMessage` (or a subclass of
``ValueError`` the caller names) whose text gives the reason; nothing else
is raised. :func:`refused_or` checks one example of it; the strategies draw
the numbers and frames that break parsers. Test-only (imports hypothesis).
"""

from __future__ import annotations

import math
from typing import Callable, Iterable

from hypothesis import HealthCheck, settings, strategies as st

from quad_common.conversions import InvalidMessage

#: Examples per property; derandomized, so CI draws the same ones every run, and
#: no example database (nothing written beside the sources).
EXAMPLES = 300
SETTINGS = settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
SPECIAL = (0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e300, -1e300,
           math.nan, math.inf, -math.inf)


def numbers(edges: Iterable[float] = (), plausible: float = 10.0):
    """Any float a message can carry, weighted towards the interesting ones.

    NaN, infinities, huge, subnormal and signed zeros; values within
    ``plausible``; and each of ``edges`` (the limits a field is compared
    with) exactly, just above and just below, with either sign.
    """
    around = [s * e * f for e in edges for s in (1, -1) for f in (1.0, 1.0 + 1e-9, 1.0 - 1e-9)]
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
                     st.floats(-plausible, plausible),
                     st.sampled_from(list(SPECIAL) + around))


#: Frame ids: the contract's two, empty (taken as the contract's), wrong, any text.
frames = st.one_of(st.sampled_from(['world', 'base_link', '', 'map', 'World', ' world']),
                   st.text(max_size=8))


def refused_or(check: Callable, parse: Callable, *args, names_field: bool = True,
               refusals: tuple = (InvalidMessage,)):
    """Run ``parse(*args)``: a refusal must give its reason, an acceptance pass ``check``.

    A refusal's reason names the field (``<field> is ...`` or ``<field> has
    ...``); with ``names_field=False`` (undecodable bytes) any text will do.
    Returns the parsed value, or None when refused.
    """
    try:
        value = parse(*args)
    except refusals as exc:
        text = str(exc)
        assert text and (not names_field or ' is ' in text or ' has ' in text), text
        return None
    check(value)
    return value


def finite_within(values: Iterable[float], limit: float) -> None:
    """Assert every value is finite and at most ``limit`` in magnitude."""
    values = tuple(values)
    assert all(math.isfinite(v) and abs(v) <= limit for v in values), (values, limit)


def norm(values: Iterable[float]) -> float:
    """Euclidean norm."""
    return math.sqrt(sum(v * v for v in values))
