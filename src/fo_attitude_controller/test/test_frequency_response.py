"""The band comparison: discrete Oustaloup operators against closed forms."""

import cmath
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fo_attitude_controller import frequency_response as fr
from fo_attitude_controller.cascade import FOCascadeAttitudeController
from fo_attitude_controller.fractional import FractionalOperatorError, oustaloup_zpk
from fo_attitude_controller.gains import FOAttitudeGains

DT = fr.CONTROL_DT_S
SHIPPED, NYQUIST_CAP, NARROW, LOW = fr.BANDS_RAD_S[:4]


def _sections_at(op_record, z):
    """``prod (b0 + b1/z + b2/z^2) / (1 + a1/z + a2/z^2)`` by hand, from a kernel record."""
    h = 1.0
    for b0, b1, b2, a1, a2 in op_record['sos'][:op_record['sections']]:
        h *= (b0 + b1 / z + b2 / z ** 2) / (1.0 + a1 / z + a2 / z ** 2)
    return h


def _roll_integrator_record(lambda_, band):
    """The roll angle loop's ``D^-lambda`` record as the FO cascade builds it."""
    gains = FOAttitudeGains()
    gains = replace(gains, roll_angle=replace(gains.roll_angle, lambda_=lambda_),
                    fractional=replace(gains.fractional, oustaloup_low_rad_s=band[0],
                                       oustaloup_high_rad_s=band[1]))
    return FOCascadeAttitudeController(gains, DT).record[0]['angle'][0]['integrator']


@pytest.mark.parametrize('band', (SHIPPED, NYQUIST_CAP))
@pytest.mark.parametrize('omega', (0.1, 14.0, 300.0))
def test_error_is_the_controllers_sections_at_z_on_the_unit_circle(band, omega):
    record = _roll_integrator_record(0.111, band)
    h = _sections_at(record, cmath.exp(1j * omega * DT))
    ratio = h / (1j * omega) ** -0.111
    got = fr.frequency_response_error(-0.111, band, DT, omegas_rad_s=[omega])
    # The lowest section's poles lie within 2e-5 of z = 1 (its denominator is 6e-11
    # at z = 1), so near DC the order of the arithmetic shows at ~1e-7 dB.
    assert got.magnitude_db[0] == pytest.approx(20.0 * math.log10(abs(ratio)), abs=1e-6)
    assert got.phase_deg[0] == pytest.approx(math.degrees(cmath.phase(ratio)), abs=1e-6)


@pytest.mark.parametrize('lambda_, band, dc', [
    (0.111, SHIPPED, 10 ** (3 * 0.111)),    # wb^-lambda = 2.153: the "2.15"
    (0.055, SHIPPED, 10 ** (3 * 0.055)),    # 1.462
    (0.111, NARROW, 10 ** (2 * 0.111)),     # 1.667: a higher wb loses integral action
    (0.9, SHIPPED, 10 ** (3 * 0.9)),        # 501.2
])
def test_integrator_dc_gain_is_the_sections_at_z_one_and_wb_to_minus_lambda(lambda_, band, dc):
    record = _roll_integrator_record(lambda_, band)
    op = fr.oustaloup(-lambda_, band, DT)
    assert op.dc_gain == pytest.approx(_sections_at(record, 1.0).real, rel=1e-12)
    # Tustin maps s = 0 to z = 1, so the DC gain is the continuous K prod(w'_k / w_k)
    # = wb^-lambda whatever wh; what remains is the sections' rounding.
    assert op.dc_gain == pytest.approx(dc, rel=1e-5)


@pytest.mark.parametrize('order', (1.0, -1.0))
def test_integer_orders_have_the_closed_form_error_of_backward_euler(order):
    # (1 - e^{-j w dt}) / (j w dt) = sinc(w dt / 2) e^{-j w dt / 2}, inverted for the integrator.
    omega = np.array([1.0, 100.0, 300.0])
    got = fr.frequency_response_error(order, omegas_rad_s=omega)
    half = 0.5 * omega * DT
    np.testing.assert_allclose(got.magnitude_db, order * 20.0 * np.log10(np.sin(half) / half),
                               rtol=1e-9)
    np.testing.assert_allclose(got.phase_deg, -order * np.degrees(half), rtol=1e-9)
    assert got.worst_phase_deg == pytest.approx(math.degrees(0.3), rel=1e-12)   # 17.2 deg


def test_discrete_error_is_the_continuous_one_at_the_tustin_preimage():
    # Plain Tustin: H_d(e^{j w dt}) = H_c(j wc), wc = (2/dt) tan(w dt / 2). The ideal phase
    # alpha 90 deg is flat, so warping adds only alpha 20 log10(wc / w) to the magnitude.
    order, omega = 0.9, 300.0
    wc = 2.0 / DT * math.tan(0.5 * omega * DT)
    assert fr.tustin_image_rad_s(wc) == pytest.approx(omega, rel=1e-12)
    z, p, k = oustaloup_zpk(order, *SHIPPED, 5)
    continuous = k * np.prod(1j * wc - z) / np.prod(1j * wc - p) / (1j * wc) ** order
    got = fr.frequency_response_error(order, SHIPPED, omegas_rad_s=[omega])
    assert got.phase_deg[0] == pytest.approx(math.degrees(cmath.phase(continuous)), abs=1e-9)
    warp_db = order * 20.0 * math.log10(wc / omega)
    assert warp_db == pytest.approx(0.240, abs=1e-3)
    assert got.magnitude_db[0] == pytest.approx(20.0 * math.log10(abs(continuous)) + warp_db,
                                                abs=1e-9)


def test_integrator_is_the_reciprocal_of_the_differentiator():
    # Oustaloup's s^-alpha swaps the zeros and poles of s^alpha: equal and opposite errors.
    for order in (0.111, 0.5, 0.9):
        up = fr.frequency_response_error(order)
        down = fr.frequency_response_error(-order)
        np.testing.assert_allclose(down.magnitude_db, -up.magnitude_db, atol=1e-9)
        np.testing.assert_allclose(down.phase_deg, -up.phase_deg, atol=1e-9)


@pytest.mark.parametrize('order, mid_db, mid_deg, band_db, band_deg', [
    (-0.111, 0.006, 0.06, 0.028, 0.40),
    (-0.9, 0.006, 0.29, 0.225, 3.17),
    (0.6, 0.015, 0.23, 0.150, 2.11),
])
def test_shipped_band_error_bounds(order, mid_db, mid_deg, band_db, band_deg):
    mid = fr.frequency_response_error(order, omegas_rad_s=np.geomspace(1.0, 30.0, 100))
    assert mid.worst_magnitude_db < mid_db and mid.worst_phase_deg < mid_deg
    whole = fr.frequency_response_error(order)
    assert whole.worst_magnitude_db == pytest.approx(band_db, abs=1e-3)
    assert whole.worst_phase_deg == pytest.approx(band_deg, abs=0.01)
    # ... and the worst is at the top of the control band, the upper edge's side.
    assert np.argmax(np.abs(whole.phase_deg)) == whole.omega_rad_s.size - 1


@pytest.mark.parametrize('order', [o for o in fr.ORDERS + fr.shipped_orders() if abs(o) < 1])
def test_wh_below_nyquist_costs_phase_in_the_control_band(order):
    shipped = fr.frequency_response_error(order, SHIPPED)
    for band in (NYQUIST_CAP, NARROW, LOW):
        ratio = fr.frequency_response_error(order, band).worst_phase_deg / shipped.worst_phase_deg
        assert 4.5 < ratio < 9.0, band
    # Prewarping at the rate loop's crossover hardly moves a worst error.
    for band, max_deg in ((SHIPPED, 0.006),) + tuple((b, 0.045) for b in fr.BANDS_RAD_S[1:]):
        plain = fr.frequency_response_error(order, band)
        warped = fr.frequency_response_error(order, band, prewarp_rad_s=fr.PREWARP_RAD_S)
        assert abs(warped.worst_magnitude_db - plain.worst_magnitude_db) < 0.015, band
        assert abs(warped.worst_phase_deg - plain.worst_phase_deg) < max_deg, band


@pytest.mark.parametrize('order', [o for o in fr.shipped_orders() + (-1.5, 1.5) if abs(o) > 1])
def test_beyond_one_the_integer_step_s_euler_phase_dominates(order):
    # |order| > 1 runs an integer integrator or difference (Euler) in series with
    # the fractional rest: its phase is off (j omega)^+-1's by omega dt / 2, 17.2 deg at
    # 300 rad/s, and the rest adds its own error at the same frequency.
    whole = fr.frequency_response_error(order)
    rest = fr.frequency_response_error(order - math.trunc(order))
    top = whole.omega_rad_s[-1]
    assert whole.worst_phase_deg == pytest.approx(
        math.degrees(top * DT / 2.0) + rest.worst_phase_deg, abs=0.05)
    assert np.argmax(np.abs(whole.phase_deg)) == whole.omega_rad_s.size - 1


def test_shipped_orders_are_the_fo_ib_file_s():
    fo_ib = Path(__file__).resolve().parents[3] / 'config' / 'fo_ib.yaml'
    written = {f'{name}.{order}': float(value) for name, order, value in re.findall(
        r'^\s*fopid\.(\w+)\.(lambda|mu)\s*:\s*(\S+)', fo_ib.read_text(), re.M)}
    defaults = FOAttitudeGains()
    expected = [-written.get(f'{axis}_angle.lambda', defaults.angle[k].lambda_)
                for k, axis in enumerate(('roll', 'pitch', 'yaw'))]
    expected += [written.get(f'{axis}_rate.mu', defaults.rate[k].mu)
                 for k, axis in enumerate(('roll', 'pitch', 'yaw'))]
    assert fr.shipped_orders() == tuple(dict.fromkeys(expected))


def test_main_prints_one_row_per_order_and_band(capsys):
    fr.main([])
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if re.match(r'\| [+-]\d', line)]
    assert len(rows) == len(set(fr.ORDERS + fr.shipped_orders())) * len(fr.BANDS_RAD_S)
    assert '| -0.111 | [0.001, 5000] | 1373 | 0.028 | 0.40 | 0.026 | 0.40 | 2.153 |' in out
    assert '| +0.5 | [0.001, 1000] | 785 | 0.037 | 8.30 |' in out


def test_frequencies_must_lie_below_nyquist():
    with pytest.raises(FractionalOperatorError, match='frequencies'):
        fr.frequency_response_error(0.5, omegas_rad_s=[10.0, math.pi / DT])
