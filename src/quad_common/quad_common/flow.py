"""The exact release of a piecewise-linear payload flow, compiled: one implementation.

A flow profile commands a release rate ``r(t)`` in kg/s, linear between its
points and held at the last point's rate afterwards (the ``/quad/payload/flow``
message, docs/topics.md). The mass it releases, ``C(t)``, is the exact
integral of ``r``: a piecewise quadratic, evaluated in closed form from a
segment table, never an Euler sum. Two packages need it:

* the plant (``quad_sim.plant.kernel``), whose mass at every RK4 stage is
  the payload less ``C``;
* the mass estimator (``mass_estimator.stage``), whose known rate ``a`` of
  the paper's Eq. (33) is the mass the commanded flow releases over each
  estimator period, when it is told to take it.

So the table and the integral live here, beside both. Validation of the
points (finite, times >= 0 and increasing, rates >= 0) is the callers'
(``quad_sim.plant.payload.FlowProfile``, ``quad_common.conversions.
payload_flow_from_msg``); :func:`flow_table` assumes it has been done.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, njit

__all__ = ['FLOW', 'FLOW_CAPACITY', 'cumulative_kg', 'flow_table', 'table_cumulative_kg',
           'table_time_of_cumulative_s', 'time_of_cumulative_s']

#: Most points of a flow profile.
FLOW_CAPACITY = 64

#: A flow profile: exact cumulative release of a piecewise-linear rate.
FLOW = np.dtype([
    ('points', 'i8'),                          # 0: no flow
    ('start_s', 'f8'),                         # absolute time the point times count from
    ('times_s', 'f8', (FLOW_CAPACITY,)),       # from start_s, strictly increasing
    ('rates_kg_s', 'f8', (FLOW_CAPACITY,)),
    ('slopes_kg_s2', 'f8', (FLOW_CAPACITY,)),  # rate slope after each point (last: 0)
    ('cumulative_kg', 'f8', (FLOW_CAPACITY,)),  # released from the start to each point
])


def flow_table(start_time_s: float, points) -> np.ndarray:
    """The segment table of a validated profile: a read-only length-1 array of :data:`FLOW`.

    Parameters
    ----------
    start_time_s : float, s
        Absolute time the point times count from.
    points : sequence of (time_from_start_s, rate_kg_s)
        1 to :data:`FLOW_CAPACITY` points, already validated.

    Raises
    ------
    ValueError
        More points than :data:`FLOW_CAPACITY`, or none.
    """
    pts = [(float(t), float(r)) for t, r in points]
    n = len(pts)
    if not 1 <= n <= FLOW_CAPACITY:
        got = 'none' if n == 0 else f'{n}, more than that'
        raise ValueError(f'a flow profile has 1 to {FLOW_CAPACITY} points; got {got}')
    taus = [p[0] for p in pts]
    rates = [p[1] for p in pts]
    cum = [0.0]
    for i in range(n - 1):          # trapezoids: the exact integral of a linear rate
        cum.append(cum[-1] + 0.5 * (rates[i] + rates[i + 1]) * (taus[i + 1] - taus[i]))
    slopes = [(rates[i + 1] - rates[i]) / (taus[i + 1] - taus[i]) for i in range(n - 1)] + [0.0]
    table = np.zeros(1, FLOW)
    table['points'] = n
    table['start_s'] = start_time_s
    table['times_s'][0, :n] = taus
    table['rates_kg_s'][0, :n] = rates
    table['slopes_kg_s2'][0, :n] = slopes
    table['cumulative_kg'][0, :n] = cum
    table.flags.writeable = False
    # Uncompiled (NUMBA_DISABLE_JIT=1), a row's fields are attributes only of a recarray.
    return table.view(np.recarray) if config.DISABLE_JIT else table


@njit(cache=True)
def cumulative_kg(f, time_s):
    """Mass the profile ``f`` (a :data:`FLOW` record) released from its beginning
    up to absolute ``time_s``, kg (exact)."""
    tau = time_s - f.start_s
    times = f.times_s
    if f.points == 0 or tau <= times[0]:
        return 0.0
    k = 0                       # the segment holding tau: times increase strictly
    while k + 1 < f.points and times[k + 1] <= tau:
        k += 1
    x = tau - times[k]
    return f.cumulative_kg[k] + x * (f.rates_kg_s[k] + 0.5 * f.slopes_kg_s2[k] * x)


@njit(cache=True)
def time_of_cumulative_s(f, mass_kg):
    """Earliest absolute time the profile ``f`` has released ``mass_kg``, s (inf: never).

    Closed form: the root of a quadratic in the segment where it is reached.
    """
    n = f.points
    if mass_kg <= 0:
        return f.start_s + f.times_s[0]
    k = 0                        # first point whose cumulative release reaches the mass
    while k < n and f.cumulative_kg[k] < mass_kg:
        k += 1
    seg = k - 1
    if k >= n:
        seg = n - 1
        if f.rates_kg_s[seg] <= 0:
            return math.inf
        return f.start_s + f.times_s[seg] + (mass_kg - f.cumulative_kg[seg]) / f.rates_kg_s[seg]
    rem = mass_kg - f.cumulative_kg[seg]
    r, sl = f.rates_kg_s[seg], f.slopes_kg_s2[seg]
    # 0.5 s x^2 + r x = rem in the stable form (no cancellation).
    disc = max(r * r + 2.0 * sl * rem, 0.0)
    x = 2.0 * rem / (r + math.sqrt(disc))
    x = min(x, f.times_s[seg + 1] - f.times_s[seg])
    return f.start_s + f.times_s[seg] + x


@njit(cache=True)
def table_cumulative_kg(flows, j, time_s):
    """:func:`cumulative_kg` of ``flows[j]`` (an array of :data:`FLOW`), kg."""
    return cumulative_kg(flows[j], time_s)


@njit(cache=True)
def table_time_of_cumulative_s(flows, j, mass_kg):
    """:func:`time_of_cumulative_s` of ``flows[j]``, s."""
    return time_of_cumulative_s(flows[j], mass_kg)
