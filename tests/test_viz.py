"""The meshcat viewer without a browser: what it sends, the animation of a run, its errors, its server's end."""

from __future__ import annotations

import base64
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import umsgpack

import obr_pin
from obr_pin.errors import InputError, ModelError, ViewerError
from obr_pin.sampling import random_thetas
from obr_pin.sim import Log, Plant
from obr_pin.viz import Viewer


def close_and_kill(viewer: Viewer) -> None:
    """Close the viewer and make sure its meshcat server is gone, whatever happened before."""
    process = viewer.meshcat.window.server_proc
    try:
        viewer.close()
    finally:
        if process is not None and process.poll() is None:
            process.kill()
            process.wait(timeout=10)


@pytest.fixture(scope="module")
def run() -> tuple[Plant, Log]:
    """0.1 s of the simulated robot (as built, seed 0) holding home under a PD with gravity feed-forward."""
    plant = Plant(seed=0)
    design = obr_pin.load(**dict(plant.nominal_params.model_overrides))
    ratio = plant.nominal_params.gear_ratio

    class Hold:
        def update(self, t: float, theta: np.ndarray, reference: np.ndarray) -> np.ndarray:
            return ratio * (3.0 * (reference - theta) + design.gravity_torque(theta, check_limits=False))

    reference = lambda t: plant.robot.home + np.deg2rad(3.0) * np.sin(20.0 * t)  # noqa: E731
    return plant, plant.run(Hold(), reference, 0.1, progress=False)


@pytest.fixture(scope="module")
def viewer(run: tuple[Plant, Log]) -> Iterator[Viewer]:
    """A viewer of the plant's own robot (the log's), its server always stopped."""
    view = Viewer(run[0].robot)
    try:
        yield view
    finally:
        close_and_kill(view)


def test_show_draws_the_closed_configuration(viewer: Viewer) -> None:
    robot = viewer.robot
    theta = random_thetas(robot, 1, seed=6)[0]
    q = viewer.show(theta)
    np.testing.assert_array_equal(q, robot.complete(theta))
    np.testing.assert_array_equal(viewer.q, q)
    poses = dict(viewer._placements(q))
    assert len([p for p in poses if p.startswith("obr/visuals/")]) == robot.visual_model.ngeoms
    # the needle cylinder (needle_0, centred l_n/2 from the hub) lies on the needle line, ending at the tip
    needle = poses["obr/visuals/needle_0"]
    tip, direction = robot.needle_tip(theta), robot.needle_direction(theta)
    np.testing.assert_allclose(needle[:3, 3] + 0.5 * robot.params.l_n * direction, tip, atol=1e-12)  # rounding only


def test_frames_follow_the_model(viewer: Viewer) -> None:
    theta = np.deg2rad([230.0, 320.0, -5.0, 225.0, 315.0])
    viewer.show(theta)
    viewer.show_frames(["stage_bases", "end_effectors", "needle_tip"])
    poses = dict(viewer._placements(viewer.q))
    p_f, p_b = viewer.robot.stage_points(theta)
    np.testing.assert_allclose(poses["obr/axes/front_end_effector"][:3, 3], p_f, atol=1e-12)
    np.testing.assert_allclose(poses["obr/axes/back_end_effector"][:3, 3], p_b, atol=1e-12)
    np.testing.assert_allclose(poses["obr/axes/needle_tip"][:3, 3], viewer.robot.needle_tip(theta), atol=1e-12)
    front_base = viewer.robot.params.transform_front_to_back
    np.testing.assert_allclose(poses["obr/axes/front_base"], front_base.homogeneous, atol=1e-12)
    viewer.show_frames("stage_bases", visible=False)
    assert "obr/axes/front_base" not in dict(viewer._placements(viewer.q))
    viewer.show_frames(["end_effectors", "needle_tip"], visible=False)


def test_frame_axes_are_not_in_the_group_pinocchio_hides(viewer: Viewer) -> None:
    # loadViewerModel hides its frames group (displayFrames(False)); axes inside it would never show
    hidden = viewer._pinocchio.viewerFramesGroupName
    viewer.show_frames("needle_tip")
    try:
        paths = [path for path, _ in viewer._placements(viewer.q) if path.startswith("obr/axes/")]
        assert paths == ["obr/axes/needle_tip"]
        assert not any(path == hidden or path.startswith(hidden + "/") for path in paths), (paths, hidden)
    finally:
        viewer.show_frames("needle_tip", visible=False)


def test_animate_plays_the_log_at_the_requested_speed(viewer: Viewer, run: tuple[Plant, Log]) -> None:
    _, log = run
    viewer.show_frames("needle_tip")
    try:
        animation = viewer.animate(log, speed=0.5, fps=30)
    finally:
        viewer.show_frames("needle_tip", visible=False)
    # 0.099 s of log at half speed is 0.198 s of playback: keyframes 0..6 at 1/30 s (the last one clamped)
    track = animation.clips[viewer.meshcat["obr/axes/needle_tip"].path].tracks["position"]
    assert track.frames == list(range(7))
    times = np.minimum(np.arange(7) * 0.5 / 30, log.t[-1])
    samples = np.searchsorted(log.t, times)
    assert samples[-1] == len(log.t) - 1
    expected = [viewer.robot.needle_tip(log.theta[k], check_limits=False) for k in samples]
    np.testing.assert_allclose(track.values, expected, atol=1e-12)  # the same closure: rounding only
    np.testing.assert_array_equal(viewer.q, viewer.robot.complete(log.theta[-1], check_limits=False))


def test_animate_accepts_a_saved_and_loaded_log(viewer: Viewer, run: tuple[Plant, Log], tmp_path) -> None:
    run[1].save(tmp_path / "run")
    animation = viewer.animate(Log.load(tmp_path / "run"), speed=4.0)
    assert len(animation.clips) == viewer.robot.visual_model.ngeoms


def saved_commands(path: Path) -> list[dict]:
    """The meshcat commands inlined in a saved page, in the order the page replays them."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', path.read_text())
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def test_save_html_after_animate_then_show_holds_the_shown_pose(
    viewer: Viewer, run: tuple[Plant, Log], tmp_path: Path
) -> None:
    _, log = run
    viewer.animate(log, speed=4.0)
    animated = [c for c in saved_commands(viewer.save_html(tmp_path / "animated.html")) if c["type"] == "set_animation"]
    assert len(animated) == 1 and len(animated[0]["animations"]) == viewer.robot.visual_model.ngeoms  # kept
    theta = np.deg2rad([245.0, 335.0, 0.0, 225.0, 315.0])
    viewer.show(theta)
    commands = saved_commands(viewer.save_html(tmp_path / "shown.html"))
    # a page replays the stored animation after the transforms; after show() it must be empty
    assert [c["animations"] for c in commands if c["type"] == "set_animation"] == [[]]
    needle = [c for c in commands if c["type"] == "set_transform" and c["path"] == "/meshcat/obr/visuals/needle_0"]
    assert len(needle) == 1
    expected = dict(viewer._placements(viewer.robot.complete(theta)))["obr/visuals/needle_0"]
    # meshcat sends column-major float32: 1e-6 m is float32 rounding of coordinates below 1 m
    np.testing.assert_allclose(np.reshape(needle[0]["matrix"], (4, 4)).T, expected, atol=1e-6)


def test_save_html_is_one_offline_page(viewer: Viewer, tmp_path) -> None:
    path = viewer.save_html(tmp_path / "scene.html")
    html = path.read_text()
    assert "var viewer = new MeshCat.Viewer" in html and "<script src" not in html
    assert len(html) > 500_000  # meshcat's main.min.js is inlined (850 kB)
    # the scene is inlined as data: URLs, one per command: at least one per geometry
    assert html.count('fetch("data:application/octet-binary;base64,') > viewer.robot.visual_model.ngeoms
    addresses = set(re.findall(r"\w+://[\w.-]+", html))
    assert addresses <= {"http://www.w3.org"}, addresses  # the XHTML namespace string, never fetched


def test_errors_say_what_was_wrong(viewer: Viewer, run: tuple[Plant, Log]) -> None:
    with pytest.raises(InputError, match=r"theta must have shape \(5,\), not \(4,\)"):
        viewer.show(np.zeros(4))
    with pytest.raises(InputError, match="theta must be finite"):
        viewer.show(np.full(5, np.nan))
    with pytest.raises(InputError, match=r"unknown frame 'nedle_tip'.*stage_bases"):
        viewer.show_frames(["needle_tip", "nedle_tip"])
    with pytest.raises(InputError, match="unit vector"):
        viewer.set_target([0.0, -0.3, 0.4], [0.0, 0.0, 2.0])
    with pytest.raises(InputError, match="not list"):
        viewer.animate([1, 2, 3])  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"speed must be a number, finite and positive, not 0\.0"):
        viewer.animate(run[1], speed=0.0)
    with pytest.raises(InputError, match="fps must be an integer"):
        viewer.animate(run[1], fps=1000)
    with pytest.raises(InputError, match=r"Viewer needs an obr_pin\.Robot"):
        Viewer("obr")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="show_frames needs a frame name or an iterable"):
        viewer.show_frames(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="visible must be True or False, not 'no'"):
        viewer.show_frames("needle_tip", visible="no")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="check_limits must be True or False"):
        viewer.show(viewer.robot.home, check_limits="yes")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="check_robot must be True or False"):
        viewer.animate(run[1], check_robot=None)  # type: ignore[arg-type]


def test_numbers_are_checked_as_numbers(viewer: Viewer, run: tuple[Plant, Log]) -> None:
    robot = viewer.robot
    for bad in (True, 0.0, -0.05, float("nan"), float("inf"), "0.05"):
        with pytest.raises(InputError, match="axis_length must be a length in metres, finite and positive"):
            Viewer(robot, axis_length=bad)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="timeout must be a time in seconds"):
        Viewer(robot, timeout=0)
    tip, direction = robot.needle_tip(robot.home), robot.needle_direction(robot.home)
    with pytest.raises(InputError, match="length must be a length in metres, finite and positive, not True"):
        viewer.set_target(tip, direction, length=True)
    viewer.set_target(tip, direction, length=np.float32(0.1))  # numpy scalars are numbers
    viewer.clear_target()
    with pytest.raises(InputError, match="speed must be a number, finite and positive, not True"):
        viewer.animate(run[1], speed=True)
    for bad_fps in (True, 30.0, 0, 241, "30"):
        with pytest.raises(InputError, match="fps must be an integer from 1 to 240"):
            viewer.animate(run[1], fps=bad_fps)  # type: ignore[arg-type]
    animation = viewer.animate(run[1], speed=np.float32(2.0), fps=np.int64(30))  # type: ignore[arg-type]
    assert animation.default_framerate == 30
    with pytest.raises(InputError, match="height must be an integer of at least 1, not True"):
        viewer.jupyter_cell(height=True)
    assert "height: 300px" in viewer.jupyter_cell(height=np.int64(300)).data  # type: ignore[arg-type]


def test_save_html_needs_a_file_in_an_existing_directory(viewer: Viewer, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is a directory; add a file name"):
        viewer.save_html(tmp_path)
    with pytest.raises(InputError, match=r"missing' of .* does not exist; create it first"):
        viewer.save_html(tmp_path / "missing" / "obr.html")
    assert not (tmp_path / "missing").exists()  # refused, not created
    with pytest.raises(InputError, match="needs a file path"):
        viewer.save_html(None)  # type: ignore[arg-type]
    assert viewer.save_html(str(tmp_path / "obr.html")) == tmp_path / "obr.html"


def test_a_log_of_another_geometry_is_refused_naming_the_geometry_first(run: tuple[Plant, Log]) -> None:
    _, log = run
    other = Viewer(obr_pin.load())  # the default OBR, not the plant's as-built one
    try:
        # the as-built robot has a needle offset (geometry) and other densities, masses, gear ratios
        with pytest.raises(
            ModelError,
            match=r"another geometry \(as-built \(seed 0\)\): needle_offset_x = 0 here, 0.00239043 in the log \[rad\]; "
            r"needle_offset_y = 0 here, -0.00401798 in the log \[rad\]; 10 non-geometric arguments differ too "
            r"\(rho_aluminium, .*gear_ratio_5\)",
        ):
            other.animate(log)
        unnamed = log.head(len(log.t))
        del unnamed.metadata["model_overrides"]
        with pytest.raises(ModelError, match="does not say which robot"):
            other.animate(unnamed)
        other.animate(unnamed, check_robot=False)  # asked for: played on this robot's geometry
        wrong_shape = log.head(len(log.t))
        wrong_shape.theta = wrong_shape.theta[:, :4]
        with pytest.raises(InputError, match=r"log.theta must be \(N, 5\)"):
            other.animate(wrong_shape, check_robot=False)
    finally:
        close_and_kill(other)


def test_a_geometric_difference_is_named_among_many_others(viewer: Viewer, run: tuple[Plant, Log]) -> None:
    _, log = run
    changed = log.head(len(log.t))
    overrides = dict(changed.metadata["model_overrides"])
    # ten non-geometric differences that sort before l_fg, and l_fg 1 mm longer
    overrides.update({f"gear_ratio_{i}": 0.05 for i in range(1, 6)}, rho_aluminium=2000.0, rho_delrin=1000.0)
    overrides.update(gimbal_outer_mass=0.02, gimbal_inner_mass=0.02, syringe_mass=0.3)
    overrides["l_fg"] = float(viewer.robot.params.arguments["l_fg"]) + 1e-3
    changed.metadata["model_overrides"] = overrides
    with pytest.raises(
        ModelError, match=r"another geometry .*: l_fg = [0-9.]+ here, [0-9.]+ in the log \[m\]; 10 non-geo"
    ):
        viewer.animate(changed)


def test_a_log_of_other_dynamics_on_the_same_geometry_plays_with_a_warning(
    viewer: Viewer, run: tuple[Plant, Log]
) -> None:
    _, log = run
    heavier = log.head(len(log.t))
    heavier.metadata["model_overrides"] = {
        **heavier.metadata["model_overrides"],
        "gear_ratio_1": 0.05,
        "syringe_mass": 0.3,
    }
    with pytest.warns(
        UserWarning,
        match=r"same geometry but other dynamics .*: syringe_mass = [0-9.]+ here, 0.3 in the log \[kg\]; gear_ratio_1",
    ) as caught:
        animation = viewer.animate(heavier)
    assert caught[0].filename == __file__  # points at the caller of animate
    assert len(animation.clips) == viewer.robot.visual_model.ngeoms


def test_one_stage_builds_show_but_do_not_animate(run: tuple[Plant, Log]) -> None:
    front = Viewer(obr_pin.load(build="front"), frames=["front_end_effector"])
    try:
        q = front.show(np.deg2rad([240.0, 320.0]))
        np.testing.assert_allclose(
            dict(front._placements(q))["obr/axes/front_end_effector"][:3, 3],
            front.robot.end_effector(np.deg2rad([240.0, 320.0])),
            atol=1e-12,
        )
        with pytest.raises(InputError, match="unknown frame 'needle_tip'"):
            front.show_frames("needle_tip")
        with pytest.raises(ModelError, match="build='front'"):
            front.animate(run[1])
    finally:
        close_and_kill(front)


def test_close_stops_the_server_and_the_viewer() -> None:
    with Viewer(obr_pin.load()) as view:
        process = view.server_process
        assert process is not None and process.poll() is None
    assert process.poll() is not None  # killed and reaped by close()
    with pytest.raises(ModelError, match="closed"):
        view.show(view.robot.home)
    view.close()  # twice is harmless


def test_attaching_to_a_running_server_leaves_it_running() -> None:
    owner = Viewer(obr_pin.load())
    try:
        guest = Viewer(owner.robot, zmq_url=owner.meshcat.window.zmq_url)
        assert guest.server_process is None and guest.url == owner.url
        guest.show(guest.robot.home)
        guest.close()
        assert owner.server_process is not None and owner.server_process.poll() is None
        owner.show(owner.robot.home)  # the server still answers
    finally:
        close_and_kill(owner)


def test_no_server_at_the_given_address_is_an_error() -> None:
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(InputError, match=f"no meshcat server answers at tcp://127.0.0.1:{port}"):
        Viewer(obr_pin.load(), zmq_url=f"tcp://127.0.0.1:{port}")


def test_a_viewer_that_cannot_be_built_stops_its_server(monkeypatch: pytest.MonkeyPatch) -> None:
    started = []
    original = Viewer._build_scene

    def build_and_remember(self: Viewer, frames: object) -> None:
        started.append(self.server_process)
        original(self, frames)  # type: ignore[arg-type]

    monkeypatch.setattr(Viewer, "_build_scene", build_and_remember)
    with pytest.raises(InputError, match="unknown frame 'gimbal'"):
        Viewer(obr_pin.load(), frames=["gimbal"])
    assert started[0] is not None and started[0].poll() is not None


def finishes_within(seconds: float, call: Callable[[], object]) -> BaseException | None:
    """Run ``call`` in a daemon thread; the exception it raised (None if none), or fail if it hangs."""
    outcome: list[BaseException | None] = []

    def target() -> None:
        try:
            call()
            outcome.append(None)
        except BaseException as error:
            outcome.append(error)

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), f"still waiting after {seconds} s: the call hangs"
    return outcome[0]


def test_a_viewer_whose_server_died_raises_at_once(tmp_path: Path) -> None:
    view = Viewer(obr_pin.load())
    try:
        process = view.server_process
        assert process is not None
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
        start = time.monotonic()
        error = finishes_within(10.0, lambda: view.show(view.robot.home))
        assert isinstance(error, ViewerError) and "exited" in str(error), error
        assert time.monotonic() - start < 1.0  # the process is polled first: no timeout to wait for
        error = finishes_within(10.0, lambda: view.save_html(tmp_path / "obr.html"))
        assert isinstance(error, ViewerError) and "cannot be used any more" in str(error), error
    finally:
        close_and_kill(view)
    view.close()  # harmless


def test_a_server_that_stops_answering_is_an_error_not_a_hang(tmp_path: Path) -> None:
    owner, guest = Viewer(obr_pin.load()), None
    try:
        guest = Viewer(owner.robot, zmq_url=owner.meshcat.window.zmq_url, timeout=1.0)
        close_and_kill(owner)  # the guest does not own the server: only the timeout can tell
        start = time.monotonic()
        error = finishes_within(10.0, lambda: guest.show(guest.robot.home))
        elapsed = time.monotonic() - start
        assert isinstance(error, ViewerError), error
        assert re.search(r"meshcat server at tcp://\S+ stopped answering \(no reply within 1 s", str(error)), error
        assert 0.9 < elapsed < 5.0, elapsed  # the 1 s timeout, plus a loaded machine's scheduling
        for call in (
            lambda: guest.save_html(tmp_path / "obr.html"),
            lambda: guest.set_target([0, -0.3, 0.4], [0, 0, 1]),
        ):
            error = finishes_within(10.0, call)
            assert isinstance(error, ViewerError) and "cannot be used any more" in str(error), error
        assert not (tmp_path / "obr.html").exists()
    finally:
        if guest is not None:
            guest.close()
        close_and_kill(owner)
