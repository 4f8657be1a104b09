"""The native shim (obr_pin.closed_loop.native) against the Pinocchio binding, and the fused kernels
that call it against the binding form of the same paths.

Tolerances: the shim compiles the same Pinocchio templates as the wheel, so single algorithms agree
to rounding (1e-12 relative; the constraint dynamics 1e-9 of their largest entry, see there); the
fused paths add the kernels' own rounding (1e-10 relative on M, h, G, tau at speeds of 2 rad/s and
accelerations of 20 rad/s^2). Where CI demands the shim (``OBR_PIN_REQUIRE_NATIVE=1``) a missing
one fails the suite instead of skipping these tests.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from conftest import pinned_ur5, sample_thetas

import obr_pin
from obr_pin.closed_loop import ClosedLoopModel, CompiledClosure, native, native_model
from obr_pin.errors import InputError, JointLimitError, ModelError, SingularityError
from obr_pin.sim import as_built

REQUIRED = os.environ.get("OBR_PIN_REQUIRE_NATIVE") == "1"
needs_shim = pytest.mark.skipif(
    not REQUIRED and not native.available(), reason=f"native shim unavailable: {native.unavailable_reason()}"
)


def test_the_shim_is_there_where_ci_requires_it() -> None:
    if not REQUIRED:
        pytest.skip("OBR_PIN_REQUIRE_NATIVE is not set")
    assert native.available(), native.unavailable_reason()


@needs_shim
@pytest.mark.parametrize("which", ["nominal", "as_built"])
def test_every_algorithm_of_the_shim_equals_the_binding(which: str) -> None:
    robot = obr_pin.load() if which == "nominal" else as_built(seed=3).robot()
    model, constraints = robot.model, robot.constraint_models
    shim = native_model.NativeModel(model, constraints)
    data = model.createData()
    models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    for c in constraints:
        models.append(c)
        datas.append(c.createData())
    pin.initConstraintDynamics(model, data, models, datas)
    settings = pin.ProximalSettings(1e-12, 1e-8, 2)
    rng = np.random.default_rng(11)
    for theta in sample_thetas(robot, rng, 100):
        q = robot.complete(theta)
        v, a, tau = rng.normal(size=(3, model.nv))
        native.all_terms(shim.handle, q, v)
        pin.computeAllTerms(model, data, q, v)
        for mine, theirs in ((shim.M, data.M), (shim.nle, data.nle), (shim.g, data.g), (shim.J, data.J)):
            np.testing.assert_allclose(mine, theirs, rtol=1e-12, atol=1e-12)
        native.crba(shim.handle, q)
        np.testing.assert_allclose(shim.M, pin.crba(model, data, q), rtol=1e-12, atol=1e-12)
        native.velocity_terms(shim.handle, q, v)
        pin.computeAllTerms(model, data, q, v)
        np.testing.assert_allclose(shim.tau, data.nle, rtol=1e-12, atol=1e-12)
        for j in range(model.njoints):
            np.testing.assert_allclose(shim.accelerations[j], data.a[j].vector, rtol=1e-12, atol=1e-12)
        native.rnea(shim.handle, q, v, a)
        np.testing.assert_allclose(shim.tau, pin.rnea(model, data, q, v, a), rtol=1e-12, atol=1e-12)
        native.constraint_dynamics(shim.handle, q, v, tau)
        expected = pin.constraintDynamics(model, data, q, v, tau, models, datas, settings)
        # the proximal solve of the loops' redundant rows amplifies rounding (the needle slide's most:
        # seen 2.6e-10 of the largest entry at open loops and random torques)
        np.testing.assert_allclose(shim.ddq, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
        native.constraints_jacobian(shim.handle)
        np.testing.assert_allclose(
            shim.constraint_jacobian, pin.getConstraintsJacobian(model, data, models, datas), atol=1e-12
        )
        for i in range(len(datas)):
            np.testing.assert_allclose(shim.placement_errors[i], datas[i].contact_placement_error.vector, atol=1e-12)


@needs_shim
def test_the_compiled_closure_gives_the_same_numbers_natively_and_through_the_binding() -> None:
    """Generic (a UR5 pinned at its tool) and OBR's loops: polish, G, and M_a, h_a, g_a, tau_a."""
    robot = obr_pin.load()
    ur5, q0 = pinned_ur5()
    rng = np.random.default_rng(5)
    cases = [(robot.loop, [robot.complete(t) for t in sample_thetas(robot, rng, 200)])]
    starts = [q0 + np.r_[0, 0, 0, rng.normal(0.0, 0.2, 3)] for _ in range(50)]
    cases.append((ur5, [ur5.project(s) for s in starts]))
    for loop, configurations in cases:
        fast, slow = CompiledClosure(loop, use_native=True), CompiledClosure(loop, use_native=False)
        assert fast.native and not slow.native
        na = loop.actuated.size
        for q in configurations:
            dtheta, ddtheta = rng.uniform(-2, 2, na), rng.uniform(-20, 20, na)
            assert fast.polish(q.copy(), max_steps=0) <= 1e-12 and slow.polish(q.copy(), max_steps=0) <= 1e-12
            np.testing.assert_allclose(fast.basis, slow.basis, rtol=1e-12, atol=1e-12)
            mine, theirs = np.zeros(na), np.zeros(na)
            a = fast.terms(q, dtheta, ddtheta=ddtheta, torque=mine)
            b = slow.terms(q, dtheta, ddtheta=ddtheta, torque=theirs)
            for x, y in ((a.M, b.M), (a.h, b.h), (a.G, b.G), (mine, theirs)):
                np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10)


@needs_shim
def test_the_fused_robot_paths_equal_the_binding_form(monkeypatch: pytest.MonkeyPatch) -> None:
    """dynamics, inverse_dynamics, dynamics_batch and complete with the shim (fused kernels) and
    without it (OBR_PIN_NATIVE=0 when the robot is built), at 300 seeded states."""
    fast = obr_pin.load()
    monkeypatch.setenv(native.SWITCH, "0")
    slow = obr_pin.load()
    monkeypatch.delenv(native.SWITCH)
    assert fast.native and not slow.native
    rng = np.random.default_rng(7)
    thetas = np.array(sample_thetas(fast, rng, 300))
    dthetas, ddthetas = rng.uniform(-2, 2, thetas.shape), rng.uniform(-20, 20, thetas.shape)
    a, b = fast.dynamics_batch(thetas, dthetas), slow.dynamics_batch(thetas, dthetas)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10)
    others = np.array(sample_thetas(fast, rng, 100))  # new poses for the needle Jacobian (no cached completion)
    for theta, dtheta, ddtheta, other in zip(thetas[:100], dthetas, ddthetas, others, strict=False):
        np.testing.assert_array_equal(fast.complete(theta), slow.complete(theta))
        for x, y in zip(fast.dynamics(theta, dtheta), slow.dynamics(theta, dtheta), strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(
            fast.inverse_dynamics(theta, dtheta, ddtheta), slow.inverse_dynamics(theta, dtheta, ddtheta), rtol=1e-10,
            atol=1e-10,
        )  # fmt: skip
        for x, y in zip(fast.needle_jacobian(other), slow.needle_jacobian(other), strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)


@needs_shim
def test_the_shim_follows_edits_of_the_model_in_place() -> None:
    """An identification rewrites inertias and the armature of a built robot's model: the native
    results follow them as the binding's do (1e-10 relative, the fused paths' rounding)."""
    robot = obr_pin.load()
    theta, dtheta = robot.home + 0.05, np.full(5, 0.7)
    before = robot.dynamics(theta, dtheta)
    model = robot.model
    joint = model.getJointId(robot.axes[1])
    model.inertias[joint] = pin.Inertia(
        model.inertias[joint].mass * 1.7, model.inertias[joint].lever + 0.01, model.inertias[joint].inertia * 1.3
    )
    armature = model.armature.copy()
    armature[robot.loop.actuated] *= 2.0
    model.armature = armature
    after = robot.dynamics(theta, dtheta)
    reference = CompiledClosure(robot.loop, use_native=False)
    q = robot.complete(theta)
    reference.polish(q.copy(), max_steps=0)
    expected = reference.terms(q, dtheta)
    for x, y in zip(after, expected, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
    assert not np.allclose(after.M, before.M)


@needs_shim
def test_a_batch_hands_the_states_off_the_usual_path_to_the_python_path() -> None:
    """A state past a limit or at a singularity in the middle of a batch raises the Python path's
    typed error naming its row; the states before it were computed by the fused loop."""
    robot = obr_pin.load()
    rng = np.random.default_rng(3)
    thetas = np.array(sample_thetas(robot, rng, 20))
    dthetas = np.zeros_like(thetas)
    beyond = thetas.copy()
    beyond[12, 0] = robot.limits.theta_upper[0] + 0.1
    with pytest.raises(JointLimitError, match="state 12"):
        robot.dynamics_batch(beyond, dthetas)
    singular = thetas.copy()
    singular[5, 1] = singular[5, 0]  # the front rhombus folded flat: opening 0
    with pytest.raises(SingularityError, match="state 5"):
        robot.dynamics_batch(singular, dthetas)
    # unchecked, the state past the axis limit is computed (the fused loop hands it over, the Python path takes it)
    unchecked = robot.dynamics_batch(beyond, dthetas, check_limits=False)
    np.testing.assert_allclose(unchecked.M[12], robot.mass_matrix(beyond[12], check_limits=False), rtol=1e-12)


@needs_shim
def test_models_the_shim_cannot_hold_are_refused_or_fall_back() -> None:
    model = pin.buildSampleModelHumanoidRandom()  # a free flyer and spherical joints
    with pytest.raises(ModelError, match="1-DOF revolute and prismatic"):
        native_model.NativeModel(model)
    assert native_model.native_model(model) is None
    loop = ClosedLoopModel(model, [], actuated=list(range(model.nv)))
    assert not CompiledClosure(loop).native
    with pytest.raises(ModelError, match="cannot run this model"):
        CompiledClosure(loop, use_native=True)


@needs_shim
def test_a_native_model_is_freed_with_its_last_user() -> None:
    """The views' owner refers to nothing that refers back: dropping a robot frees its shim (no
    reference cycle through numpy arrays, which the cycle collector does not track)."""
    import gc

    gc.collect()
    before = native_model.live_models()
    robot = obr_pin.load()
    assert native_model.live_models() > before
    del robot
    gc.collect()
    assert native_model.live_models() == before


@needs_shim
def test_bad_proximal_settings_are_typed_errors() -> None:
    robot = obr_pin.load()
    for proximal in ((1e-12, -1.0, 2), (0.0, 1e-8, 2), (1e-12, 1e-8, 0), (1e-12, 1e-8)):
        with pytest.raises(InputError, match="proximal"):
            native_model.NativeModel(robot.model, robot.constraint_models, proximal=proximal)  # type: ignore[arg-type]


@needs_shim
def test_a_refused_model_says_why() -> None:
    model = pin.buildSampleModelHumanoidRandom()
    assert native_model.native_model(model) is None
    assert native_model.last_refusal is not None and "revolute and prismatic" in native_model.last_refusal
    loop = ClosedLoopModel(model, [], actuated=list(range(model.nv)))
    with pytest.raises(ModelError, match="revolute and prismatic"):
        CompiledClosure(loop, use_native=True)


def test_a_pickled_robot_keeps_its_edited_armature_and_gravity() -> None:
    import pickle

    robot = obr_pin.load()
    armature = robot.model.armature.copy()
    armature[robot.loop.actuated] = 0.5
    robot.model.armature = armature
    robot.model.gravity = pin.Motion(np.array([0.0, 0.0, -9.7, 0.0, 0.0, 0.0]))
    copy = pickle.loads(pickle.dumps(robot))
    np.testing.assert_array_equal(copy.model.armature, armature)
    np.testing.assert_array_equal(copy.model.gravity.vector, robot.model.gravity.vector)
    theta = robot.home + 0.02
    np.testing.assert_allclose(copy.mass_matrix(theta), robot.mass_matrix(theta), rtol=1e-12)


def test_the_switch_turns_the_shim_off(monkeypatch: pytest.MonkeyPatch) -> None:
    for value in ("0", "off", "False"):
        monkeypatch.setenv(native.SWITCH, value)
        assert not native.available()
        assert native.unavailable_reason() == f"disabled by {native.SWITCH}={value}"
    assert not obr_pin.load().native


def test_the_build_says_what_is_missing(tmp_path) -> None:
    """The rebuild command (README) without a compiler: a clear message and exit status 1."""
    done = subprocess.run(
        [sys.executable, "-m", "obr_pin.closed_loop._shim.build", "--output", str(tmp_path / "x.so"), "--compiler",
         "no-such-compiler"], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 1 and "no C++ compiler 'no-such-compiler'" in done.stderr
