"""Base parameters of the closed chain: the projected regressor against Pinocchio's inverse dynamics,
the pivoted-QR structure, the fit on synthetic recordings of a known robot, and bad data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from obr_pin.errors import DataError, FitError, InputError, ModelError
from obr_pin.experiment import EncoderConversion
from obr_pin.identification.base_parameters import (
    ExcitationDesign,
    FrictionShape,
    InertialPrior,
    excitation_experiments,
    fit_base_parameters,
    predict_torques,
    prepare_motion,
    relative_torque_error,
)
from obr_pin.identification.model import DynamicsModel
from obr_pin.identification.regressor import BaseParameterStructure, ClosedChainRegressor
from obr_pin.identification.trajectories import PathMargins
from obr_pin.sampling import random_thetas
from obr_pin.sim import as_built

from .synthetic import perturbed_model, synthetic_friction, synthetic_recording


def _states(robot, rng, count):
    thetas = random_thetas(robot, count, seed=rng)
    return thetas, rng.normal(0.0, 1.0, (count, 5)), rng.normal(0.0, 3.0, (count, 5))


@pytest.mark.parametrize("seed", [None, 4])
def test_projected_regressor_times_parameters_is_the_closed_chain_inverse_dynamics(design, seed) -> None:
    """G^T Y(q, G dtheta, G ddtheta + dG/dt dtheta) p (rotor columns carrying J_m / r^2) equals
    rnea in actuated coordinates with the rotors as armature, on the design robot and an as-built
    one (other kinematics, other inertias). Tolerance 1e-12 N m: rounding of ~150-term sums of
    torques below 1 N m."""
    params = design[0] if seed is None else as_built(seed=seed)
    robot = params.robot()
    regressor = ClosedChainRegressor(robot)
    model = DynamicsModel(robot, params.drive.gear_ratio, params.drive.rotor_inertia, None)
    p = regressor.parameters(model.robot.model, params.drive.rotor_inertia / params.drive.gear_ratio**2)
    rng = np.random.default_rng(11)
    for theta, dtheta, ddtheta in zip(*_states(robot, rng, 8), strict=True):
        np.testing.assert_allclose(
            regressor(theta, dtheta, ddtheta) @ p, model.inverse_dynamics(theta, dtheta, ddtheta), rtol=0, atol=1e-12
        )


def test_regressor_torques_drive_the_closed_chain_to_the_acceleration(design) -> None:
    """An independent route: the regressor's torques applied through pin.constraintDynamics
    (Robot.forward_dynamics, which keeps the loops closed by constraint forces) give back ddtheta.
    Tolerance 1e-8 rad/s^2: the proximal solver's accuracy (closed_loop checks 1e-8 relative)."""
    _, model, regressor, _ = design
    p = regressor.parameters(model.robot.model, model.rotor_inertia / model.gear_ratio**2)
    rng = np.random.default_rng(12)
    for theta, dtheta, ddtheta in zip(*_states(model.robot, rng, 4), strict=True):
        tau = regressor(theta, dtheta, ddtheta) @ p
        np.testing.assert_allclose(
            model.robot.forward_dynamics(theta, dtheta, tau, check_limits=False), ddtheta, atol=1e-8
        )


def test_structure_reproduces_the_torques_with_the_base_parameters(design) -> None:
    """beta = K p on the independent columns gives the same torques (1e-12 N m, rounding); the rank
    shows as a drop of |R_ii| by over 1e6 (a structural rank, not a numerical guess); the rotor
    columns merge with the inertias of the bodies turning about the same axes (no rotor is a base
    parameter of its own)."""
    _, model, regressor, structure = design
    assert structure.gap > 1e6
    assert 30 < structure.rank < regressor.size
    np.testing.assert_allclose(structure.combination[:, structure.independent], np.eye(structure.rank), atol=1e-12)
    p = regressor.parameters(model.robot.model, model.rotor_inertia / model.gear_ratio**2)
    beta = structure.combination @ p
    rng = np.random.default_rng(13)
    for theta, dtheta, ddtheta in zip(*_states(model.robot, rng, 6), strict=True):
        rows = regressor(theta, dtheta, ddtheta)
        np.testing.assert_allclose(rows[:, structure.independent] @ beta, rows @ p, rtol=0, atol=1e-12)
    assert len(structure.base_names()) == structure.rank
    rotors = [i for i, name in enumerate(regressor.names) if name.startswith("rotor")]
    for row in structure.combination:
        involved = np.flatnonzero(np.abs(row) > 1e-12)
        if set(involved) & set(rotors):
            assert len(involved) > 1  # a rotor always shares its base parameter with link inertias


def test_the_regressor_refuses_a_robot_with_armature(design) -> None:
    import obr_pin

    with pytest.raises(ModelError, match="armature"):
        ClosedChainRegressor(obr_pin.load(rotor_as_armature=True))


@pytest.fixture(scope="module")
def synthetic_fit(design):
    """A perturbed robot (masses +-5 %, centres of mass +-2 mm, rotors +-5 %, asymmetric friction)
    followed exactly along two exciting trajectories and a held-out one, torques with 0.05 mN m
    of white noise (the plant's fit residual is ~0.07 mN m)."""
    _, model, regressor, structure = design
    rng = np.random.default_rng(21)
    truth = perturbed_model(model, rng, synthetic_friction(rng))
    conversion = EncoderConversion(model.gear_ratio, model.robot.home)
    quick = dataclasses.replace(ExcitationDesign.quick(), period_s=8.0)
    experiments = excitation_experiments(
        model, conversion, regressor, structure, design=quick, fits=2, held_out=1, seed=3
    )
    recordings = [
        synthetic_recording(
            truth,
            e.reference.theta,
            e.reference.dtheta,
            e.reference.ddtheta,
            conversion,
            name=e.name,
            noise=5e-5,
            rng=rng,
        )
        for e in experiments
    ]
    data = prepare_motion(recordings[:2], conversion, regressor, structure, rotor_inertia=model.rotor_inertia)
    estimate = fit_base_parameters(
        data, conversion, regressor, structure, model, friction_shape=FrictionShape.of(truth.friction)
    )
    return truth, estimate, recordings, conversion, experiments


def test_fit_recovers_the_gravity_of_a_synthetic_robot(design, synthetic_fit) -> None:
    """The identified gravity over the workspace is within 1.5 mN m RMS per axis of the truth, far
    closer than the design's (the perturbation is worth ~10 mN m). The bound: the exciting motion
    covers +-20-30 deg per axis; outside it, gravity's base parameters extrapolate with the data's
    weak directions, which the prior keeps near the design."""
    _, model, _, _ = design
    truth, estimate, _, _, _ = synthetic_fit
    identified = estimate.dynamics(model.robot)
    poses = random_thetas(model.robot, 20, seed=5)
    error = np.array([identified.gravity_torque(p) - truth.gravity_torque(p) for p in poses])
    design_error = np.array([model.gravity_torque(p) - truth.gravity_torque(p) for p in poses])
    rms = np.sqrt(np.mean(error**2, axis=0))
    assert np.all(rms < 1.5e-3), rms
    assert np.all(rms < 0.5 * np.sqrt(np.mean(design_error**2, axis=0)))


def test_fit_predicts_held_out_torques_and_its_uncertainties_cover_the_truth(design, synthetic_fit) -> None:
    """Held-out motor torques within 1 % relative RMS (the design model is off by ~10-20 %);
    the base parameters the data decided (posterior std under half the prior's) lie within 4
    posterior standard deviations of the truth (a z-score bound: 55 parameters at 4 sigma leave a
    false alarm of ~0.3 %); the friction levels likewise within 4 sigma or 0.2 mN m."""
    _, model, regressor, structure = design
    truth, estimate, recordings, conversion, _ = synthetic_fit
    identified = estimate.dynamics(model.robot)
    error, per_axis = relative_torque_error([predict_torques(recordings[2], identified, conversion)])
    design_error, _ = relative_torque_error([predict_torques(recordings[2], model, conversion)])
    assert error < 0.01, per_axis
    assert design_error > 5 * error
    p_true = regressor.parameters(truth.robot.model, truth.rotor_inertia / truth.gear_ratio**2)
    beta_true = structure.combination @ p_true
    decided = estimate.identified_share() > 0.5
    assert decided.sum() >= 10
    z = (estimate.values - beta_true) / estimate.std
    assert np.all(np.abs(z[decided]) < 4.0), z[decided]
    f = truth.friction
    levels = np.column_stack(
        [f.coulomb[:, 0], f.stiction[:, 0] - f.coulomb[:, 0], f.viscous[:, 0] * f.saturation_speed,
         f.coulomb[:, 1], f.stiction[:, 1] - f.coulomb[:, 1], f.viscous[:, 1] * f.saturation_speed]
    )  # fmt: skip
    fitted = estimate.friction_levels.copy()
    fitted[:, [2, 5]] *= f.saturation_speed[:, None]
    sigma = estimate.friction_std.copy()
    sigma[:, [2, 5]] *= f.saturation_speed[:, None]
    assert np.all(np.abs(fitted - levels) < np.maximum(4 * sigma, 2e-4)), (fitted - levels) * 1e3


def test_the_rotor_and_link_inertias_split_but_their_sum_is_identified(design, synthetic_fit) -> None:
    """Only rotor + link inertia about an axis is identifiable; the estimate's mass matrix (which
    holds their sum) is within 5 % of the truth's on the diagonal at home (the exciting motion's
    accelerations of 1-5 rad/s^2 make inertia the least excited part, after gravity and friction)."""
    _, model, _, _ = design
    truth, estimate, _, _, _ = synthetic_fit
    identified = estimate.dynamics(model.robot)
    home = model.robot.home
    np.testing.assert_allclose(np.diag(identified.mass_matrix(home)), np.diag(truth.mass_matrix(home)), rtol=0.05)
    assert estimate.physical_violations() == []


def test_bad_data_gets_typed_errors(design, synthetic_fit) -> None:
    params, model, regressor, structure = design
    _, _, recordings, conversion, _ = synthetic_fit
    with pytest.raises(DataError, match="at least one recording"):
        fit_base_parameters([], conversion, regressor, structure, model)
    broken = dataclasses.replace(
        recordings[0], applied=np.where(np.arange(recordings[0].samples)[:, None] == 50, np.nan, recordings[0].applied)
    )
    with pytest.raises(DataError, match="NaN"):
        fit_base_parameters([broken], conversion, regressor, structure, model)
    partial = dataclasses.replace(recordings[0], metadata={"partial": "checkpoint: the run went on"})
    with pytest.raises(DataError, match="partial"):
        fit_base_parameters([partial], conversion, regressor, structure, model)
    with pytest.raises(DataError, match="usable samples"):
        fit_base_parameters([recordings[0].head(300)], conversion, regressor, structure, model)
    at_rest = dataclasses.replace(
        recordings[0], counts=np.repeat(recordings[0].counts[:1], recordings[0].samples, axis=0)
    )
    with pytest.raises(DataError, match="moving samples"):
        fit_base_parameters([at_rest], conversion, regressor, structure, model)
    with pytest.raises(InputError, match="DynamicsModel"):
        fit_base_parameters(recordings[:1], conversion, regressor, structure, params)
    with pytest.raises(DataError, match="no torque predictions"):
        relative_torque_error([])


def test_no_room_to_move_is_a_fit_error(design) -> None:
    """Margins that leave no safe motion: the protocol says so instead of planning a crash."""
    _, model, regressor, structure = design
    conversion = EncoderConversion(model.gear_ratio, model.robot.home)
    cramped = dataclasses.replace(ExcitationDesign.quick(), candidates=1, margins=PathMargins(slide=0.099))
    with pytest.raises(FitError, match="safe"):
        excitation_experiments(model, conversion, regressor, structure, design=cramped, fits=1, held_out=0)


def test_structure_of_random_states_is_seed_independent(design) -> None:
    """The base-parameter set is structural: another set of random states gives the same rank, and
    its combinations reproduce the torques as well (1e-12 N m, rounding)."""
    _, model, regressor, structure = design
    other = BaseParameterStructure.of(regressor, seed=7)
    assert other.rank == structure.rank
    p = regressor.parameters(model.robot.model, model.rotor_inertia / model.gear_ratio**2)
    rng = np.random.default_rng(14)
    for theta, dtheta, ddtheta in zip(*_states(model.robot, rng, 3), strict=True):
        rows = regressor(theta, dtheta, ddtheta)
        np.testing.assert_allclose(rows[:, other.independent] @ (other.combination @ p), rows @ p, atol=1e-12)


@pytest.mark.parametrize(
    "options",
    [{"mass": 0.0}, {"com": -0.003}, {"inertia": float("inf")}, {"friction": True}, {"samples": 5}, {"seed": -1}],
)
def test_a_malformed_prior_is_refused(options) -> None:
    """A zero tolerance would not be a certainty but no prior at all (the fit takes the prior's
    pseudo-inverse), so it is refused with the rest."""
    with pytest.raises(InputError, match="InertialPrior"):
        InertialPrior(**options)


def test_a_broad_rotational_tolerance_draws_no_negative_inertia(design) -> None:
    """A tolerance of 60 % draws scales below zero (1 + 0.6 n, n < -1.7) in 400 draws: kept as
    scales' magnitudes, the prior's covariance is finite and positive semi-definite."""
    _, model, regressor, _ = design
    _, covariance = InertialPrior(inertia=0.6).parameter_covariance(regressor, model)
    assert np.all(np.isfinite(covariance))
    assert np.linalg.eigvalsh(covariance).min() > -1e-12 * np.abs(covariance).max()
