"""Friction: the law fitted to noisy points, the ramp protocol, the observer pipeline on synthetic
ramps of a known robot, and bad data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from obr_pin.errors import DataError, InputError
from obr_pin.experiment import EncoderConversion
from obr_pin.identification.friction import FrictionPoints, RampDesign, fit_friction, friction_points, ramp_experiments
from obr_pin.identification.trajectories import path_violation
from obr_pin.sim.friction import DriveFriction

from .synthetic import perturbed_model, synthetic_friction, synthetic_recording


def _points(law: DriveFriction, speeds: np.ndarray, noise: float, rng: np.random.Generator) -> FrictionPoints:
    axis, speed, torque = [], [], []
    for a in range(5):
        for w in speeds:
            grid = np.zeros(5)
            grid[a] = w
            axis.append(a)
            speed.append(w)
            torque.append(law.torque(grid)[a] + rng.normal(0.0, noise))
    n = len(axis)
    empty = np.zeros(0)
    return FrictionPoints(
        np.array(axis),
        np.array(speed),
        np.array(torque),
        np.full(n, noise),
        np.zeros(n),
        np.zeros(n),
        ("synthetic",) * n,
        np.zeros(0, dtype=np.int64),
        empty,
        empty,
    )


def _relative_rms(estimate: DriveFriction, truth: DriveFriction, speeds: np.ndarray) -> np.ndarray:
    out = []
    for a in range(5):
        grid = np.zeros((speeds.size, 5))
        grid[:, a] = speeds
        error = [estimate.torque(w)[a] - truth.torque(w)[a] for w in grid]
        out.append(np.sqrt(np.mean(np.square(error))) / truth.stiction[a].mean())
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fit_recovers_an_asymmetric_law_from_noisy_points(seed) -> None:
    """Points at +-(0.5..22) rad/s (the ramp speeds) with 0.03 mN m of noise (the observer's
    standard errors on the plant): the fitted law is within 1 % of stiction RMS at the points and
    within 3 % between them (the aim is 10 %; Stribeck and saturation speeds trade off between the
    points, which the interpolation bound allows for)."""
    rng = np.random.default_rng(seed)
    truth = synthetic_friction(rng)
    magnitudes = np.geomspace(0.5, 22.0, 9)
    speeds = np.concatenate([magnitudes, -magnitudes])
    estimate = fit_friction(_points(truth, speeds, 3e-5, rng))
    assert np.all(_relative_rms(estimate.law, truth, speeds) < 0.01)
    between = np.concatenate([np.geomspace(0.6, 20.0, 23), -np.geomspace(0.6, 20.0, 23)])
    assert np.all(_relative_rms(estimate.law, truth, between) < 0.03)
    assert np.all(np.isfinite(estimate.levels_std[estimate.identifiable]))


def test_gravity_uncertainty_widens_the_levels_uncertainty() -> None:
    rng = np.random.default_rng(5)
    truth = synthetic_friction(rng)
    magnitudes = np.geomspace(0.5, 22.0, 7)
    points = _points(truth, np.concatenate([magnitudes, -magnitudes]), 3e-5, rng)
    plain = fit_friction(points)
    widened = fit_friction(points, gravity_std=np.full(5, 1e-3))
    assert np.all(widened.levels_std[:, :, 0] >= 1e-3)
    np.testing.assert_allclose(widened.levels_std[:, :, 2], plain.levels_std[:, :, 2])
    np.testing.assert_allclose(widened.asymmetry_std, 1e-3)


def test_too_few_points_is_a_data_error() -> None:
    rng = np.random.default_rng(0)
    points = _points(synthetic_friction(rng), np.array([1.0, 2.0, -1.0, -2.0]), 1e-5, rng)
    with pytest.raises(DataError, match="3 of each"):
        fit_friction(points)


@pytest.fixture(scope="module")
def ramps(design):
    """The ramp protocol on the design robot (a few speeds, short cruise)."""
    _, model, _, _ = design
    conversion = EncoderConversion(model.gear_ratio, model.robot.home)
    plan = RampDesign(speeds=(0.5, 2.0, 6.0, 15.0), cruise=0.5, min_cruise=0.4, pause=0.1)
    return conversion, plan, ramp_experiments(model, conversion, design=plan)


def test_ramps_stroke_both_ways_at_the_planned_speeds_on_a_safe_path(design, ramps) -> None:
    _, model, _, _ = design
    conversion, plan, experiments = ramps
    assert [e.metadata["axis"] for e in experiments] == [1, 2, 3, 4, 5]
    for experiment in experiments:
        axis = experiment.metadata["axis"] - 1
        strokes = experiment.metadata["strokes"]
        speeds = sorted(s[2] for s in strokes)
        planned = (*plan.speeds, *plan.full_range)
        assert speeds == sorted([*planned, *(-w for w in planned)])
        reference = experiment.reference
        for first, last, motor in strokes:
            rate = reference.dtheta[first : last + 1, axis]
            np.testing.assert_allclose(rate, motor * conversion.gear_ratio[axis], rtol=1e-12)
            assert (last - first) * 1e-3 >= plan.min_cruise - 2e-3
        others = np.delete(reference.theta, axis, axis=1)
        assert np.ptp(others, axis=0).max() == 0.0  # the other axes rest
        assert path_violation(model.robot, reference.theta[::50], plan.margins) is None
        np.testing.assert_allclose(reference.dtheta[[0, -1]], 0.0)


def test_full_range_strokes_span_the_whole_safe_interval(ramps) -> None:
    """The last strokes (``full_range``) reach both ends of what the axis travels in the whole
    experiment (the safe interval less the speed-up), which the short slow strokes do not; axis 3
    rests with the rhombi opened for it, so it sweeps far more than the ~28 deg it has at home."""
    _, plan, experiments = ramps
    for experiment in experiments:
        axis = experiment.metadata["axis"] - 1
        theta = experiment.reference.theta[:, axis]
        whole = 2 * len(plan.full_range)
        cruising = [theta[first : last + 1] for first, last, _ in experiment.metadata["strokes"]]
        reach = np.concatenate(cruising[-whole:])
        short = np.concatenate(cruising[:2])
        assert np.ptp(short) < 0.5 * np.ptp(reach)
        assert np.ptp(reach) > 0.9 * np.ptp(theta)
        if axis == 2:
            assert np.degrees(np.ptp(theta)) > 45.0


@pytest.mark.parametrize(
    "options",
    [
        {"speeds": ()},
        {"speeds": (1.0, -2.0)},
        {"full_range": (float("nan"),)},
        {"full_range": [2.0]},
        {"speeds": (True,)},
    ],
)
def test_a_malformed_ramp_design_is_refused(options) -> None:
    with pytest.raises(InputError, match="RampDesign"):
        RampDesign(**options)


def test_observer_points_on_synthetic_ramps_recover_the_law(design, ramps) -> None:
    """A known robot (perturbed inertias, asymmetric friction) following the ramps exactly, rigid
    tendons, exact conversion, the true model subtracted: every point within 0.3 % of the axis's
    stiction (~0.02 mN m) of the true law at its speed, and the fitted law within 1 % RMS at the
    ramp speeds. What is left (measured up to 0.1 %): a count at a window's ends in the observer's
    speed term (~J g q / window) and the model evaluated on encoder angles (2000 counts a turn)
    smoothed at 8 Hz."""
    _, model, _, _ = design
    conversion, plan, experiments = ramps
    rng = np.random.default_rng(8)
    truth = perturbed_model(model, rng, synthetic_friction(rng))
    recordings = [
        synthetic_recording(
            truth,
            e.reference.theta,
            e.reference.dtheta,
            e.reference.ddtheta,
            conversion,
            name=e.name,
            metadata=dict(e.metadata),
            every=10,
        )
        for e in experiments
    ]
    points = friction_points(recordings, truth, conversion)
    for a in range(5):
        speed, torque, _ = points.of_axis(a)
        grid = np.zeros((speed.size, 5))
        grid[:, a] = speed
        exact = np.array([truth.friction.torque(w)[a] for w in grid])
        assert np.max(np.abs(torque - exact)) < 0.003 * truth.friction.stiction[a].mean(), (a, (torque - exact) * 1e3)
    estimate = fit_friction(points)
    speeds = np.array([*plan.speeds, *(-w for w in plan.speeds)])
    assert np.all(_relative_rms(estimate.law, truth.friction, speeds) < 0.01)
    with pytest.raises(DataError, match="not a ramp"):
        friction_points([dataclasses.replace(recordings[0], metadata={})], truth, conversion)
