"""OBR on Pinocchio: the model, its loop closures, and kinematics in the thesis coordinates.

:func:`load` builds a :class:`Robot` from the xacro description. The actuated coordinates are the
thesis angles theta = (theta1..theta5) [rad] of eqs. 12-13; every passive joint (rhombus vertices,
gimbals, needle slide and roll) follows from :meth:`Robot.complete`.

``Robot`` is a facade: the index bookkeeping is :mod:`obr_pin.layout`, the limit rule
:mod:`obr_pin.limits`, the completion :mod:`obr_pin.completion`, the inverse kinematics
:mod:`obr_pin.ik`, the dynamics :mod:`obr_pin.dynamics`, the generic closed-chain machinery
:mod:`obr_pin.closed_loop`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin import description, presets
from obr_pin._completion_kernels import needle_jacobians
from obr_pin.closed_loop import ClosedLoopModel, constraint_from_frames
from obr_pin.closed_loop.compiled import ActuatedTerms
from obr_pin.completion import Completed, Completion
from obr_pin.dynamics import RobotDynamics
from obr_pin.errors import ModelError, ParameterError
from obr_pin.ik import InverseKinematics
from obr_pin.layout import Layout
from obr_pin.limits import Limits
from obr_pin.parameters import ObrParameters
from obr_pin.validation import finite_vector, flag

__all__ = ["GRAVITY", "HOME_DEG", "LOOPS", "Dynamics", "Robot", "load"]

FloatArray = npt.NDArray[np.float64]

#: Gravity in {B} [m/s^2]: the rhombus planes are vertical with y up (thesis eqs. 31, 38).
GRAVITY = np.array([0.0, -9.81, 0.0])
#: Home pose [deg]: both rhombi hanging square below their pivots (SABiR's home, thesis ch. IV).
HOME_DEG = np.array([225.0, 315.0, 0.0, 225.0, 315.0])
#: The loop cuts: (frame on one side, frame on the other, constraint type).
LOOPS = (
    ("front_cut_a", "front_cut_b", pin.ContactType.CONTACT_3D),
    ("back_cut_a", "back_cut_b", pin.ContactType.CONTACT_3D),
    ("needle_cut_a", "needle_cut_b", pin.ContactType.CONTACT_6D),
)
_BUILDS = ("full", "front", "back")
#: M, h and G of :meth:`Robot.dynamics` (M [kg m^2], h and G [N m, link side]).
Dynamics = ActuatedTerms


def load(
    preset: str = "obr", *, rotor_as_armature: bool = True, calibration: object = None, **overrides: object
) -> Robot:
    """Build OBR from ``urdf/obr.urdf.xacro``.

    Args:
        preset: ``"obr"`` (the xacro defaults) or ``"sabir"`` (the predecessor's geometry).
        rotor_as_armature: put each motor's rotor inertia, reflected through the gear ratio
            (J_m / r^2), on its actuated joint as armature; a plant with the motors as separate
            bodies behind compliant tendons needs ``False``.
        calibration: a calibration file's path or a ``Calibration``: its stage transform, needle
            offset, limits and gear ratios (:mod:`obr_pin.calibrated`), applied after the preset.
        **overrides: xacro arguments by name, SI units, applied after the preset and the
            calibration; for example ``l_f=0.25`` or ``build="front"`` (one stage alone, end
            masses lumped). See ``obr_pin.description.describe()`` for the list with provenance.

    Raises:
        ParameterError: unknown preset or parameter, a value out of its physical range, or a model
            whose inertias are not finite (densities so large that masses overflow).
        DataError: a calibration that cannot be read.
    """
    if not isinstance(rotor_as_armature, bool):
        raise ParameterError(
            f"rotor_as_armature must be True or False, not {rotor_as_armature!r}", argument="rotor_as_armature"
        )
    if not isinstance(preset, str):
        raise ParameterError(f"preset must be a preset name (str), not {preset!r}", argument="preset")
    if calibration is not None:
        from obr_pin.calibrated import load_arguments as calibrated_arguments

        overrides = {**calibrated_arguments(calibration), **overrides}
    arguments = description.resolve_arguments({**presets.preset_overrides(preset), **overrides})
    return Robot(
        description.expand(arguments),
        ObrParameters.from_arguments(arguments),
        build=arguments["build"],
        rotor_as_armature=rotor_as_armature,
    )


class Robot(RobotDynamics):
    """OBR as a Pinocchio model with its loop closures, in the thesis actuated coordinates.

    Args:
        urdf: the expanded URDF text; params: its thesis symbols.
        build: ``"full"``, ``"front"`` or ``"back"`` (must match the URDF).
        rotor_as_armature: see :func:`load`.

    Attributes:
        model, data: the cut-tree ``pin.Model`` (gravity along -y of {B}, rotor inertias as
            armature on the actuated joints) and a ``pin.Data`` for the user's own calls.
        visual_model, collision_model: ``pin.GeometryModel`` s from the URDF primitives.
        constraint_models: the loop closures (``pin.RigidConstraintModel``), one per cut.
        params: the thesis symbols in SI (:class:`~obr_pin.parameters.ObrParameters`).
        urdf: the expanded URDF text.
        build: ``"full"``, ``"front"`` or ``"back"``.
        axes: names of the actuated joints present (``theta1``..``theta5`` for the full robot).
        layout: joint and frame indices (:class:`~obr_pin.layout.Layout`).
        loop: the generic :class:`~obr_pin.closed_loop.ClosedLoopModel` behind it (the per-call
            reference implementation).

    A Robot owns Pinocchio data and work buffers for its fast paths: it is not thread-safe; use one
    per thread (``obr_pin.load`` again, or ``Robot(robot.urdf, robot.params, build=...)``).
    """

    def __init__(
        self, urdf: str, params: ObrParameters, *, build: str = "full", rotor_as_armature: bool = True
    ) -> None:
        if not isinstance(build, str) or build not in _BUILDS:
            raise ParameterError(f"build must be one of {_BUILDS}, not {build!r}", argument="build")
        if not isinstance(rotor_as_armature, bool):
            raise ParameterError(
                f"rotor_as_armature must be True or False, not {rotor_as_armature!r}", argument="rotor_as_armature"
            )
        if not isinstance(params, ObrParameters):
            raise ParameterError(f"params must be ObrParameters, not {type(params).__name__}", argument="params")
        self.urdf = urdf
        self.params = params
        self.build = build
        try:
            self.model = pin.buildModelFromXML(urdf)
        except (RuntimeError, ValueError, TypeError) as error:
            raise ModelError(f"the URDF does not build a Pinocchio model: {error}") from None
        self.model.gravity = pin.Motion(np.concatenate([GRAVITY, np.zeros(3)]))
        self.layout = Layout.of(self.model, params, build)
        expected = {"full": 5, "front": 2, "back": 3}[build]
        if len(self.layout.axes) != expected:
            raise ModelError(f"build={build!r} needs {expected} actuated axes, the URDF has {self.layout.axes}")
        self.axes = self.layout.axes
        self._axis_numbers = self.layout.axis_numbers
        self._v_axes = self.layout.v_axes
        self.rotor_as_armature = rotor_as_armature
        if rotor_as_armature:
            armature = np.array(self.model.armature)
            armature[self._v_axes] = params.armature[self._axis_numbers]
            self.model.armature = armature
        inertias = [self.model.inertias[j] for j in range(self.model.njoints)]
        if not all(np.isfinite(i.mass) and np.all(np.isfinite(i.inertia)) for i in inertias) or not np.all(
            np.isfinite(self.model.armature)
        ):
            raise ParameterError("the model's masses or inertias are not finite: a density or size is too large")
        self.data = self.model.createData()
        self.visual_model = pin.buildGeomFromUrdfString(self.model, urdf, pin.GeometryType.VISUAL)
        self.collision_model = pin.buildGeomFromUrdfString(self.model, urdf, pin.GeometryType.COLLISION)
        self.constraint_models = [
            constraint_from_frames(self.model, a, b, kind, name=a.removesuffix("_cut_a"))
            for a, b, kind in LOOPS
            if self.model.existFrame(a)
        ]
        self.loop = ClosedLoopModel(self.model, self.constraint_models, self._v_axes)
        self._completion = Completion(self.model, params, self.layout, self.loop)
        self._ik = InverseKinematics(self) if build == "full" else None
        self._jacobians = (np.zeros((3, len(self.axes))), np.zeros((3, len(self.axes))))
        self._init_dynamics()

    def __reduce__(self) -> tuple[object, ...]:
        """Pickles as its recipe (URDF, parameters, build) plus the model's inertias, armature and
        gravity, so a robot whose bodies were changed after loading (a simulated as-built robot, an
        identified armature) travels to workers intact."""
        inertias = [self.model.inertias[j] for j in range(self.model.njoints)]
        physics = (inertias, self.model.armature.copy(), self.model.gravity.vector.copy())
        return (_rebuild, (self.urdf, self.params, self.build, self.rotor_as_armature, physics))

    # ------------------------------------------------------------------ helpers
    def _require_full(self, what: str) -> None:
        if self.build != "full":
            raise ModelError(f"{what} needs the full robot; this model is build={self.build!r}")

    def _complete(self, theta: npt.ArrayLike, check_limits: object) -> Completed:
        return self._completion.complete(theta, flag(check_limits, "check_limits"))

    @property
    def home(self) -> FloatArray:
        """Home pose of the actuated joints present [rad] (225, 315, 0, 225, 315 deg)."""
        return np.deg2rad(HOME_DEG)[self._axis_numbers]

    @property
    def theta_lower(self) -> FloatArray:
        """Lower mechanical limits of the actuated joints present [rad]."""
        return self.params.theta_lower[self._axis_numbers]

    @property
    def theta_upper(self) -> FloatArray:
        """Upper mechanical limits of the actuated joints present [rad]."""
        return self.params.theta_upper[self._axis_numbers]

    @property
    def native(self) -> bool:
        """Whether this robot's compiled paths call Pinocchio in the native shim (else through the
        binding: the same numbers, slower; ``obr_pin.closed_loop.native.unavailable_reason()``)."""
        return self._completion.compiled.native

    @property
    def limits(self) -> Limits:
        """The mechanical limits (:class:`~obr_pin.limits.Limits`): the one rule every check uses."""
        return self.layout.limits

    def theta_from_q(self, q: npt.ArrayLike) -> FloatArray:
        """The actuated coordinates theta [rad] of a full configuration q (nq,)."""
        q = finite_vector(q, self.model.nq, "q")
        return q[self._v_axes].copy()

    # ------------------------------------------------------------------ completion and forward kinematics
    def complete(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """The full configuration q (nq,) with every loop closed, for actuated theta [rad].

        Closed forms (thesis eqs. 12-17, corrected) then at most one Newton step on Pinocchio's own
        residual (:mod:`obr_pin.completion`): the closure residual is at most 1e-13 (m, rad), on the
        robot's assembly mode (parallelogram rhombi, syringe pointing to the front gimbal).

        Raises:
            InputError: theta has the wrong shape or is not finite; check_limits not a bool.
            SingularityError: a rhombus is fully extended or folded.
            JointLimitError: theta, a rhombus opening or a gimbal is beyond its limit (only when
                ``check_limits``); ``axis``, ``value``, ``lower``, ``upper`` say which and where.
            NeedleDisengagedError: the needle would leave the front gimbal (always checked).
        """
        return self._complete(theta, check_limits).q.copy()

    def stage_points(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> tuple[FloatArray, FloatArray]:
        """(p_f, p_b): front and back end-effectors (gimbal centres) in {B} [m] (thesis eqs. 12-15)."""
        completed = self._complete(theta, check_limits)
        if self.build != "full":
            present = completed.p_f if self.build == "front" else completed.p_b
            raise ModelError(
                f"stage_points needs the full robot; use end_effector() on build={self.build!r} ({present})"
            )
        return completed.p_f.copy(), completed.p_b.copy()

    def end_effector(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """The end-effector of a one-stage build in its base frame ({F} for front, {B} for back) [m]."""
        completed = self._complete(theta, check_limits)
        if self.build == "full":
            raise ModelError("end_effector() is for one-stage builds; use stage_points() on the full robot")
        return (completed.p_f if self.build == "front" else completed.p_b).copy()

    def needle_tip(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """Needle tip p_n in {B} [m] (thesis eqs. 16-17 on the closed Pinocchio model)."""
        self._require_full("needle_tip")
        return self._complete(theta, check_limits).tip.copy()

    def needle_direction(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """Unit needle direction r_n in {B}, from hub to tip [-]."""
        self._require_full("needle_direction")
        return self._complete(theta, check_limits).direction.copy()

    def needle_jacobian(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> tuple[FloatArray, FloatArray]:
        """Jacobians of the tip position (3, 5) [m/rad] and of the unit direction (3, 5) [1/rad] w.r.t. theta.

        Computed on the constraint manifold: dq = G dtheta with G the actuated basis, from one
        ``pin.computeJointJacobians`` (the completion's) and a compiled product
        (``tests/test_fast_paths.py`` checks it against finite differences and the per-call route).

        Raises:
            SingularityError: the passive joints are not determined by theta.
        """
        self._require_full("needle_jacobian")
        completed = self._completion.complete(theta, flag(check_limits, "check_limits"), with_basis=True)
        tip, direction = self._needle_jacobian_at(completed)
        return tip.copy(), direction.copy()

    def _needle_jacobian_at(self, completed: Completed) -> tuple[FloatArray, FloatArray]:
        """The needle Jacobians at a completion (into the robot's buffers)."""
        self._completion.closed(completed.q)
        compiled = self._completion.compiled
        tip, direction = self._jacobians
        needle_jacobians(
            compiled.jacobian,
            self._completion.tip_mask,
            completed.tip,
            completed.direction,
            compiled.basis,
            tip,
            direction,
        )
        return tip, direction

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(
        self,
        tip: npt.ArrayLike,
        direction: npt.ArrayLike,
        *,
        theta_guess: npt.ArrayLike | None = None,
        check_limits: bool = True,
    ) -> FloatArray:
        """theta (5,) [rad] that puts the needle tip at ``tip`` [m, {B}] pointing along ``direction``.

        The corrected thesis closed form (eqs. 18-23) seeds Newton's method in theta on the Pinocchio
        model (:mod:`obr_pin.ik`), from ``theta_guess`` if given, the seed, then home; the limits are
        checked on Pinocchio's answer, and a closed-form "unreachable" stands only when the Pinocchio
        route's own constrained IK confirms it. The answer meets the target to 1e-12 m and rad, its
        loops closed to 1e-13.

        Raises:
            InputError: tip or direction not finite, complex or of the wrong shape; direction not unit;
                check_limits not a bool.
            UnreachableError: outside the workspace (``stage``, and ``excess`` [m]), beyond a joint
                limit (``axis``, ``excess`` [rad], ``limit``), or with the needle out of the front
                gimbal (``stage="needle"``); ``confirmed`` says the Pinocchio route agreed.
        """
        self._require_full("inverse_kinematics")
        assert self._ik is not None
        return self._ik.solve(tip, direction, theta_guess=theta_guess, check_limits=check_limits)


def _rebuild(
    urdf: str,
    params: ObrParameters,
    build: str,
    rotor_as_armature: bool,
    physics: tuple[list[pin.Inertia], FloatArray, FloatArray] | list[pin.Inertia],
) -> Robot:
    """A pickled :class:`Robot` rebuilt (see ``Robot.__reduce__``; a list alone: the inertias, as
    pickles of earlier versions carried)."""
    robot = Robot(urdf, params, build=build, rotor_as_armature=rotor_as_armature)
    inertias, armature, gravity = physics if isinstance(physics, tuple) else (physics, None, None)
    for joint, inertia in enumerate(inertias):
        robot.model.inertias[joint] = inertia
    if armature is not None and gravity is not None:
        robot.model.armature = armature
        robot.model.gravity = pin.Motion(gravity)
    return robot
