"""The sine-dwell estimator on synthetic records: exact sines, the DAQ's hold, noise (coherence and
standard error), and typed errors for bad data (obr_pin.identification.frf)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from obr_pin.errors import DataError, InputError
from obr_pin.identification.frf import FrequencyResponse, sine_dwell

PERIOD = 1e-3  # the DAQ's [s]


def _record(frequency: float, response: complex, seconds: float, *, noise: float = 0.0, rng=None):
    t = np.arange(round(seconds / PERIOD)) * PERIOD
    w = 2 * math.pi * frequency
    u = 0.05 * np.sin(w * t + 0.3) + 0.02  # an offset, as a gravity hold gives
    y = abs(response) * 0.05 * np.sin(w * t + 0.3 + np.angle(response)) + 0.4 + 0.01 * t  # a slow drift
    if noise:
        y = y + noise * rng.standard_normal(t.size)
    return t, u, y


@pytest.mark.parametrize("frequency", [1.0, 7.3, 41.0, 100.0])
def test_an_exact_sine_gives_the_exact_response(frequency):
    truth = 3.2 * np.exp(-2.1j)
    t, u, y = _record(frequency, truth, 6.0)
    estimate = sine_dwell(t, u, y, frequency, start=1.0, zoh=False)
    # the fit's model holds the record exactly (sine, offset, linear drift): rounding only
    assert abs(estimate.response - truth) < 1e-9 * abs(truth)
    assert estimate.coherence == pytest.approx(1.0, abs=1e-12)
    assert estimate.standard_error < 1e-9 * abs(truth)
    assert estimate.distortion < 1e-8
    assert estimate.periods == math.floor(5.0 * frequency + 1e-9)
    assert estimate.input_amplitude == pytest.approx(0.05, rel=1e-9)


def test_the_hold_correction_recovers_the_continuous_response_of_a_held_torque():
    """A mass driven by a torque held over each period (the DAQ), integrated exactly: the sampled
    ratio lags -1/(m w^2) by w T / 2 (18 deg at 100 Hz); corrected, it is left with the aliasing of
    the hold's images, (f / (f_s - f))^3 ~ 0.1 % at 100 Hz."""
    mass, frequency = 2e-3, 100.0
    t = np.arange(4000) * PERIOD
    u = 0.01 * np.sin(2 * math.pi * frequency * t)
    x = np.zeros(t.size)
    v = 0.0
    for k in range(t.size - 1):  # exact for a torque constant over the period
        x[k + 1] = x[k] + v * PERIOD + u[k] * PERIOD**2 / (2 * mass)
        v += u[k] * PERIOD / mass
    truth = -1.0 / (mass * (2 * math.pi * frequency) ** 2)
    held = sine_dwell(t, u, x, frequency, start=0.5, zoh=True).response
    raw = sine_dwell(t, u, x, frequency, start=0.5, zoh=False).response
    assert abs(held / truth - 1) < 3e-3
    assert abs(math.degrees(np.angle(raw / truth))) == pytest.approx(18.0, abs=0.2)


def test_noise_lowers_coherence_and_the_standard_error_covers_the_error():
    rng = np.random.default_rng(7)
    truth = 0.8 * np.exp(-0.4j)
    covered, ratios, coherences = 0, [], []
    trials = 200
    for _ in range(trials):
        t, u, y = _record(13.0, truth, 4.0, noise=0.05, rng=rng)  # SNR ~ 0.6 per sample
        estimate = sine_dwell(t, u, y, 13.0, start=1.0)
        error = abs(estimate.response / _zoh(13.0) - truth)
        covered += error < 3 * estimate.standard_error
        ratios.append(error / estimate.standard_error)
        coherences.append(estimate.coherence)
    # a complex error within 3 standard errors: ~99 % for a Rayleigh-like spread; 16 blocks give the
    # spread its own ~18 % scatter, so at least 90 % of 200 trials (binomial floor ~94 %)
    assert covered / trials >= 0.9
    # the standard error is neither inflated nor optimistic: the RMS of error/se near 1 (sqrt(2)
    # for complex errors against a per-component spread would show as ~1.4)
    assert 0.7 < math.sqrt(np.mean(np.square(ratios))) < 1.4
    assert 0.9 < np.mean(coherences) < 1.0
    quiet = sine_dwell(*_record(13.0, truth, 4.0, noise=0.005, rng=rng), 13.0, start=1.0)
    assert quiet.coherence > np.mean(coherences)


def test_a_motor_that_does_not_move_gives_exactly_zero_and_no_coherence():
    """A motor friction holds still reads one encoder count throughout the analysed periods: the
    estimate is exactly H = 0 with coherence 0 (the fit leaves such points out), however the
    count's angle rounds (a constant 0.1 rad offset was fitted to ~1e-17 rad of round-off, whose
    blocks came out coherent by chance on simulated runs)."""
    resolution = 2 * math.pi / 2000  # one count of the design encoder [rad]
    t, u, _ = _record(1.3, 1.0, 4.0)
    y = np.where(t < 0.4, np.round(0.01 * np.sin(t) / resolution), 37.0) * resolution  # moved, then held
    estimate = sine_dwell(t, u, y, 1.3, start=1.0)
    assert estimate.response == 0
    assert estimate.coherence == 0
    assert estimate.output_amplitude == 0
    response = FrequencyResponse.from_estimates([estimate, sine_dwell(*_record(5.0, 2.0, 3.0), 5.0, start=0.5)], axis=1)
    assert math.isinf(response.relative_error[0])


def _zoh(frequency: float) -> complex:
    half = math.pi * frequency * PERIOD
    return np.exp(1j * half) * half / math.sin(half)


def test_bad_records_raise_typed_errors():
    t, u, y = _record(5.0, 1.0, 3.0)
    with pytest.raises(DataError, match="NaN"):
        sine_dwell(t, u, np.where(t > 1.0, np.nan, y), 5.0)
    with pytest.raises(DataError, match="periods"):
        sine_dwell(t, u, y, 5.0, start=2.7)  # 1.5 periods left
    with pytest.raises(DataError, match="Nyquist"):
        sine_dwell(t, u, y, 600.0)
    with pytest.raises(DataError, match="lacks"):
        sine_dwell(t, u, y, 7.3, start=0.5)  # the record was excited at 5 Hz
    bumped = t.copy()
    bumped[100:] += 0.5e-3
    with pytest.raises(DataError, match="period"):
        sine_dwell(bumped, u, y, 5.0)
    with pytest.raises(InputError):
        sine_dwell(t, u[:-1], y, 5.0)
    with pytest.raises(InputError):
        sine_dwell(t, u, y, -1.0)


def test_a_response_refuses_a_frequency_it_lacks():
    estimates = [sine_dwell(*_record(f, 2.0, 3.0), f, start=0.5) for f in (2.0, 5.0, 11.0)]
    response = FrequencyResponse.from_estimates(estimates, axis=1)
    assert abs(response.at(5.0)) == pytest.approx(2.0 * abs(_zoh(5.0)), rel=1e-9)  # hold-corrected
    with pytest.raises(DataError, match="no 7 Hz"):
        response.at(7.0)
    with pytest.raises(DataError, match="increasing"):
        FrequencyResponse(
            np.array([2.0, 1.0]), np.ones(2), np.ones(2), np.zeros(2), np.zeros(2), np.ones(2), np.ones(2)
        )
    with pytest.raises(DataError, match="NaN"):
        FrequencyResponse(np.array([1.0]), np.array([np.nan]), *[np.ones(1)] * 5)
