"""A meshcat viewer of OBR: configurations with the loops closed, frames, needle targets, simulated runs.

>>> from obr_pin.viz import Viewer                       # doctest: +SKIP
>>> viewer = Viewer(obr_pin.load())  # starts a meshcat server; open viewer.url in a browser
>>> viewer.show(np.deg2rad([230, 320, -5, 225, 315]))    # passive joints from robot.complete
>>> viewer.save_html("obr.html")                          # one self-contained, offline page

How it is built: the geometry is the URDF's (``robot.visual_model``: boxes and cylinders with the
xacro materials, one colour per kind of part), turned into meshcat objects by Pinocchio's
``MeshcatVisualizer.loadViewerModel``. Pinocchio's ``display(q)`` would do for one pose once the
loops are closed (it only needs the full q, which :meth:`Robot.complete` gives), but the viewer
places the objects itself (:meth:`Viewer._placements`: forward kinematics, geometry placements,
the shown frames), because the same placements go to the live scene (:meth:`Viewer.show`) and into
meshcat animation keyframes (:meth:`Viewer.animate`), which are part of the scene and so of the
saved page.

Display frame: the model is y-up (the thesis frames: {B} has y up, gravity along -y) while meshcat
draws z-up, so the robot's root node ``/meshcat/obr`` is rotated by +90 deg about x
(``DISPLAY_FROM_MODEL``: model y -> display z, model z -> display -y) and shifted so that the
camera's target is at the display origin (see :meth:`Viewer.set_camera`); everything the viewer
draws (robot, frames, target) sits under that node and takes model coordinates.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import subprocess
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import zmq
from IPython.display import HTML
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from obr_pin import description
from obr_pin.errors import InputError, ModelError, ParameterError
from obr_pin.io import write_text_atomic
from obr_pin.robot import Robot
from obr_pin.sim.log import Log
from obr_pin.validation import finite_vector

__all__ = ["DISPLAY_FROM_MODEL", "FRAME_GROUPS", "Viewer"]

FloatArray = npt.NDArray[np.float64]
_log = logging.getLogger(__name__)

#: The robot's root node in meshcat: Rx(+90 deg), model y up -> display z up.
DISPLAY_FROM_MODEL = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
#: Names :meth:`Viewer.show_frames` accepts besides any frame of the model.
FRAME_GROUPS: dict[str, tuple[str, ...]] = {
    "stage_bases": ("back_base", "front_base"),
    "end_effectors": ("front_end_effector", "back_end_effector"),
    "needle_tip": ("needle_tip",),
}
_ROOT = "obr"
_CAMERA = "/Cameras/default"
_CAMERA_OBJECT = "/Cameras/default/rotated/<object>"
#: Default view [m, {B}]: the robot's middle seen from the front right, a little above.
_CAMERA_TARGET = (0.0, -0.16, 0.14)
_CAMERA_POSITION = (0.38, -0.08, 0.56)
_BACKGROUND = ((1.0, 1.0, 1.0), (0.78, 0.78, 0.8))  # top, bottom: white to light grey
_TARGET_COLOUR = 0xFFD000  # yellow: no part of the robot is yellow
_LINE_COLOUR = 0x00C8FF  # cyan
_UNIT_TOL = 1e-9  # [-] a direction this far from unit norm is a mistake, as in Robot.inverse_kinematics
_PROBE_MS = 2000  # [ms] how long an existing meshcat server has to answer
_ARGUMENT_RTOL = 1e-12  # logs store parameters as JSON floats, which round-trip exactly


class Viewer:
    """OBR in meshcat (see the module docstring for how it is drawn).

    Args:
        robot: the robot to draw (any build).
        zmq_url: attach to a running meshcat server (``meshcat-server`` prints it) instead of
            starting one; the viewer then leaves that server running on :meth:`close`.
        frames: frames to draw from the start (see :meth:`show_frames`).
        axis_length: length of the drawn frame axes [m].

    Nothing blocks: the server runs in its own process and the page at :attr:`url` connects
    whenever a browser opens it. Use it as a context manager, or call :meth:`close`, to stop the
    server it started.

    Raises:
        InputError: ``robot`` is not a :class:`~obr_pin.robot.Robot`, an unknown frame, a
            non-positive axis length, or no meshcat server answers at ``zmq_url``.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        zmq_url: str | None = None,
        frames: Iterable[str] = (),
        axis_length: float = 0.05,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"Viewer needs an obr_pin.Robot (obr_pin.load()), not {type(robot).__name__}")
        if not (isinstance(axis_length, int | float) and math.isfinite(axis_length) and axis_length > 0):
            raise InputError(f"axis_length must be a positive length in metres, not {axis_length!r}")
        if zmq_url is not None:
            _probe(zmq_url)
        self.robot = robot
        self._axis_length = float(axis_length)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; a library logs it
            self._vis = meshcat.Visualizer(zmq_url=zmq_url)
        self._server: subprocess.Popen[bytes] | None = self._vis.window.server_proc
        self._closed = False
        try:
            self._build_scene(frames)
        except BaseException:
            self.close()  # a server that nobody holds would live until the interpreter exits
            raise
        _log.info("meshcat viewer of OBR at %s", self.url)

    def _build_scene(self, frames: Iterable[str]) -> None:
        robot = self.robot
        self._data = robot.model.createData()
        self._visual_data = robot.visual_model.createData()
        self._pinocchio = MeshcatVisualizer(robot.model, None, robot.visual_model)
        self._pinocchio.initViewer(viewer=self._vis)
        self._pinocchio.loadViewerModel(rootNodeName=_ROOT)
        self._geometry_paths = [
            self._pinocchio.getViewerNodeName(obj, pin.GeometryType.VISUAL)
            for obj in robot.visual_model.geometryObjects
        ]
        for node in ("/Grid", "/Axes"):  # meshcat's z = 0 plane cuts through the robot (its pivots are at y = 0)
            self._vis[node].set_property("visible", False)
        # a neutral background, against which the parts' colours stand out
        self._vis["/Background"].set_property("top_color", list(_BACKGROUND[0]))
        self._vis["/Background"].set_property("bottom_color", list(_BACKGROUND[1]))
        self._frames: dict[str, int] = {}  # shown frame name -> frame id
        self._drawn: set[str] = set()  # frames with a meshcat object
        self.set_camera(position=_CAMERA_POSITION, target=_CAMERA_TARGET)
        self._q = robot.complete(robot.home)
        self.show_frames(frames)
        self._send(self._vis, self._placements(self._q))

    # ------------------------------------------------------------------ properties
    @property
    def url(self) -> str:
        """The page to open in a browser (on this machine)."""
        return str(self._vis.url())

    @property
    def meshcat(self) -> meshcat.Visualizer:
        """The underlying ``meshcat.Visualizer``; the robot is under ``meshcat["obr"]``."""
        return self._vis

    @property
    def server_process(self) -> subprocess.Popen[bytes] | None:
        """The meshcat server this viewer started (None when attached to a running one)."""
        return self._server

    @property
    def q(self) -> FloatArray:
        """The full configuration (nq,) shown last."""
        return self._q.copy()

    # ------------------------------------------------------------------ drawing
    def show(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """Draw the robot at actuated angles ``theta`` (n,) [rad]; returns the full q (nq,).

        The passive joints come from :meth:`Robot.complete`, so the loops are closed.

        Raises:
            InputError: theta of the wrong shape or not finite; and whatever ``complete`` raises
                (SingularityError, JointLimitError, NeedleDisengagedError).
        """
        self._require_open()
        q = self.robot.complete(theta, check_limits=check_limits)
        self._send(self._vis, self._placements(q))
        self._q = q
        return q.copy()

    def show_frames(self, names: str | Iterable[str], *, visible: bool = True) -> None:
        """Draw (or hide, ``visible=False``) frame axes: x red, y green, z blue.

        Args:
            names: frame names of the model, or the groups ``"stage_bases"`` (``back_base``,
                ``front_base``), ``"end_effectors"`` (the gimbal centres) and ``"needle_tip"``.

        Raises:
            InputError: a name that is neither a group nor a frame of this robot.
        """
        self._require_open()
        wanted = [names] if isinstance(names, str) else list(names)
        resolved: list[str] = []
        for name in wanted:
            members = FRAME_GROUPS.get(name, (name,)) if isinstance(name, str) else (name,)
            for member in members:
                if not (isinstance(member, str) and self.robot.model.existFrame(member)):
                    raise InputError(
                        f"unknown frame {member!r}: use a group {sorted(FRAME_GROUPS)} or a frame of this "
                        f"{self.robot.build} robot, for example {_some_frames(self.robot)}"
                    )
                resolved.append(member)
        for name in resolved:
            path = f"{_ROOT}/frames/{name}"
            if visible and name not in self._drawn:
                self._vis[path].set_object(mg.triad(self._axis_length))
                self._drawn.add(name)
            if visible:
                self._frames[name] = self.robot.model.getFrameId(name)
            else:
                self._frames.pop(name, None)
            if name in self._drawn:
                self._vis[path].set_property("visible", visible)
        if visible and resolved:
            self._send(self._vis, self._placements(self._q))

    def set_target(self, tip: npt.ArrayLike, direction: npt.ArrayLike, *, length: float | None = None) -> None:
        """Draw a needle target: a yellow ball at ``tip`` [m, {B}] and the planned needle line, a
        cyan rod ending there along the unit ``direction`` (hub to tip), ``length`` long [m]
        (default the needle length ``l_n``). One target at a time; :meth:`clear_target` removes it.

        Raises:
            InputError: tip or direction not (3,) finite, direction not unit, length not positive.
        """
        self._require_open()
        tip = finite_vector(tip, 3, "tip")
        direction = finite_vector(direction, 3, "direction")
        norm = float(np.linalg.norm(direction))
        if abs(norm - 1.0) > _UNIT_TOL:
            raise InputError(f"direction must be a unit vector, its norm is {norm:.12g}; normalise it first")
        rod = self.robot.params.l_n if length is None else length
        if not (isinstance(rod, int | float) and math.isfinite(rod) and rod > 0):
            raise InputError(f"length must be a positive length in metres, not {rod!r}")
        self._vis[f"{_ROOT}/target/tip"].set_object(mg.Sphere(0.004), mg.MeshLambertMaterial(color=_TARGET_COLOUR))
        self._vis[f"{_ROOT}/target/tip"].set_transform(_translation(tip))
        material = mg.MeshLambertMaterial(color=_LINE_COLOUR, opacity=0.6, transparent=True)
        self._vis[f"{_ROOT}/target/line"].set_object(mg.Cylinder(float(rod), 0.001), material)
        self._vis[f"{_ROOT}/target/line"].set_transform(_rod_pose(tip - 0.5 * rod * direction, direction))

    def clear_target(self) -> None:
        """Remove the target and its line."""
        self._require_open()
        self._vis[f"{_ROOT}/target"].delete()

    def set_camera(self, *, position: npt.ArrayLike, target: npt.ArrayLike) -> None:
        """Place the camera at ``position`` looking at ``target``, both [m] in {B}; the orbit
        controls turn about ``target``.

        meshcat 0.3.2's camera always looks at (and orbits about) the display origin, so the target
        is put there by shifting the robot's root node: the root is ``DISPLAY_FROM_MODEL`` times a
        translation by ``-target``. The camera node ``rotated`` is y-up like {B}, so the camera's
        offset from its target is the same vector in both.

        Raises:
            InputError: a point not (3,) finite, or the two points coincide.
        """
        self._require_open()
        position = finite_vector(position, 3, "position")
        target = finite_vector(target, 3, "target")
        if np.linalg.norm(position - target) < 1e-6:
            raise InputError("the camera position and its target coincide")
        self._vis[_ROOT].set_transform(DISPLAY_FROM_MODEL @ _translation(-target))
        self._vis[_CAMERA].set_transform(np.eye(4))
        self._vis[_CAMERA_OBJECT].set_property("position", (position - target).tolist())

    def animate(self, log: Log, *, speed: float = 1.0, fps: int = 30, check_robot: bool = True) -> Animation:
        """Play a simulation run (the true link angles ``log.theta``) in the viewer.

        The run becomes a meshcat animation (keyframes at ``fps``, playing at ``speed`` times real
        time, once); it does not block, meshcat's "Animations" panel replays it, and
        :meth:`save_html` keeps it. Frames shown when it is called are animated too.

        Args:
            log: a :class:`~obr_pin.sim.log.Log` of this robot (``Plant.run``).
            speed: playback speed [-] (2.0: twice real time).
            fps: keyframes per second of playback.
            check_robot: refuse a log recorded on another robot (its ``metadata["model_overrides"]``
                against ``robot.params.arguments``).

        Returns:
            The ``meshcat.animation.Animation`` sent.

        Raises:
            InputError: not a Log, an empty or malformed log, a bad speed or fps.
            ModelError: the log comes from a different robot, or does not say which robot it is from.
        """
        self._require_open()
        theta, t = self._check_log(log, check_robot=check_robot)
        if not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
            raise InputError(f"speed must be a positive number, not {speed!r}")
        if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= 240:
            raise InputError(f"fps must be an integer from 1 to 240, not {fps!r}")
        playback = (t[-1] - t[0]) / speed  # [s]
        count = math.ceil(playback * fps - 1e-9) + 1  # the last keyframe is the last sample; 1e-9 absorbs rounding
        times = np.minimum(t[0] + np.arange(count) * speed / fps, t[-1])
        samples = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
        animation = Animation(default_framerate=fps)
        q = self._q
        for frame, sample in enumerate(samples):
            q = self.robot.complete(theta[sample], check_limits=False)  # a run may press against a stop
            with animation.at_frame(self._vis, frame) as keyframe:
                self._send(keyframe, self._placements(q))
        self._vis.set_animation(animation, play=True, repetitions=1)
        self._q = q
        return animation

    def save_html(self, path: str | os.PathLike[str]) -> Path:
        """Write the scene (robot, frames, target, camera, animation) as one HTML page that works
        offline and from ``file://``: meshcat's ``static_html``, its JavaScript inlined."""
        self._require_open()
        return write_text_atomic(path, self._vis.static_html())

    def jupyter_cell(self, *, height: int = 400) -> HTML:
        """An iframe of the live viewer for a notebook cell's output (it does not wait for a browser)."""
        self._require_open()
        return self._vis.jupyter_cell(height=height)

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop the meshcat server this viewer started and disconnect. Calling it twice is harmless."""
        if self._closed:
            return
        self._closed = True
        self._vis.window.zmq_socket.close(linger=0)
        if self._server is not None and self._server.poll() is None:
            self._server.kill()
            self._server.wait(timeout=10)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ helpers
    def _require_open(self) -> None:
        if self._closed:
            raise ModelError("this viewer is closed (its meshcat server is stopped); make a new Viewer")

    def _placements(self, q: FloatArray) -> list[tuple[str, FloatArray]]:
        """(meshcat path, 4x4 pose in {B}) of every geometry and shown frame at configuration q."""
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, self.robot.visual_model, self._visual_data)
        poses = []
        for path, obj, placement in zip(
            self._geometry_paths, self.robot.visual_model.geometryObjects, self._visual_data.oMg, strict=True
        ):
            pose = placement.homogeneous.copy()
            pose[:3, :3] *= np.asarray(obj.meshScale)  # scales the columns; ones for URDF primitives
            poses.append((path, pose))
        for name, frame in self._frames.items():
            poses.append((f"{_ROOT}/frames/{name}", pin.updateFramePlacement(model, data, frame).homogeneous))
        return poses

    @staticmethod
    def _send(target: Any, poses: list[tuple[str, FloatArray]]) -> None:
        for path, pose in poses:
            target[path].set_transform(pose)

    def _check_log(self, log: Log, *, check_robot: bool) -> tuple[FloatArray, FloatArray]:
        if not isinstance(log, Log):
            raise InputError(f"animate needs an obr_pin.sim.Log (Plant.run's result), not {type(log).__name__}")
        if self.robot.build != "full":
            raise ModelError(f"a simulation log is of the full robot; this viewer shows build={self.robot.build!r}")
        theta, t = np.asarray(log.theta, dtype=float), np.asarray(log.t, dtype=float)
        axes = len(self.robot.axes)
        if theta.ndim != 2 or theta.shape[1] != axes or len(theta) == 0 or t.shape != (len(theta),):
            raise InputError(
                f"log.theta must be (N, {axes}) with N >= 1 and log.t (N,), not {theta.shape} and {t.shape}"
            )
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise InputError("log.theta and log.t must be finite and log.t increasing")
        if check_robot:
            self._check_same_robot(log)
        return theta, t

    def _check_same_robot(self, log: Log) -> None:
        overrides = log.metadata.get("model_overrides")
        if not isinstance(overrides, dict):
            raise ModelError(
                "the log does not say which robot it was recorded on (no metadata['model_overrides'], which "
                "Plant.run writes); pass check_robot=False to play it anyway"
            )
        try:
            recorded = description.resolve_arguments(overrides)
        except ParameterError as error:
            raise ModelError(f"the log's robot is not a valid OBR model: {error}") from None
        mine = self.robot.params.arguments
        different = [
            f"{name} = {float(mine[name]):.6g} here, {float(recorded[name]):.6g} in the log"
            for name in sorted(recorded)
            if name != "build" and not math.isclose(float(mine[name]), float(recorded[name]), rel_tol=_ARGUMENT_RTOL)
        ]
        if different:
            shown = "; ".join(different[:4]) + (f"; and {len(different) - 4} more" if len(different) > 4 else "")
            raise ModelError(
                f"the log was recorded on a different robot ({log.metadata.get('parameters', 'unnamed')}): {shown}. "
                "View it with Viewer(plant.robot) or Viewer(obr_pin.load(**log.metadata['model_overrides']))"
            )


def _probe(zmq_url: str) -> None:
    """Raise unless a meshcat server answers at ``zmq_url`` (meshcat itself would wait forever)."""
    if not isinstance(zmq_url, str) or not zmq_url.startswith(("tcp://", "ipc://")):
        raise InputError(f"zmq_url must be a ZeroMQ address like 'tcp://127.0.0.1:6000', not {zmq_url!r}")
    socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    try:
        socket.connect(zmq_url)
        socket.send(b"url")
        if not socket.poll(_PROBE_MS):
            raise InputError(f"no meshcat server answers at {zmq_url} (waited {_PROBE_MS / 1000:.0f} s)")
        socket.recv()
    finally:
        socket.close()


def _some_frames(robot: Robot) -> list[str]:
    named = ("back_base", "front_base", "front_end_effector", "back_end_effector", "needle_tip", "syringe")
    return [name for name in named if robot.model.existFrame(name)]


def _translation(point: FloatArray) -> FloatArray:
    pose = np.eye(4)
    pose[:3, 3] = point
    return pose


def _rod_pose(centre: FloatArray, direction: FloatArray) -> FloatArray:
    """Pose of a meshcat cylinder (axis along its local y) centred at ``centre`` along unit ``direction``."""
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(y, direction)
    sine, cosine = float(np.linalg.norm(axis)), float(y @ direction)
    rotation = np.eye(3) if sine < 1e-12 else pin.exp3(axis / sine * math.atan2(sine, cosine))
    if sine < 1e-12 and cosine < 0:
        rotation = np.diag([1.0, -1.0, -1.0])
    pose = _translation(centre)
    pose[:3, :3] = rotation
    return pose
