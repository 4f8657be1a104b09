"""The compiled fast paths against the per-call reference, at 1000 seeded states each.

Fast: closed-form completion + one Newton step (obr_pin.completion), the compiled G, (dG/dt) dtheta,
M, h, G and tau (obr_pin.closed_loop.compiled), the needle Jacobian, the batch form.
Reference: the Newton projection (ClosedLoopModel.project), ClosedLoopModel's per-call dynamics,
finite differences of G along the motion for dG/dt, finite differences of the tip for its Jacobian.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import pinned_ur5, sample_thetas

import obr_pin
from obr_pin.closed_loop import ActuatedTerms, CompiledClosure

STATES = 1000


@pytest.fixture(scope="module")
def states(robot: obr_pin.Robot) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(2024)
    thetas = sample_thetas(robot, rng, STATES)
    return [(t, rng.uniform(-2.0, 2.0, 5), rng.uniform(-20.0, 20.0, 5)) for t in thetas]


def test_closed_form_completion_agrees_with_the_newton_projection(robot: obr_pin.Robot, states) -> None:
    steps_before, fallbacks_before = robot._completion.compiled.steps, robot._completion.fallbacks
    for theta, _, _ in states:
        fast = robot.complete(theta)
        # both close the loops to 1e-13 (m, rad); the passive block's conditioning (|R_ii| ratios
        # ~1e-2) turns that into at most ~1e-11 between two closed configurations of one branch
        assert np.max(np.abs(robot.loop.residual(fast))) <= 1e-13
        np.testing.assert_allclose(fast, robot._completion.reference(theta), atol=1e-10, rtol=0)
    # the closed forms are exact: no Newton step was needed, nothing fell back to the projection
    assert robot._completion.compiled.steps == steps_before
    assert robot._completion.fallbacks == fallbacks_before


def test_closed_form_completion_with_a_mounting_offset(offset_robot: obr_pin.Robot) -> None:
    # erratum K6: the offset's closed form (a tilted needle on the syringe) is exact as well
    rng = np.random.default_rng(5)
    for theta in sample_thetas(offset_robot, rng, 200):
        fast = offset_robot.complete(theta)
        assert np.max(np.abs(offset_robot.loop.residual(fast))) <= 1e-13
        np.testing.assert_allclose(fast, offset_robot._completion.reference(theta), atol=1e-10, rtol=0)
    assert offset_robot._completion.compiled.steps == 0 and offset_robot._completion.fallbacks == 0


def test_one_newton_step_closes_a_perturbed_seed(robot: obr_pin.Robot) -> None:
    """The polish: from 1e-5 off the manifold, one step leaves ~1e-10 (quadratic), two ~1e-16."""
    compiled = CompiledClosure(robot.loop, tolerance=1e-13)
    rng = np.random.default_rng(6)
    for theta in sample_thetas(robot, rng, 50):
        q = robot.complete(theta)
        q[robot.loop.passive] += rng.normal(0.0, 1e-5, robot.loop.passive.size)
        before = np.max(np.abs(robot.loop.residual(q)))
        after = compiled.polish(q, max_steps=1)
        assert after <= 1e3 * before**2  # Newton: the residual squares (constant ~ curvature / slope)
        assert compiled.polish(q, max_steps=1) <= 1e-13


def test_dynamics_in_one_call_agree_with_the_per_call_reference(robot: obr_pin.Robot, states) -> None:
    out = obr_pin.robot.Dynamics.empty(5)
    for theta, dtheta, ddtheta in states:
        q = robot.complete(theta)
        terms = robot.dynamics(theta, dtheta, out=out)
        assert terms is out
        # rounding of 15x15 products of entries ~1e-2 kg m^2 and torques ~1 N m: 1e-12 is 1e3 x eps
        np.testing.assert_allclose(terms.M, robot.loop.mass_matrix(q), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(terms.h, robot.loop.nonlinear_effects(q, dtheta), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(terms.G, robot.loop.gravity(q), rtol=1e-10, atol=1e-12)
        tau = robot.inverse_dynamics(theta, dtheta, ddtheta)
        np.testing.assert_allclose(tau, robot.loop.inverse_dynamics(q, dtheta, ddtheta), rtol=1e-10, atol=1e-11)
        np.testing.assert_array_equal(terms.M, terms.M.T)


def test_compiled_basis_and_bias_against_the_reference_and_finite_differences(robot: obr_pin.Robot, states) -> None:
    compiled = CompiledClosure(robot.loop)
    step = 1e-6  # central differences: truncation ~h^2 |G'''| ~1e-12, rounding ~1e-16 / h = 1e-10
    for theta, dtheta, _ in states:
        q = robot.complete(theta)
        assert compiled.polish(q.copy(), max_steps=0) <= 1e-12
        np.testing.assert_allclose(compiled.basis, robot.loop.actuated_basis(q), atol=1e-12, rtol=0)
        compiled.polish(q, max_steps=0)
        compiled.terms(q, dtheta, out=ActuatedTerms.empty(5))
        plus = robot.loop.actuated_basis(robot.complete(theta + step * dtheta, check_limits=False))
        minus = robot.loop.actuated_basis(robot.complete(theta - step * dtheta, check_limits=False))
        finite_difference = (plus - minus) / (2 * step) @ dtheta
        np.testing.assert_allclose(compiled.bias, finite_difference, atol=1e-7, rtol=0)


def test_needle_jacobian_against_finite_differences(robot: obr_pin.Robot, states) -> None:
    step = 1e-6  # tip ~0.4 m: rounding 1e-16 x 0.4 / 1e-6 ~ 4e-11, truncation ~1e-12
    for theta, _, _ in states[:300]:
        tip_jacobian, direction_jacobian = robot.needle_jacobian(theta)
        for axis in range(5):
            e = np.zeros(5)
            e[axis] = step
            tip = robot.needle_tip(theta + e, check_limits=False) - robot.needle_tip(theta - e, check_limits=False)
            direction = robot.needle_direction(theta + e, check_limits=False) - robot.needle_direction(
                theta - e, check_limits=False
            )
            np.testing.assert_allclose(tip_jacobian[:, axis], tip / (2 * step), atol=1e-8)
            np.testing.assert_allclose(direction_jacobian[:, axis], direction / (2 * step), atol=1e-8)


def test_needle_jacobian_against_pinocchio_frame_jacobian(robot: obr_pin.Robot, states) -> None:
    for theta, _, _ in states:
        q = robot.complete(theta)
        data = robot.model.createData()
        pin.computeJointJacobians(robot.model, data, q)
        pin.updateFramePlacements(robot.model, data)
        frame = robot.model.getFrameId("needle_tip")
        jacobian = pin.getFrameJacobian(robot.model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        basis = robot.loop.actuated_basis(q)
        direction = data.oMf[frame].rotation[:, 2]
        tip_jacobian, direction_jacobian = robot.needle_jacobian(theta)
        np.testing.assert_allclose(tip_jacobian, jacobian[:3] @ basis, atol=1e-12)
        np.testing.assert_allclose(direction_jacobian, -pin.skew(direction) @ jacobian[3:] @ basis, atol=1e-12)


def test_batch_form_equals_single_calls(robot: obr_pin.Robot, states) -> None:
    thetas = np.array([s[0] for s in states[:200]])
    dthetas = np.array([s[1] for s in states[:200]])
    batch = robot.dynamics_batch(thetas, dthetas)
    for i in range(len(thetas)):
        single = robot.dynamics(thetas[i], dthetas[i])
        np.testing.assert_array_equal(batch.M[i], single.M)  # the same arithmetic, bit for bit
        np.testing.assert_array_equal(batch.h[i], single.h)
        np.testing.assert_array_equal(batch.G[i], single.G)


def test_one_stage_builds_use_the_same_fast_path() -> None:
    for build in ("front", "back"):
        stage = obr_pin.load(build=build)
        rng = np.random.default_rng(8)
        for theta in sample_thetas(stage, rng, 50):
            q = stage.complete(theta)
            dtheta = rng.normal(size=theta.size)
            np.testing.assert_allclose(stage.mass_matrix(theta), stage.loop.mass_matrix(q), rtol=1e-10, atol=1e-15)
            np.testing.assert_allclose(
                stage.nonlinear_effects(theta, dtheta), stage.loop.nonlinear_effects(q, dtheta), atol=1e-12
            )


def test_compiled_closure_on_a_ur5_pinned_to_a_point() -> None:
    """The fast path is generic: a UR5 whose tool flange is held at a point (the wrist actuated, the
    arm passive, as in test_closed_loop.py), compared with the reference methods."""
    loop, q0 = pinned_ur5()
    compiled = CompiledClosure(loop, tolerance=1e-12)
    rng = np.random.default_rng(9)
    for _ in range(50):
        start = q0.copy()
        start[3:] += rng.normal(0.0, 0.2, 3)
        q = loop.project(start)
        assert compiled.polish(q.copy(), max_steps=0) <= 1e-12
        np.testing.assert_allclose(compiled.basis, loop.actuated_basis(q), atol=1e-10)
        dtheta = rng.normal(size=3)
        compiled.polish(q, max_steps=0)
        terms = compiled.terms(q, dtheta)
        np.testing.assert_allclose(terms.M, loop.mass_matrix(q), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(terms.h, loop.nonlinear_effects(q, dtheta), rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(terms.G, loop.gravity(q), rtol=1e-9, atol=1e-10)
