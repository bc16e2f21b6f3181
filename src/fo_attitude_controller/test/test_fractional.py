"""Fractional operators against closed forms, frequency responses and the PID."""

import math

import numpy as np
import pytest
from scipy import signal
from scipy.special import erfcx, gamma

from fo_attitude_controller.fractional import (
    DEFAULT_GL_MEMORY_S, BackwardDifference, BackwardEulerIntegrator, ChainOperator,
    FractionalOperatorError, GrunwaldLetnikovOperator, Identity, OustaloupOperator,
    gl_weights, make_operator, oustaloup_zpk, real_zpk2sos, tustin_zpk)

METHODS = ('oustaloup', 'grunwald_letnikov')
SHIPPED_RATE_HZ = 500.0


def _errors_db_deg(op, omega, order):
    ratio = op.frequency_response(omega) / (1j * omega) ** order
    return (float(np.max(np.abs(20.0 * np.log10(np.abs(ratio))))),
            float(np.max(np.abs(np.degrees(np.angle(ratio))))))


# --------------------------------------------------------------------------
# Grunwald-Letnikov against closed forms
# --------------------------------------------------------------------------

def _gl_at_one(power, h):
    """D^0.5 of t^power at t = 1 by stepping the operator (full memory)."""
    n = int(round(1.0 / h))
    op = GrunwaldLetnikovOperator(0.5, h, memory_samples=n + 1)
    y = 0.0
    for k in range(n + 1):
        y = op.step((k * h) ** power)
    return y


@pytest.mark.parametrize('power, exact, err_at_1e3', [
    (1, 2.0 / math.sqrt(math.pi), 1.25e-4),            # D^0.5 t = 2 sqrt(t/pi)
    (2, 8.0 / (3.0 * math.sqrt(math.pi)), 3.75e-4),    # D^0.5 t^2 = 8 t^1.5 / (3 sqrt(pi))
])
def test_gl_half_derivative_of_powers_is_first_order(power, exact, err_at_1e3):
    assert exact == pytest.approx(gamma(power + 1) / gamma(power + 0.5), rel=1e-15)
    errors = [abs(_gl_at_one(power, h) - exact) / exact for h in (1e-3, 5e-4, 2.5e-4)]
    print(f'GL D^0.5 t^{power} at t=1: relative errors {errors}')
    assert errors[0] < 5e-4
    assert errors[0] == pytest.approx(err_at_1e3, rel=0.02)
    # First order: halving h halves the error.
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.02)
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.02)


def test_gl_weights_recursion_matches_binomials():
    from scipy.special import binom
    for order in (-1.5, -0.5, 0.3, 0.5, 1.7):
        j = np.arange(12)
        expected = (-1.0) ** j * binom(order, j)
        np.testing.assert_allclose(gl_weights(order, 12), expected, rtol=1e-12, atol=1e-15)
    # Integer orders: the backward difference and the running sum.
    np.testing.assert_array_equal(gl_weights(1.0, 5), [1, -1, 0, 0, 0])
    np.testing.assert_array_equal(gl_weights(-1.0, 5), [1, 1, 1, 1, 1])


def test_gl_ring_buffer_equals_truncated_convolution():
    rng = np.random.default_rng(1)
    x = rng.normal(size=300)
    h, order, L = 0.01, 0.4, 37
    op = GrunwaldLetnikovOperator(order, h, memory_samples=L)
    y = np.array([op.step(v) for v in x])
    expected = np.convolve(x, gl_weights(order, L))[:len(x)] * h ** -order
    np.testing.assert_allclose(y, expected, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------
# Closed loop: 1/(s^0.5 + 1) = unity feedback around s^-0.5
# --------------------------------------------------------------------------

def _closed_loop_step(op, n):
    """y = G(1 - y) per step, solved with the feed-through (no algebraic loop error)."""
    d0 = op.feedthrough
    y = np.empty(n)
    for k in range(n):
        yk = (d0 + op.free_response()) / (1.0 + d0)
        y[k] = op.step(1.0 - yk)
        assert y[k] == pytest.approx(yk, rel=1e-12, abs=1e-14)
    return y


def test_mittag_leffler_closed_form_values():
    # 1 - E_0.5(-t^0.5) = 1 - erfcx(sqrt(t))
    for t, value in ((0.1, 0.276421561522), (1.0, 0.572416423844),
                     (2.0, 0.663795997554), (5.0, 0.767673705624)):
        assert 1.0 - erfcx(math.sqrt(t)) == pytest.approx(value, abs=1e-12)


@pytest.mark.parametrize('method, memory_s, max_err', [
    ('oustaloup', None, 5e-4),
    ('grunwald_letnikov', 5.0, 1.5e-4),     # memory covers the whole run
])
def test_step_response_of_fractional_first_order_loop(method, memory_s, max_err):
    h, t_end = 1e-3, 5.0
    n = int(round(t_end / h)) + 1
    kwargs = {'gl_memory_samples': n} if memory_s else {}
    op = make_operator(-0.5, h, method, **kwargs)
    y = _closed_loop_step(op, n)
    t = np.arange(n) * h
    exact = 1.0 - erfcx(np.sqrt(t))
    err = np.abs(y - exact)[t >= 0.5 - 1e-12]
    print(f'{method}: max |y - (1 - E_0.5(-t^0.5))| for t >= 0.5 = {err.max():.2e}')
    assert err.max() < 2e-3
    assert err.max() < max_err


def test_step_response_with_shipped_gl_memory_is_exact_until_memory_runs_out():
    h = 1e-3
    n = 5001
    L = int(round(DEFAULT_GL_MEMORY_S / h))
    y = _closed_loop_step(make_operator(-0.5, h, 'grunwald_letnikov', gl_memory_samples=L), n)
    t = np.arange(n) * h
    exact = 1.0 - erfcx(np.sqrt(t))
    err = np.abs(y - exact)
    within = (t >= 0.5) & (t < L * h)
    assert err[within].max() < 2e-3
    # Past the memory the truncated integrator forgets: documented loss of
    # integral action (0.642 instead of 0.768 at t = 5 s).
    print(f'shipped GL memory {L * h:g} s: y(5) = {y[-1]:.4f} vs exact {exact[-1]:.4f}')
    assert y[-1] == pytest.approx(0.642, abs=2e-3)


# --------------------------------------------------------------------------
# Frequency responses
# --------------------------------------------------------------------------

OMEGA = np.logspace(0.0, 2.0, 201)   # 1 .. 100 rad/s


@pytest.mark.parametrize('rate_hz', (250.0, 500.0, 1000.0))
@pytest.mark.parametrize('order', (0.5, -0.5))
def test_oustaloup_frequency_response_in_band(rate_hz, order):
    op = make_operator(order, 1.0 / rate_hz, 'oustaloup')
    assert isinstance(op, OustaloupOperator)
    mag_db, phase_deg = _errors_db_deg(op, OMEGA, order)
    print(f'Oustaloup s^{order:+g} at {rate_hz:g} Hz, 1-100 rad/s: '
          f'{mag_db:.3f} dB, {phase_deg:.2f} deg')
    assert mag_db < 0.1 and phase_deg < 3.0
    # The numbers the module docstring states.
    assert mag_db < 0.05 and phase_deg < 0.6


def test_oustaloup_textbook_band_meets_spec_too():
    # N = 5 over 1e-3..1e3 rad/s (wh inside the discrete band): ~0.03 dB / 2.8 deg.
    for rate_hz in (250.0, 500.0, 1000.0):
        for order in (0.5, -0.5):
            op = OustaloupOperator(order, 1.0 / rate_hz, band_rad_s=(1e-3, 1e3), n=5)
            mag_db, phase_deg = _errors_db_deg(op, OMEGA, order)
            assert mag_db < 0.1 and phase_deg < 3.0


def test_oustaloup_runs_what_its_frequency_response_says():
    op = OustaloupOperator(-0.5, 2e-3)
    x = np.random.default_rng(2).normal(size=2000)
    y = np.array([op.step(v) for v in x])
    np.testing.assert_allclose(y, signal.sosfilt(op.sos, x), rtol=1e-10, atol=1e-12)
    w, h = signal.sosfreqz(op.sos, worN=OMEGA * op.dt_s)
    np.testing.assert_allclose(op.frequency_response(OMEGA), h, rtol=1e-10)


def test_oustaloup_prewarp_is_exact_at_prewarp_frequency():
    w0 = 50.0
    op = OustaloupOperator(0.5, 4e-3, prewarp_rad_s=w0)
    plain = OustaloupOperator(0.5, 4e-3)
    zc, pc, kc = oustaloup_zpk(0.5, 1e-3, 5e3, 5)
    continuous = kc * np.prod(1j * w0 - zc) / np.prod(1j * w0 - pc)
    assert op.frequency_response([w0])[0] == pytest.approx(continuous, rel=1e-9)
    assert abs(plain.frequency_response([w0])[0] - continuous) > 1e-4 * abs(continuous)


def test_oustaloup_integrator_has_finite_dc_gain():
    # Documented loss: s^-lambda is only approximated down to wb.
    op = OustaloupOperator(-0.5, 2e-3, band_rad_s=(1e-3, 5e3))
    assert op.dc_gain == pytest.approx(1e-3 ** -0.5, rel=1e-3)
    assert math.isfinite(op.dc_gain)


def _gl_errors(order, rate_hz, memory_s, omega=OMEGA):
    op = GrunwaldLetnikovOperator(order, 1.0 / rate_hz, int(round(memory_s * rate_hz)))
    return _errors_db_deg(op, omega, order)


def test_gl_frequency_response_at_shipped_memory():
    mem = DEFAULT_GL_MEMORY_S
    d_mag, d_phase = _gl_errors(0.5, SHIPPED_RATE_HZ, mem)
    i_mag, i_phase = _gl_errors(-0.5, SHIPPED_RATE_HZ, mem)
    one_mag, one_phase = _gl_errors(0.5, SHIPPED_RATE_HZ, 1.0)
    print(f'GL at {SHIPPED_RATE_HZ:g} Hz, 1-100 rad/s: D^0.5 with {mem:g} s memory '
          f'{d_mag:.3f} dB / {d_phase:.2f} deg; D^-0.5 {i_mag:.3f} dB / {i_phase:.2f} deg; '
          f'D^0.5 with 1 s {one_mag:.3f} dB / {one_phase:.2f} deg')
    assert d_mag == pytest.approx(0.265, abs=0.005)
    assert d_phase == pytest.approx(3.25, abs=0.05)
    assert i_mag == pytest.approx(2.52, abs=0.02)
    assert i_phase == pytest.approx(15.4, abs=0.1)
    assert one_mag == pytest.approx(1.39, abs=0.02)
    assert one_phase == pytest.approx(5.25, abs=0.05)


def test_gl_memory_needed_for_half_db():
    rate = SHIPPED_RATE_HZ
    needed = None
    for L in range(int(1.5 * rate), int(3.0 * rate)):
        if _gl_errors(0.5, rate, L / rate, OMEGA[::10])[0] <= 0.5:
            needed = L
            break
    print(f'GL D^0.5 at {rate:g} Hz needs {needed} samples = {needed / rate:.3f} s for 0.5 dB')
    assert needed is not None and needed / rate == pytest.approx(2.006, abs=0.004)
    assert needed / rate < DEFAULT_GL_MEMORY_S   # the shipped memory meets 0.5 dB
    # The short-memory integrator needs a minute or more for the same.
    assert _gl_errors(-0.5, rate, 20.0, OMEGA[::10])[0] > 0.5
    assert _gl_errors(-0.5, rate, 60.0, OMEGA[::10])[0] <= 0.5


def test_gl_high_frequency_phase_error_is_first_order():
    # arg((1 - e^{-j w h}) / h)^a - a pi/2 = -a w h / 2
    mag_db, phase_deg = _gl_errors(0.5, SHIPPED_RATE_HZ, 60.0, np.array([100.0]))
    assert phase_deg == pytest.approx(math.degrees(0.5 * 100.0 * 2e-3 / 2.0), rel=0.02)


def test_gl_short_memory_integrator_loses_integral_action():
    h, L, lam = 2e-3, 1250, 0.5
    op = GrunwaldLetnikovOperator(-lam, h, L)
    y = [op.step(1.0) for _ in range(3 * L)]
    plateau = h ** lam * gl_weights(-lam, L).sum()
    assert y[-1] == pytest.approx(plateau, rel=1e-12)
    assert y[-1] == y[L + 10]                       # no growth after L samples
    assert plateau == pytest.approx((L * h) ** lam / gamma(1 + lam), rel=0.01)


# --------------------------------------------------------------------------
# Integer orders: exact, shared with the PID
# --------------------------------------------------------------------------

@pytest.mark.parametrize('method', METHODS)
def test_order_one_is_the_pid_integrator_and_derivative(method):
    dt = 2e-3
    x = np.random.default_rng(3).normal(size=1000).tolist()
    integ = make_operator(-1.0, dt, method)
    deriv = make_operator(1.0, dt, method)
    assert type(integ) is BackwardEulerIntegrator
    assert type(deriv) is BackwardDifference
    ref_i, ref_d = BackwardEulerIntegrator(dt), BackwardDifference(dt)
    got = [(integ.step(v), deriv.step(v)) for v in x]
    want = [(ref_i.step(v), ref_d.step(v)) for v in x]
    assert got == want          # bit for bit
    # ... and they are the classic recursions.
    acc, prev, classic = 0.0, 0.0, []
    for v in x:
        acc = acc + dt * v
        classic.append((acc, (v - prev) / dt))
        prev = v
    assert got == classic


@pytest.mark.parametrize('method', METHODS)
def test_order_zero_is_identity(method):
    op = make_operator(0.0, 1e-3, method)
    assert isinstance(op, Identity)
    x = np.random.default_rng(4).normal(size=50).tolist()
    assert [op.step(v) for v in x] == x


@pytest.mark.parametrize('method', METHODS)
def test_orders_between_one_and_two_keep_the_integer_part_exact(method):
    dt = 1e-3
    for order in (-1.5, 1.5):
        op = make_operator(order, dt, method, gl_memory_samples=60000)
        assert isinstance(op, ChainOperator)
        first = op.operators[0]
        assert type(first) is (BackwardEulerIntegrator if order < 0 else BackwardDifference)
        assert op.order == pytest.approx(order)
        mag_db, phase_deg = _errors_db_deg(op, OMEGA, order)
        # The exact integer part is the PID's backward Euler / difference, with
        # its first-order phase error w dt / 2 (2.9 deg at 100 rad/s, 1 kHz) on
        # top of the remainder's; GL adds its 60 s short-memory error.
        limits = (0.1, 3.5) if method == 'oustaloup' else (1.0, 6.0)
        assert mag_db < limits[0] and phase_deg < limits[1]


def test_gl_with_infinite_memory_tends_to_the_integer_operators():
    dt = 1e-3
    x = np.random.default_rng(5).normal(size=400)
    gl = GrunwaldLetnikovOperator(-1.0, dt, 400)
    ref = BackwardEulerIntegrator(dt)
    np.testing.assert_allclose([gl.step(v) for v in x], [ref.step(v) for v in x],
                               rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------
# Interface contract
# --------------------------------------------------------------------------

def _all_operators(dt=2e-3):
    return [make_operator(o, dt, m, gl_memory_samples=50)
            for m in METHODS for o in (-1.7, -1.0, -0.5, 0.0, 0.5, 1.0, 1.3)]


def test_step_is_feedthrough_times_input_plus_free_response():
    rng = np.random.default_rng(6)
    for op in _all_operators():
        for x in rng.normal(size=80):
            f, d0 = op.free_response(), op.feedthrough
            y = op.step(x)
            assert y == pytest.approx(d0 * x + f, rel=1e-9, abs=1e-9), op.describe()


def test_reset_clears_state():
    x = np.random.default_rng(7).normal(size=120).tolist()
    for op in _all_operators():
        first = [op.step(v) for v in x]
        op.reset()
        assert [op.step(v) for v in x] == first, op.describe()


def test_frequency_response_matches_impulse_response():
    # FIR-like operators only: integrators never decay, and the Oustaloup
    # modes near wb = 1e-3 rad/s outlast any record (it is checked against
    # scipy's sosfilt / sosfreqz above instead).
    n = 1 << 14
    omega = 2 * np.pi * np.arange(1, 40) / (n * 2e-3) * 8
    for op in _all_operators():
        if op.order < 0 or 'Oustaloup' in op.describe():
            continue
        imp = np.array([op.step(1.0 if k == 0 else 0.0) for k in range(n)])
        z_inv = np.exp(-1j * omega * op.dt_s)
        dft = np.polyval(imp[::-1], z_inv)
        np.testing.assert_allclose(dft, op.frequency_response(omega), rtol=1e-6, atol=1e-9)


def test_describe_states_method_and_cost():
    assert 'SOS' in make_operator(-0.5, 2e-3, 'oustaloup').describe()
    assert '1250 samples' in make_operator(-0.5, 2e-3, 'grunwald_letnikov').describe()


@pytest.mark.parametrize('call, match', [
    (lambda: make_operator(0.5, 2e-3, 'tustin'), 'method'),
    (lambda: make_operator(math.nan, 2e-3), 'order'),
    (lambda: make_operator(0.5, 0.0), 'dt_s'),
    (lambda: OustaloupOperator(1.2, 2e-3), 'Oustaloup needs'),
    (lambda: OustaloupOperator(0.5, 2e-3, band_rad_s=(10.0, 1.0)), 'band'),
    (lambda: OustaloupOperator(0.5, 2e-3, n=0), 'N must'),
    (lambda: OustaloupOperator(0.5, 2e-3, prewarp_rad_s=2000.0), 'prewarp'),
    (lambda: GrunwaldLetnikovOperator(0.5, 2e-3, 0), 'memory'),
])
def test_invalid_operator_requests_are_rejected(call, match):
    with pytest.raises(FractionalOperatorError, match=match):
        call()
    assert issubclass(FractionalOperatorError, ValueError)


@pytest.mark.parametrize('band_rad_s', [(1e-3, 5e3), (1e-2, 1e3)])
@pytest.mark.parametrize('dt_s, prewarp_rad_s', [(0.002, None), (0.002, 30.0), (0.01, None)])
def test_real_zpk2sos_is_scipy_s_zpk2sos_to_the_last_bit(band_rad_s, dt_s, prewarp_rad_s):
    """The sections the operators run are the ones scipy.signal would design."""
    for order in np.linspace(-0.95, 0.95, 14):          # even count: 0 is not among them
        for n in (1, 2, 5, 8, 20):
            z, p, k = tustin_zpk(*oustaloup_zpk(order, *band_rad_s, n), dt_s, prewarp_rad_s)
            np.testing.assert_array_equal(real_zpk2sos(z, p, k), signal.zpk2sos(z, p, k))


def test_real_zpk2sos_refuses_what_it_does_not_cover():
    with pytest.raises(FractionalOperatorError, match='as many real zeros as poles'):
        real_zpk2sos([0.5], [0.1, 0.2], 1.0)
    with pytest.raises(FractionalOperatorError, match='as many real zeros as poles'):
        real_zpk2sos([], [], 1.0)
