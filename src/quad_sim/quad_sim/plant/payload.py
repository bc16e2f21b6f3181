"""Variable mass: airdrop and continuous flow (spraying) of the payload.

Pure module (no ROS). Total mass ``m(t) = airframe + payload(t)``; the
payload never goes below 0, so the mass never goes below the airframe mass
(9 kg for the paper's vehicle).

* Airdrop: ``m`` kg leave at once (:meth:`quad_sim.plant.model.Plant.drop_payload`).
* Flow: a release rate ``r(t)`` in kg/s, piecewise linear in time
  (:class:`FlowProfile`). The payload is the *exact* integral of ``r`` (a
  piecewise quadratic), evaluated in closed form at any time, never an Euler
  sum, and it stops at 0 ("tank empty"), whose time is found in closed form
  too.

This module validates profiles and builds their segment tables; the plant's
mass at every RK4 stage is computed from those tables by
:mod:`quad_sim.plant.kernel` (payload event ``(t_ref, P_ref)``:
``payload(t) = max(0, P_ref - (C(t) - C(t_ref)))``, ``C`` the exact
cumulative release, so nothing is summed step by step and nothing drifts; a
profile whose start lies before the time it is set only releases from then on).

Modelling choices:

* The released mass leaves with the vehicle's velocity, so it carries no
  momentum relative to the vehicle and exerts no reaction force:
  ``m v_dot = F`` holds with the current ``m`` (the dynamics use the mass at
  each RK4 stage time).
* Inertia stays constant (Table 1's values) when the payload changes. The
  payload is modelled as a point mass at the centre of mass, which adds no
  moment of inertia about it, so this is the consistent choice; the drop
  message's ``com`` and inertia fields are not used by this model.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from quad_common import flow

from quad_sim.plant import kernel as pk


class PayloadError(ValueError):
    """Base class of the payload model's input errors."""


class DropError(PayloadError):
    """An airdrop mass is negative, not finite, or more than what is left."""


class FlowProfileError(PayloadError):
    """A flow profile has a bad time or a negative / non-finite rate."""


class PayloadMassError(PayloadError):
    """A payload or airframe mass is invalid."""


def finite_number(value, what: str, error: type[PayloadError]) -> float:
    """``value`` as a finite float; ``error`` naming ``what`` otherwise."""
    if isinstance(value, bool):
        raise error(f'{what} must be a number, got {value!r}')
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f'{what} must be a number, got {value!r}') from exc
    if not math.isfinite(v):
        raise error(f'{what} must be finite, got {v!r}')
    return v


@dataclass(frozen=True)
class FlowProfile:
    """Piecewise-linear payload release rate.

    The rate is zero before ``start_time_s + points[0][0]``, linear between
    consecutive points and held at the last point's rate afterwards. A single
    point ``(0, r)`` therefore means "release r kg/s from ``start_time_s`` on"
    (the one-point ``/quad/payload/flow`` message).

    Parameters
    ----------
    start_time_s : float, s
        Absolute simulation time the point times count from (the message's
        ``header.stamp``).
    points : sequence of (time_from_start_s, rate_kg_s)
        At least one point; times >= 0 and strictly increasing, rates >= 0,
        all finite. Stored as a tuple of float pairs.
    """

    start_time_s: float
    points: tuple[tuple[float, float], ...]

    def __post_init__(self):
        object.__setattr__(self, 'start_time_s',
                           finite_number(self.start_time_s, 'flow start_time_s',
                                          FlowProfileError))
        try:
            raw = list(self.points)
        except TypeError as exc:
            raise FlowProfileError(
                f'flow points must be a sequence of (time_s, rate_kg_s), got {self.points!r}'
            ) from exc
        pts = []
        for i, pt in enumerate(raw):
            if not isinstance(pt, (tuple, list)) or len(pt) != 2:
                raise FlowProfileError(
                    f'flow point {i} must be (time_from_start_s, rate_kg_s), got {pt!r}')
            pts.append((finite_number(pt[0], f'flow point {i} time_from_start_s',
                                       FlowProfileError),
                        finite_number(pt[1], f'flow point {i} rate_kg_s',
                                       FlowProfileError)))
        object.__setattr__(self, 'points', tuple(pts))
        self.validate()
        try:
            table = flow.flow_table(self.start_time_s, pts)   # which bounds the point count
        except ValueError as exc:
            raise FlowProfileError(str(exc)) from exc
        object.__setattr__(self, '_taus', tuple(p[0] for p in pts))
        object.__setattr__(self, '_rates', tuple(p[1] for p in pts))
        object.__setattr__(self, '_slopes', tuple(table['slopes_kg_s2'][0, :len(pts)].tolist()))
        object.__setattr__(self, '_table', table)

    @property
    def table(self) -> np.ndarray:
        """The profile's segment tables: a read-only length-1 ``quad_common.flow.FLOW`` array."""
        return self._table

    def validate(self) -> 'FlowProfile':
        """Raise :class:`FlowProfileError` naming the first bad value."""
        if not self.points:
            raise FlowProfileError('flow profile needs at least one (time, rate) point')
        prev = None
        for i, (tau, rate) in enumerate(self.points):
            if tau < 0:
                raise FlowProfileError(
                    f'flow point {i} time_from_start_s must be >= 0, got {tau!r}')
            if prev is not None and tau <= prev:
                raise FlowProfileError(
                    f'flow point times must increase strictly: point {i} at {tau!r} s '
                    f'after {prev!r} s')
            if rate < 0:
                raise FlowProfileError(f'flow point {i} rate_kg_s must be >= 0, got {rate!r}')
            prev = tau
        return self

    @classmethod
    def constant(cls, start_time_s: float, rate_kg_s: float) -> 'FlowProfile':
        """Constant rate from ``start_time_s`` on."""
        return cls(start_time_s, ((0.0, rate_kg_s),))

    def active_span(self) -> Optional[tuple[float, float]]:
        """(start, end) absolute times of mass release, s; end inf if the rate is held > 0.

        None if the profile never releases anything (what the metrics'
        spraying windows are).
        """
        rates, taus = self._rates, self._taus
        start = None
        for i, rate in enumerate(rates):
            following = rates[i + 1] if i + 1 < len(rates) else rate  # held after the last
            if rate > 0.0 or following > 0.0:
                start = taus[i]
                break
        if start is None:
            return None
        if rates[-1] > 0.0:
            return self.start_time_s + start, math.inf
        last_positive = max(i for i, r in enumerate(rates) if r > 0.0)
        return self.start_time_s + start, self.start_time_s + taus[last_positive + 1]

    def _locate(self, tau: float) -> int:
        """Index of the segment holding ``tau`` (>= taus[0])."""
        return bisect.bisect_right(self._taus, tau) - 1

    def rate_kg_s(self, time_s: float) -> float:
        """Release rate at absolute time ``time_s``, kg/s."""
        tau = time_s - self.start_time_s
        if tau < self._taus[0]:
            return 0.0
        i = self._locate(tau)
        return self._rates[i] + self._slopes[i] * (tau - self._taus[i])

    def cumulative_kg(self, time_s: float) -> float:
        """Mass released from the profile's beginning up to ``time_s``, kg (exact)."""
        return flow.table_cumulative_kg(self._table, 0, float(time_s))

    def released_kg(self, t0_s: float, t1_s: float) -> float:
        """Exact mass released over ``[t0_s, t1_s]``, kg (t1 >= t0)."""
        return self.cumulative_kg(t1_s) - self.cumulative_kg(t0_s)

    def time_of_cumulative_s(self, mass_kg: float) -> float:
        """Earliest absolute time at which :meth:`cumulative_kg` reaches ``mass_kg``.

        Closed form (root of a quadratic per segment); ``math.inf`` if the
        profile never releases that much.
        """
        return flow.table_time_of_cumulative_s(self._table, 0, float(mass_kg))


def flow_event(profile: FlowProfile | None) -> np.ndarray:
    """The kernel event (length-1 ``plant_kernel.EVENT``) that sets ``profile`` (None: stops)."""
    if profile is not None and not isinstance(profile, FlowProfile):
        raise FlowProfileError(f'flow profile must be a FlowProfile or None, got {profile!r}')
    event = pk.new_records(pk.EVENT)
    event['kind'] = pk.FLOW_CHANGE
    if profile is not None:
        event['flow'] = profile.table
    return event
