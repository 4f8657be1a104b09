"""The sweep fit on synthetic recordings of a known truth: exact and noisy recovery, the naive fit's
bias, the clock lag, the bundle's gradient, typed errors."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from obr_pin.control import JointPD
from obr_pin.errors import DataError, FitError, InputError
from obr_pin.experiment import EncoderConversion
from obr_pin.identification import gear_ratio
from obr_pin.identification.gear_ratio_bundle import Bundle
from obr_pin.identification.gear_ratio_data import BundleData
from obr_pin.identification.layout import CALIBRATION_LAYOUT
from obr_pin.identification.stage_transform import register_base

from .calibration_helpers import CPR, random_pose, recording, stage_stream

STAGE_MARKERS = tuple(m for m in CALIBRATION_LAYOUT if m.frame not in ("syringe", "needle"))


@pytest.fixture(scope="module")
def truth(calibration_design):
    """A drawn truth: gear ratios 5-9 % below design, offsets off home, tendon stiffness 20 % off
    the design estimate, a capture world frame, a 15 ms clock lag."""
    params, robot = calibration_design
    rng = np.random.default_rng(21)
    return {
        "ratio": np.asarray(params.drive.gear_ratio) * rng.uniform(0.91, 0.95, 5),
        "offset": robot.home + np.deg2rad(rng.uniform(-3.0, 3.0, 5)),
        "stiffness": np.asarray(params.drive.tendon_stiffness) * rng.uniform(0.8, 1.2, 5),
        "world": random_pose(rng),
        "lag": 0.015,
        "placement": {m.name: rng.normal(0.0, 2.2e-4, 3) for m in STAGE_MARKERS},
    }


def _sweep(
    calibration_design,
    truth,
    *,
    noise: float,
    placement: bool,
    duration: float = 20.0,
    hold_axis: int | None = None,
    seed: int = 3,
    name: str = "sweep",
):
    """A sweep of the true link angles along the protocol's own reference (safe, every axis moving),
    its counts through the true drive (stretch under the model's inverse dynamics) and its markers."""
    params, robot = calibration_design
    design_conversion = EncoderConversion(params.drive.gear_ratio, params.power_up, CPR)
    controller = functools.partial(JointPD, robot, params.drive.gear_ratio)
    table = gear_ratio.protocol(robot, design_conversion, controller, duration=duration, seed=seed)[0].reference
    theta, rate, acc = table.theta, table.dtheta, table.ddtheta
    if hold_axis is not None:
        theta[:, hold_axis], rate[:, hold_axis], acc[:, hold_axis] = robot.home[hold_axis], 0.0, 0.0
    t = np.arange(theta.shape[0]) * 1e-3
    coarse = np.arange(0, theta.shape[0], 50)  # the load every 50 ms, interpolated (it varies slowly)
    load = np.array([robot.inverse_dynamics(theta[k], rate[k], acc[k], check_limits=False) for k in coarse])
    load = np.column_stack([np.interp(t, t[coarse], load[:, a]) for a in range(5)])
    motor = (theta - truth["offset"] + load / truth["stiffness"]) / truth["ratio"]
    counts = np.round(motor * CPR / (2 * math.pi)).astype(np.int64)
    frames = np.arange(0, theta.shape[0], 100)  # 10 Hz
    rng = np.random.default_rng(seed + 100)
    stream = stage_stream(
        robot,
        STAGE_MARKERS,
        theta[frames],
        t[frames] + truth["lag"],
        world_from_back=truth["world"],
        noise=noise,
        placement=truth["placement"] if placement else None,
        rng=rng,
    )
    return recording(name, t, counts, design_conversion, mocap=stream, metadata={"procedure": "gear_ratio"})


def _fit(calibration_design, recordings, **options):
    params, robot = calibration_design
    return gear_ratio.fit_gear_ratios(recordings, robot, tendon_stiffness=params.drive.tendon_stiffness, **options)


@pytest.fixture(scope="module")
def exact(calibration_design, truth):
    # "exact": 10 um of noise (the fit weighs by the stated noise, which a real capture never has zero of;
    # below this the counts' quantisation, 30 um at a marker, is the floor anyway)
    return _fit(
        calibration_design,
        [_sweep(calibration_design, truth, noise=1e-5, placement=False)],
        placement_sigma=1e-5,
        bias_sigma=1e-5,
    )


def test_exact_markers_recover_the_truth(exact, truth) -> None:
    """Practically noise-free markers (10 um): what is left is the counts' quantisation (half a
    count, 0.14 mrad at the link, 16 um RMS at a marker 0.2 m out, more than the markers' noise),
    so the fit's chi-square is about 1.7; ratios to 3e-4 relative, offsets to one count at the link
    (0.015 deg: along a slow sweep the rounding is correlated from frame to frame, so the fit cannot
    average it below a fraction of a count), the lag to 0.1 ms. (Not a 4-sigma check here: the
    quantisation error is a function of the pose, the same for every marker of a frame, so the
    fit's sigma, which takes residuals as independent, shrinks with the marker count while this
    error does not; the noisy fits below check the sigmas.)"""
    assert 1.0 < exact.chi2 < 3.0
    np.testing.assert_allclose(exact.gear_ratio, truth["ratio"], rtol=3e-4)
    one_count = 2 * math.pi / CPR * truth["ratio"]  # [rad] at the link
    assert np.all(np.abs(exact.theta_at_zero - truth["offset"]) < one_count)
    assert abs(exact.clock_offset - truth["lag"]) < 1e-4
    np.testing.assert_allclose(exact.tendon_stiffness[3:], truth["stiffness"][3:], rtol=0.05)  # loaded axes


@pytest.fixture(scope="module")
def noisy(calibration_design, truth):
    sweeps = [
        _sweep(calibration_design, truth, noise=5.8e-4, placement=True, seed=s, name=f"sweep_{s}") for s in (3, 4)
    ]
    return sweeps, _fit(calibration_design, sweeps)


def test_noisy_markers_recover_the_truth_within_the_uncertainty(noisy, truth) -> None:
    """1 mm RMS noise and 0.22 mm placement errors, two 20 s sweeps: every ratio, offset and the
    lag within 4 sigma of the truth (a 4-sigma band: 1 in 16,000 for each of 11 numbers), the
    offsets within the 0.1 deg aim. Sweeps alone leave the soft back axes' stiffness (and with it
    their ratio, 0.1 % one sigma) loosely known: the gravity load varies along a sweep nearly as
    the axis's own angle does; the chain's stop presses fix that (test_chain grades it)."""
    _, fit = noisy
    assert np.all(np.abs(fit.gear_ratio - truth["ratio"]) < 4 * fit.sigma_gear_ratio)
    assert np.all(np.abs(fit.theta_at_zero - truth["offset"]) < 4 * fit.sigma_theta_at_zero)
    assert abs(fit.clock_offset - truth["lag"]) < 4 * fit.clock_offset_sigma
    assert np.max(np.abs(fit.gear_ratio / truth["ratio"] - 1)[:3]) < 3e-3
    assert np.max(np.abs(fit.theta_at_zero - truth["offset"])[:3]) < math.radians(0.1)
    assert np.min(fit.sigma_theta_at_zero[3:]) > math.radians(0.1) / 3  # the soft axes need the presses
    assert 0.9 < fit.chi2 < 1.1  # the noise model is right (3 x 25,000 residuals)
    lower, upper = fit.confidence_interval(level=0.95).T
    assert np.all(lower < fit.gear_ratio) and np.all(fit.gear_ratio < upper)


def test_ignoring_the_stretch_biases_the_ratios(calibration_design, noisy, truth) -> None:
    """The naive fit (no stretch: the compliance held at ~0 by a prior 1e6 times stiffer) takes the
    stretch's slope along the sweep for a ratio error; on the soft back axes it is off by more
    than the 0.3 % aim (the thesis-era 0.2-0.7 %), twice the full fit's error or more."""
    sweeps, fit = noisy
    params, robot = calibration_design
    naive = gear_ratio.fit_gear_ratios(sweeps, robot, tendon_stiffness=np.asarray(params.drive.tendon_stiffness) * 1e6)
    naive_error = np.abs(naive.gear_ratio / truth["ratio"] - 1)[3:]
    full_error = np.abs(fit.gear_ratio / truth["ratio"] - 1)[3:]
    assert np.max(naive_error) > 3e-3
    assert np.max(naive_error) > 2 * np.max(full_error)


def test_a_still_axis_is_not_identified(calibration_design, truth) -> None:
    with pytest.raises(FitError, match=r"axes \[2\] did not move"):
        _fit(
            calibration_design,
            [_sweep(calibration_design, truth, noise=5.8e-4, placement=False, hold_axis=1, duration=8.0)],
        )


def test_a_fit_that_does_not_converge_raises(calibration_design, truth) -> None:
    """Two iterations from the design ratios (5-9 % off) are not enough: a FitError, not an estimate."""
    with pytest.raises(FitError, match="did not converge"):
        _fit(
            calibration_design,
            [_sweep(calibration_design, truth, noise=5.8e-4, placement=False, duration=6.0)],
            max_iterations=2,
        )


def test_bad_data_raise_typed_errors(calibration_design, truth) -> None:
    sweep = _sweep(calibration_design, truth, noise=5.8e-4, placement=False, duration=4.0)
    blind = recording("blind", sweep.t, sweep.counts, sweep.conversion)
    with pytest.raises(DataError, match="motion capture"):
        _fit(calibration_design, [blind])
    stream = sweep.mocap
    only_bases = stream.positions.copy()
    only_bases[:, [k for k, m in enumerate(stream.markers) if "base" not in m.frame]] = np.nan
    from obr_pin.experiment import MarkerStream

    bases = recording(
        "bases",
        sweep.t,
        sweep.counts,
        sweep.conversion,
        mocap=MarkerStream(stream.t, stream.markers, only_bases, stream.rms),
    )
    with pytest.raises(DataError, match="moving bodies"):
        _fit(calibration_design, [bases])
    press = recording(
        "press", sweep.t, sweep.counts, sweep.conversion, mocap=stream, metadata={"procedure": "homing", "axis": 1}
    )
    with pytest.raises(DataError, match=r"never reached|metadata incomplete"):
        _fit(calibration_design, [press])
    with pytest.raises(DataError, match="no recordings"):
        _fit(calibration_design, [])


def test_bad_marker_sigmas_are_input_errors_before_the_data_are_used(calibration_design, truth) -> None:
    """bias_sigma is checked first: a string used to reach ``scatter**2 - bias_sigma**2`` (a bare
    TypeError), and a bad value on no data used to be reported as the missing data."""
    sweep = _sweep(calibration_design, truth, noise=5.8e-4, placement=False, duration=4.0)
    for bad in ("1e-4", None, -1e-4, 0.0, math.nan, math.inf, True):
        with pytest.raises(InputError, match="bias_sigma must be a positive number"):
            _fit(calibration_design, [sweep], bias_sigma=bad)
        with pytest.raises(InputError, match="bias_sigma must be a positive number"):
            _fit(calibration_design, [], bias_sigma=bad)
        if bad is not None:  # None: estimated from the bases' scatter
            with pytest.raises(InputError, match="placement_sigma must be a positive number"):
                _fit(calibration_design, [], placement_sigma=bad)


def test_the_bundle_gradient_is_the_cost_s(calibration_design, truth) -> None:
    """J^T r of the bundle against central differences of its cost (-1/2 d cost / d x) on the
    offsets, ratios and compliances: the analytic Jacobian the fit steps with. (The lag's column
    uses the smoothed encoder rate where the cost interpolates the quantised counts, whose
    staircase has no useful derivative: it is left out.)"""
    params, robot = calibration_design
    sweep = _sweep(calibration_design, truth, noise=5.8e-4, placement=True, duration=4.0)
    data = BundleData.collect([sweep], robot)
    registrations = {s: register_base([sweep.mocap], s) for s in ("back", "front")}
    bundle = Bundle(data, robot, sweep.conversion, np.asarray(params.drive.tendon_stiffness), registrations, 2.2e-4)
    bundle.update_load()
    bundle.x[0:5] += np.deg2rad(0.3)  # away from the optimum
    _, vector, _ = bundle._evaluate(True)
    steps = {**{i: 1e-7 for i in range(5)}, **{i: 1e-7 for i in range(5, 10)}, **{i: 1e-6 for i in range(10, 15)}}
    for column, step in steps.items():
        bundle.x[column] += step
        plus = bundle._evaluate(False)[0]
        bundle.x[column] -= 2 * step
        minus = bundle._evaluate(False)[0]
        bundle.x[column] += step
        numeric = -(plus - minus) / (4 * step)
        # central differences of a quadratic-ish cost: truncation ~step^2, rounding ~1e-16 cost / step
        assert numeric == pytest.approx(vector[column], rel=2e-3, abs=1e-3 * np.max(np.abs(vector[:15]))), column
