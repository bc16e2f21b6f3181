"""How far the discrete Oustaloup operators are from ``(j omega)^alpha``.

Pure module (numpy; no ROS). :func:`frequency_response_error` builds the
operator with :func:`.fractional.make_operator`, the call and keywords
:class:`.cascade.FOCascadeAttitudeController` uses for ``D^-lambda`` and
``D^mu`` (Eq. 12), and evaluates the sections it runs at
``z = exp(j omega dt_s)`` against the ideal ``(j omega)^alpha``.

``python -m fo_attitude_controller.frequency_response`` prints the band
comparison that :mod:`.fractional`'s docstring summarises: worst errors over
the control band 0.1-300 rad/s at 500 Hz, plain and prewarped Tustin, the DC
gain of the integrators and the gain at 0.1 rad/s, for every band in
:data:`BANDS_RAD_S`.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from quad_common.config import config_dir, load_schedule
from quad_common.param_spec import from_section, load_node_parameters

from fo_attitude_controller.fractional import (DEFAULT_OUSTALOUP_BAND_RAD_S,
                                               DEFAULT_OUSTALOUP_N, FractionalOperator,
                                               FractionalOperatorError, make_operator)
from fo_attitude_controller.gains import FOAttitudeGains
from fo_attitude_controller.parameters import NODE_NAME

#: The attitude loop's period on the shipped schedule (config/schedule.yaml), s.
_SCHEDULE = load_schedule()
CONTROL_DT_S = _SCHEDULE.tick_period_s * _SCHEDULE.attitude_every_ticks
#: Where the loops act, rad/s: below the angle loop's 10-14 1/s up to ~4x
#: the rate loop's 72 rad/s crossover (gains.py).
CONTROL_BAND_RAD_S = (0.1, 300.0)
#: The shipped band first, then the candidates of the comparison, rad/s.
BANDS_RAD_S = (DEFAULT_OUSTALOUP_BAND_RAD_S, (1e-3, 1e3), (1e-2, 1e3), (1e-3, 500.0),
               (1e-3, 1e4))
#: Orders compared besides the shipped ones: the tuned roll and yaw
#: integrators (lambda 0.111, 0.055; tuning README), and +-0.5, +-0.9.
ORDERS = (-0.055, -0.111, -0.5, -0.9, 0.5, 0.9)
#: Prewarp frequency of the table's prewarped columns: the rate loop's crossover, rad/s.
PREWARP_RAD_S = 72.0


def control_band_omegas(points: int = 200) -> np.ndarray:
    """``points`` log-spaced frequencies over :data:`CONTROL_BAND_RAD_S`, rad/s."""
    return np.geomspace(*CONTROL_BAND_RAD_S, points)


def shipped_orders() -> tuple[float, ...]:
    """The orders the shipped gains run: ``-lambda`` per angle loop, ``mu`` per rate loop.

    Those of ``config/fo_ib.yaml``'s attitude section (an order it leaves out:
    ``FOAttitudeGains()``'s), distinct, in axis order (roll, pitch, yaw).
    """
    values = load_node_parameters(config_dir() / 'fo_ib.yaml', f'/quad/{NODE_NAME}')
    gains = from_section(FOAttitudeGains, values, 'fopid', 'config/fo_ib.yaml')
    orders = tuple(-g.lambda_ for g in gains.angle) + tuple(g.mu for g in gains.rate)
    return tuple(dict.fromkeys(orders))


@dataclass(frozen=True)
class ResponseError:
    """Discrete response over ideal, ``H(exp(j omega dt)) / (j omega)^alpha``.

    Attributes
    ----------
    omega_rad_s : ndarray, shape (n,), rad/s
    magnitude_db : ndarray, shape (n,), dB
        ``20 log10 |H / (j omega)^alpha|``.
    phase_deg : ndarray, shape (n,), degrees
        ``arg H - alpha 90``, wrapped to (-180, 180].
    """

    omega_rad_s: np.ndarray
    magnitude_db: np.ndarray
    phase_deg: np.ndarray

    @property
    def worst_magnitude_db(self) -> float:
        """``max |magnitude_db|``, dB."""
        return float(np.max(np.abs(self.magnitude_db)))

    @property
    def worst_phase_deg(self) -> float:
        """``max |phase_deg|``, degrees."""
        return float(np.max(np.abs(self.phase_deg)))


def oustaloup(order: float, band_rad_s: tuple[float, float] = DEFAULT_OUSTALOUP_BAND_RAD_S,
              dt_s: float = CONTROL_DT_S, n: int = DEFAULT_OUSTALOUP_N,
              prewarp_rad_s: float | None = None) -> FractionalOperator:
    """``s^order`` as the FO cascade builds it with this Oustaloup configuration.

    ``band_rad_s`` (wb, wh) rad/s before Tustin, ``dt_s`` s, ``n`` = N,
    ``prewarp_rad_s`` rad/s or None (plain Tustin).
    """
    return make_operator(order, dt_s, 'oustaloup', oustaloup_band_rad_s=band_rad_s,
                         oustaloup_n=n, oustaloup_prewarp_rad_s=prewarp_rad_s)


def frequency_response_error(order: float,
                             band_rad_s: tuple[float, float] = DEFAULT_OUSTALOUP_BAND_RAD_S,
                             dt_s: float = CONTROL_DT_S, n: int = DEFAULT_OUSTALOUP_N,
                             omegas_rad_s=None,
                             prewarp_rad_s: float | None = None) -> ResponseError:
    """Magnitude and phase error of the discrete ``s^order`` against ``(j omega)^order``.

    Parameters
    ----------
    order : float
        ``alpha``: ``-lambda`` integrates, ``mu`` differentiates; integer
        parts are the exact backward Euler / difference (:func:`make_operator`).
    band_rad_s : (wb, wh), rad/s
        Oustaloup band before Tustin.
    dt_s : float, s
        Sample time.
    n : int
        Oustaloup ``N``.
    omegas_rad_s : array_like, rad/s, optional
        In ``(0, pi / dt_s)``; default :func:`control_band_omegas`.
    prewarp_rad_s : float or None, rad/s
        Tustin prewarp frequency; None is plain Tustin (the shipped default).

    Returns
    -------
    ResponseError
    """
    omega = control_band_omegas() if omegas_rad_s is None else np.asarray(omegas_rad_s, float)
    if not np.all((omega > 0.0) & (omega < math.pi / dt_s)):
        raise FractionalOperatorError(
            f'frequencies must be in (0, pi/dt_s = {math.pi / dt_s:.1f}) rad/s')
    op = oustaloup(order, band_rad_s, dt_s, n, prewarp_rad_s)
    ratio = op.frequency_response(omega) / (1j * omega) ** order
    return ResponseError(omega, 20.0 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio)))


def tustin_image_rad_s(omega_rad_s: float, dt_s: float = CONTROL_DT_S) -> float:
    """Discrete frequency plain Tustin maps the continuous ``omega_rad_s`` to, rad/s.

    ``(2 / dt) atan(omega dt / 2)``: every continuous frequency lands below
    the Nyquist frequency ``pi / dt`` (``s = inf`` on ``z = -1``).
    """
    return 2.0 / dt_s * math.atan(0.5 * omega_rad_s * dt_s)


def band_table(orders: Sequence[float], bands_rad_s: Sequence[tuple[float, float]] = BANDS_RAD_S,
               dt_s: float = CONTROL_DT_S, n: int = DEFAULT_OUSTALOUP_N,
               prewarp_rad_s: float = PREWARP_RAD_S) -> str:
    """The comparison as a markdown table, one row per order and band.

    Columns: the band and where Tustin puts ``wh``; worst ``|dB|`` and
    ``|deg|`` over :func:`control_band_omegas`, plain
    and prewarped at ``prewarp_rad_s``; for integrators the DC gain (``z =
    1``, the most a constant error is ever integrated to); ``|H|`` at 0.1
    rad/s and the ideal ``0.1^alpha``.
    """
    omega = control_band_omegas()
    low = CONTROL_BAND_RAD_S[0]
    rows = [f'| alpha | band [wb, wh] rad/s | wh after Tustin rad/s | plain max dB | '
            f'plain max deg | prewarp {prewarp_rad_s:g} max dB | prewarp {prewarp_rad_s:g} '
            f'max deg | DC gain | H({low:g}) | ideal ({low:g})^alpha |',
            '|' + ' ---: |' * 10]
    for order in orders:
        for band in bands_rad_s:
            plain = frequency_response_error(order, band, dt_s, n, omega)
            warped = frequency_response_error(order, band, dt_s, n, omega, prewarp_rad_s)
            op = oustaloup(order, band, dt_s, n)
            # Beyond -1 the chain holds an integrator: an infinite DC gain.
            dc = f'{getattr(op, "dc_gain", math.inf):.4g}' if order < 0 else '-'
            rows.append(f'| {order:+g} | [{band[0]:g}, {band[1]:g}] | '
                        f'{tustin_image_rad_s(band[1], dt_s):.0f} | '
                        f'{plain.worst_magnitude_db:.3f} | {plain.worst_phase_deg:.2f} | '
                        f'{warped.worst_magnitude_db:.3f} | {warped.worst_phase_deg:.2f} | '
                        f'{dc} | {abs(op.frequency_response([low])[0]):.4g} | '
                        f'{low ** order:.4g} |')
    return '\n'.join(rows)


def main(argv: Sequence[str] | None = None) -> None:
    """Print :func:`band_table` for :data:`ORDERS` and the shipped orders."""
    parser = argparse.ArgumentParser(
        prog='python -m fo_attitude_controller.frequency_response',
        description='Worst error of the discrete Oustaloup operators against (j omega)^alpha '
                    f'over {CONTROL_BAND_RAD_S[0]:g}-{CONTROL_BAND_RAD_S[1]:g} rad/s, per band.')
    parser.add_argument('--dt', type=float, default=CONTROL_DT_S, help='sample time, s')
    parser.add_argument('--prewarp', type=float, default=PREWARP_RAD_S,
                        help='prewarp frequency of the prewarped columns, rad/s')
    args = parser.parse_args(argv)
    orders = sorted(set(ORDERS + shipped_orders()))
    print(f'Oustaloup N = {DEFAULT_OUSTALOUP_N}, dt = {args.dt:g} s '
          f'(Nyquist {math.pi / args.dt:.0f} rad/s), errors over '
          f'{CONTROL_BAND_RAD_S[0]:g}-{CONTROL_BAND_RAD_S[1]:g} rad/s '
          f'({control_band_omegas().size} log-spaced points)\n')
    print(band_table(orders, dt_s=args.dt, prewarp_rad_s=args.prewarp))


if __name__ == '__main__':
    main()
