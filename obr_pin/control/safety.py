"""A safety supervisor for needle insertion, wrapping any controller.

:class:`SafetySupervisor` sits between the rig and a controller. Before motion it refuses a path
that goes deeper or faster than its limits (:meth:`SafetySupervisor.check_reference`,
:class:`~obr_pin.errors.UnsafeReferenceError`). Every period it

* checks the encoders: a count that moves faster than physics allows (its second difference above
  what the peak torque could give the bare rotor, twice over: ``"encoder_jump"``; the jump is then
  subtracted from that axis's counts), and a count that stays put while the torque says the axis
  must move (the command beyond 1.3 times the breakaway friction plus 5 % of the gravity hold away
  from the hold, for ``frozen_time``: ``"stalled"``, a frozen encoder or a blocked axis, which
  the encoders cannot tell apart; that axis then gets only its gravity hold at its last reading,
  is left out of the retraction, and its reading is replaced by its reference for the wrapped
  controller);
* estimates the needle-tip error from the encoders through the belief: J_tip (theta_link -
  theta_ref), with theta_link the readings less the believed stretch and J_tip the needle
  Jacobian at the reference (both refreshed every ``refresh`` periods); above ``tip_error`` it
  fires ``"tracking"``, and so it does when one axis alone is more than ``axis_error`` off (a
  tendon that slipped shows only as a brief jerk of its motor);
* checks the live reference's depth and speed (when it knows the insertion);
* clips the command to the amplifiers' limit (the wrapped controller's own anti-windup acts
  first; a ``"saturation"`` event where the supervisor clips).

When one fires it records a ``"watchdog"`` event, stops following the path and retracts the
needle along its own axis at the moment of the stop, by the believed depth past the entry plus a
clearance (at least the planned depth after an encoder fault, when the reading may hide how deep
the needle went; ``retract_distance`` without a known insertion), on a minimum-jerk profile at
``retract_speed``: resolved rates dtheta = J^+ [v; 0] on the needle Jacobian (tip rows, and the
direction rows times a 0.1 m lever so both weigh alike), without the axis that is faulty (a
frozen encoder, or the axis carrying most of the tip error: a blocked or slipping axis). If the
robot then lags its retraction reference by more than ``abort_error`` it holds where it is
(``"safety_hold"``). ``stop`` holds what happened (:class:`SafetyStop`);
:func:`~obr_pin.control.insertion.run_insertion` turns it into a
:class:`~obr_pin.errors.SafetyStopError` for its caller.

This module is the supervisor, :class:`SafetySupervisor`; the retraction's plan is
:class:`~obr_pin.control.retraction.Retraction`, and the record of a stop,
:class:`~obr_pin.control.safety_stop.SafetyStop`, is re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from obr_pin.control._kernels import clip_mask
from obr_pin.control._safety_kernels import encoder_screen, watch_screen
from obr_pin.control.belief import Belief
from obr_pin.control.references import InsertionTarget, Trajectory
from obr_pin.control.retraction import LEVER, PEAK_OVER_MEAN, Retraction
from obr_pin.control.safety_path import check_path
from obr_pin.control.safety_stop import SafetyStop
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.protocol import Controller, Event
from obr_pin.experiment.signals import Measurement, Reference
from obr_pin.sim.actuators import MOTOR_ROTOR_INERTIA, AmplifierLimits
from obr_pin.sim.parameters import nominal
from obr_pin.validation import finite_vector, positive_number

__all__ = ["SafetyStop", "SafetySupervisor"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_DESIGN_FRICTION_FACTOR = 5.0  # without an identified law: the drive's friction is a few times the bare motor's
_ENCODER_FAULTS = ("stalled", "encoder_jump")


class SafetySupervisor:
    """A controller wrapped with the safety layer (see the module docstring).

    Args:
        controller: the controller it supervises (its ``period``; ``torque_limit`` and
            ``settle_reading`` used where it has them).
        belief: what the software believes (kinematics, stretch, friction, conversion).
        target: the insertion (entry and direction): depth limits and the retraction distance.
        tip_error: watchdog threshold on the estimated tip error [m]: twice the ~1.5 mm the tendon
            stretch leaves a controller that does not compensate it, well inside a 10 mm lesion
            (chosen).
        axis_error: watchdog threshold on one axis's error [rad]: several times the friction band
            of the axes (0.2-0.4 deg), below the degree or more a slip or a stall makes (chosen).
        max_depth: deepest insertion past the entry [m].
        max_speed: fastest tip speed while inserted [m/s].
        frozen_time: how long a count may stay frozen under a torque that should move it [s].
        retract_speed: peak speed of the retraction [m/s].
        retract_clearance: how far past the entry the needle is drawn back [m].
        retract_distance: the distance without a known insertion [m].
        abort_error: the lag behind the retraction at which it holds instead [m].
        refresh: periods between refreshes of the Jacobian, the stretch and the gravity hold.

    Raises:
        InputError: malformed arguments.
    """

    def __init__(
        self,
        controller: Controller,
        belief: Belief,
        *,
        target: InsertionTarget | None = None,
        tip_error: float = 0.003,
        axis_error: float = math.radians(1.0),
        max_depth: float = 0.06,
        max_speed: float = 0.010,
        frozen_time: float = 0.03,
        retract_speed: float = 0.005,
        retract_clearance: float = 0.005,
        retract_distance: float = 0.02,
        abort_error: float = 0.006,
        refresh: int = 10,
    ) -> None:
        for attribute in ("update", "reset", "period"):
            if not hasattr(controller, attribute):
                raise InputError(f"controller must be a Controller (period, reset, update), not {controller!r}")
        if not isinstance(belief, Belief):
            raise InputError(f"belief must be a Belief, not {type(belief).__name__}")
        if target is not None and not isinstance(target, InsertionTarget):
            raise InputError(f"target must be an InsertionTarget or None, not {type(target).__name__}")
        self.controller, self.belief, self.target = controller, belief, target
        self.period = float(controller.period)
        self.name = str(getattr(controller, "name", type(controller).__name__))
        self.tip_error = positive_number(tip_error, "tip_error", "in metres")
        self.axis_error = positive_number(axis_error, "axis_error", "in radians")
        self.max_depth = positive_number(max_depth, "max_depth", "in metres")
        self.max_speed = positive_number(max_speed, "max_speed", "in m/s")
        self.frozen_ticks = max(2, round(positive_number(frozen_time, "frozen_time", "in seconds") / self.period))
        self.retract_speed = positive_number(retract_speed, "retract_speed", "in m/s")
        self.retract_clearance = positive_number(retract_clearance, "retract_clearance", "in metres")
        self.retract_distance = positive_number(retract_distance, "retract_distance", "in metres")
        self.abort_error = positive_number(abort_error, "abort_error", "in metres")
        if self.abort_error <= self.tip_error:
            raise InputError(f"abort_error ({abort_error} m) must exceed tip_error ({tip_error} m)")
        if isinstance(refresh, bool) or not isinstance(refresh, int) or not 1 <= refresh <= 1000:
            raise InputError(f"refresh must be an integer number of periods in [1, 1000], not {refresh!r}")
        self.refresh = refresh
        limits = AmplifierLimits.datasheet()
        self.torque_limit = np.asarray(getattr(controller, "torque_limit", limits.continuous_torque), dtype=float)
        # a count's second difference the peak torque could give the bare rotor, twice over, plus quantisation
        counts_per_rad = belief.conversion.counts_per_revolution / (2 * math.pi)
        acceleration = 2.0 * limits.peak_torque / np.array(MOTOR_ROTOR_INERTIA)  # [rad/s^2] motor side
        self.jump_counts = np.ceil(acceleration * self.period**2 * counts_per_rad) + 2.0
        if belief.friction is not None:
            breakaway = np.max(np.maximum(belief.friction.stiction, belief.friction.coulomb), axis=1)
        else:
            breakaway = _DESIGN_FRICTION_FACTOR * np.max(nominal().friction.coulomb, axis=1)
        self.breakaway = breakaway
        self._resolution = belief.conversion.link_resolution  # [rad] a count, link side
        self._zero, self._no_point = np.zeros(5), np.zeros(3)
        self.reset()

    # ------------------------------------------------------------------ before motion
    def check_reference(self, trajectory: Trajectory) -> None:
        """Refuse a path deeper than ``max_depth`` past the entry or faster than ``max_speed`` while
        inserted (:class:`~obr_pin.errors.UnsafeReferenceError`), before any motion. The entry is
        the supervisor's ``target``'s, else the path's first insertion sample; inserted means past
        the entry and within ``tip_error`` of the needle line."""
        check_path(
            trajectory, self.target, max_depth=self.max_depth, max_speed=self.max_speed, tip_error=self.tip_error
        )

    def check_stability(self, theta: npt.ArrayLike | None = None) -> float:
        """The wrapped controller's :meth:`check_stability` (NaN if it has none)."""
        check = getattr(self.controller, "check_stability", None)
        return float(check(theta)) if callable(check) else math.nan

    def settle_reading(self, theta: npt.ArrayLike) -> FloatArray:
        """The wrapped controller's settle reading (``theta`` if it has none)."""
        settle = getattr(self.controller, "settle_reading", None)
        return np.asarray(settle(theta), dtype=float) if callable(settle) else finite_vector(theta, 5, "theta").copy()

    # ------------------------------------------------------------------ the loop
    def reset(self) -> None:
        """Forget the previous run: no stop, no encoder history, the wrapped controller reset."""
        self.controller.reset()
        self.stop: SafetyStop | None = None
        self._events: list[Event] = []
        self._history = np.zeros((2, 5), dtype=np.int64)  # row 1 the last corrected counts, row 0 the one before
        self._history_length = 0
        self._offset = np.zeros(5, dtype=np.int64)
        self._unchanged = np.zeros(5, dtype=np.int64)
        self._frozen: set[int] = set()
        self._frozen_mask = np.zeros(5, dtype=bool)
        self._excluded: set[int] = set()
        self._frozen_hold = np.zeros(5)
        self._command = np.zeros(5)
        self._ticks = 0
        self._cache_at = -(10**9)
        self._jacobian = np.zeros((6, 5))
        self._stretch = np.zeros(5)
        self._hold = np.zeros(5)
        self._tip_cached = np.zeros(3)
        self._pose_cached = np.zeros(5)
        self._clipped = np.zeros(5, dtype=bool)
        self.tip_error_estimate = 0.0
        self.max_tip_error_estimate = 0.0
        self._retraction: Retraction | None = None

    def drain_events(self) -> list[Event]:
        """The supervisor's and the wrapped controller's events since the last call."""
        drain = getattr(self.controller, "drain_events", None)
        inner = list(drain()) if callable(drain) else []
        events, self._events = self._events + inner, []
        return sorted(events, key=lambda e: e.t)

    def update(self, t: float, measurement: Measurement, reference: Reference) -> FloatArray:
        """Motor torques (5,) [N m]: the wrapped controller's, supervised (see the module docstring).

        Raises:
            InputError: a malformed or NaN measurement or reference.
        """
        if not isinstance(measurement, Measurement) or not isinstance(reference, Reference):
            raise InputError(
                f"SafetySupervisor.update takes a Measurement and a Reference, not {type(measurement).__name__} "
                f"and {type(reference).__name__}"
            )
        theta = finite_vector(measurement.theta, 5, "measurement.theta")
        counts = np.asarray(measurement.counts)
        if counts.shape != (5,) or counts.dtype.kind not in "iu":
            raise InputError(f"measurement.counts must be 5 integers, not {counts.dtype} {counts.shape}")
        counts = counts.astype(np.int64)
        if not encoder_screen(
            counts, self._offset, self._history, self._history_length, self._command, self._hold, self.breakaway,
            self.jump_counts, self._frozen_mask, self.frozen_ticks, self._unchanged,
        ):  # fmt: skip
            self._check_encoders(t, counts)  # something fires: the checks with their events
        self._history_length = min(self._history_length + 1, 2)
        corrected = counts - self._offset
        theta = theta - self._resolution * self._offset
        if self.stop is None:
            self._refresh(reference.theta)
            self._screened_watch(t, theta, reference)
        active = reference if self.stop is None else self._retraction_reference(t, theta)
        for axis in self._frozen:  # no sensor: the loop sees its reference and only feeds it forward
            theta[axis] = active.theta[axis]
        command = np.asarray(self.controller.update(t, Measurement(corrected, theta), active), dtype=float)
        command = finite_vector(command, 5, "the wrapped controller's command").copy()
        for axis in self._frozen:  # blind: hold it against gravity where it was last seen, friction brakes it
            command[axis] = self._frozen_hold[axis]
        clipped = np.empty(5, dtype=bool)
        if clip_mask(command, self.torque_limit, clipped):
            for axis in np.flatnonzero(clipped & ~self._clipped).tolist():
                detail = f"the supervisor clipped the command to {self.torque_limit[axis] * 1e3:.1f} mN m"
                self._events.append(Event(t, "saturation", detail, axis + 1, "controller"))
            command = np.clip(command, -self.torque_limit, self.torque_limit)
        self._clipped = clipped
        self._command = command
        self._ticks += 1
        return self._command

    # ------------------------------------------------------------------ checks
    def _refresh(self, pose: FloatArray) -> None:
        """The needle Jacobian, tip, stretch and gravity hold at the reference ``pose``, every
        ``refresh`` periods."""
        if self._ticks - self._cache_at < self.refresh:
            return
        robot = self.belief.robot
        try:
            tip_jacobian, direction_jacobian = robot.needle_jacobian(pose, check_limits=False)
            self._tip_cached = robot.needle_tip(pose, check_limits=False)
            gravity = self.belief.gravity_torque(pose)
        except ObrPinError:
            return  # keep the last values: the reference passes a pose the model cannot close
        self._jacobian = np.vstack([tip_jacobian, LEVER * direction_jacobian])
        self._pose_cached = pose.copy()
        stiffness = self.belief.tendon_stiffness
        self._stretch = np.zeros(5) if stiffness is None else gravity / stiffness
        self._hold = self.belief.gear_ratio * gravity
        self._cache_at = self._ticks

    def _check_encoders(self, t: float, counts: IntArray) -> None:
        """The encoder checks with their events (the path :func:`encoder_screen` hands over)."""
        history, length = self._history, self._history_length
        if length >= 2:
            predicted = 2 * history[1] - history[0]
            jump = counts - self._offset - predicted
            for axis in np.flatnonzero(np.abs(jump) > self.jump_counts).tolist():
                self._offset[axis] += int(jump[axis])
                self._fire(
                    t, "encoder_jump", axis,
                    f"axis {axis + 1}'s count jumped {int(jump[axis])} counts in one period (physics allows "
                    f"{int(self.jump_counts[axis])}); the jump is subtracted from its counts",
                )  # fmt: skip
        corrected = counts - self._offset
        if length:
            same = corrected == history[1]
            pushing = np.abs(self._command - self._hold) > 1.3 * self.breakaway + 0.05 * np.abs(self._hold)
            self._unchanged = np.where(same & pushing, self._unchanged + 1, 0)
            for axis in np.flatnonzero(self._unchanged >= self.frozen_ticks).tolist():
                if axis not in self._frozen:
                    self._frozen.add(axis)
                    self._frozen_mask[axis] = True
                    self._frozen_hold[axis] = self._hold_at(self.belief.conversion.theta(corrected))[axis]
                    self._fire(
                        t, "stalled", axis,
                        f"frozen encoder or blocked axis: axis {axis + 1}'s count stayed at {int(corrected[axis])} for "
                        f"{self._unchanged[axis] * self.period * 1e3:.0f} ms under "
                        f"{abs(self._command[axis] - self._hold[axis]) * 1e3:.1f} mN m beyond its gravity hold",
                    )  # fmt: skip
        history[0] = history[1]
        history[1] = corrected

    def _hold_at(self, theta: FloatArray) -> FloatArray:
        """The motor torques that hold the links still at the readings ``theta`` (the cached hold
        where the model cannot close the pose)."""
        try:
            return self.belief.gear_ratio * self.belief.gravity_torque(self.belief.link_angles(theta))
        except ObrPinError:
            return self._hold.copy()

    def _link_equivalent(self, theta: FloatArray) -> FloatArray:
        """Believed link angles of the readings: the readings less the (cached) stretch."""
        return theta - self._stretch

    def _screened_watch(self, t: float, theta: FloatArray, reference: Reference) -> None:
        """The tracking, depth and speed checks: compiled where nothing fires (the usual period),
        else :meth:`_watch` with its events."""
        target = self.target
        quiet, size = watch_screen(
            theta, self._stretch, reference.theta, self._jacobian, self.axis_error, self.tip_error,
            target is not None, self._tip_cached, self._pose_cached,
            self._no_point if target is None else target.entry, self._no_point if target is None else target.direction,
            self.max_depth, reference.dtheta is not None,
            self._zero if reference.dtheta is None else reference.dtheta, self.max_speed,
        )  # fmt: skip
        if not quiet:
            self._watch(t, theta, reference)
            return
        self.tip_error_estimate = size
        if size > self.max_tip_error_estimate:
            self.max_tip_error_estimate = size

    def _watch(self, t: float, theta: FloatArray, reference: Reference) -> None:
        error = self._link_equivalent(theta) - reference.theta
        tip_error = self._jacobian[:3] @ error
        size = float(np.linalg.norm(tip_error))
        self.tip_error_estimate = size
        self.max_tip_error_estimate = max(self.max_tip_error_estimate, size)
        worst = int(np.argmax(np.abs(error)))
        if abs(error[worst]) > self.axis_error:
            self._fire(
                t, "tracking", worst,
                f"axis {worst + 1} is {math.degrees(error[worst]):.2f} deg off its reference (limit "
                f"{math.degrees(self.axis_error):.2f} deg); estimated needle-tip error {size * 1e3:.2f} mm",
                tip_error=size,
            )  # fmt: skip
            return
        if size > self.tip_error:
            contributions = np.linalg.norm(self._jacobian[:3] * error, axis=0)
            culprit = int(np.argmax(contributions))
            axis = culprit if contributions[culprit] > 0.5 * contributions.sum() else None
            self._fire(
                t, "tracking", axis,
                f"estimated needle-tip error {size * 1e3:.2f} mm above {self.tip_error * 1e3:.2f} mm "
                f"(axis errors {np.rad2deg(error).round(3).tolist()} deg)",
                tip_error=size,
            )  # fmt: skip
            return
        if self.target is not None:
            tip = self._tip_cached + self._jacobian[:3] @ (reference.theta - self._pose_cached)
            offset = tip - self.target.entry
            depth = float(offset @ self.target.direction)
            if np.linalg.norm(offset - depth * self.target.direction) > self.tip_error:
                depth = -math.inf  # off the needle line: not in the tissue (see check_reference)
            if depth > self.max_depth * 1.01:  # 1 %: the linearised depth between refreshes
                self._fire(t, "depth_limit", None, f"the reference goes {depth * 1e3:.1f} mm deep", tip_error=size)
                return
            if depth > 0.0 and reference.dtheta is not None:
                speed = float(np.linalg.norm(self._jacobian[:3] @ reference.dtheta))
                if speed > self.max_speed * 1.01:
                    self._fire(t, "speed_limit", None, f"the reference moves the tip at {speed * 1e3:.2f} mm/s")

    # ------------------------------------------------------------------ stop and retraction
    def _fire(self, t: float, kind: str, axis: int | None, detail: str, *, tip_error: float | None = None) -> None:
        size = self.tip_error_estimate if tip_error is None else tip_error
        self._events.append(Event(t, "watchdog", f"{kind}: {detail}", None if axis is None else axis + 1, "controller"))
        if self.stop is not None:
            return  # already stopping: the event is recorded, the retraction goes on
        self.stop = SafetyStop(kind, t, None if axis is None else axis + 1, detail, size, 0.0)
        self._excluded = {axis} if axis is not None else set()

    def _start_retraction(self, t: float, theta: FloatArray) -> Retraction:
        """Plan the retraction from the present reading ``theta`` (see the module docstring)."""
        assert self.stop is not None
        link = self.belief.link_angles(theta)
        settle = self.settle_reading(link)
        start = theta - (settle - link)  # the reference at which the wrapped controller holds the reading
        robot = self.belief.robot
        try:
            tip = robot.needle_tip(start, check_limits=False)
            direction = robot.needle_direction(start, check_limits=False)
        except ObrPinError as error:
            self._events.append(Event(t, "safety_hold", f"cannot plan a retraction: {error}", None, "controller"))
            self.stop = replace(self.stop, held=True)
            return Retraction.holding(robot, start, period=self.period)
        if self.target is not None:
            depth = float((tip - self.target.entry) @ self.target.direction)
            if self.stop.kind in _ENCODER_FAULTS:  # the reading may hide how deep the needle went
                depth = max(depth, self.target.depth)
            distance = max(depth, 0.0) + self.retract_clearance
        else:
            distance = self.retract_distance
        self.stop = replace(self.stop, retract_distance=distance)
        duration = max(PEAK_OVER_MEAN * distance / self.retract_speed, 10 * self.period)
        return Retraction(
            robot, t, start, theta.copy(), direction, distance, duration, self.period, self.refresh, self.abort_error
        )

    def _retraction_reference(self, t: float, theta: FloatArray) -> Reference:
        if self._retraction is None:
            self._retraction = self._start_retraction(t, theta)
        assert self.stop is not None
        columns = [i for i in range(5) if i not in self._excluded and i not in self._frozen]
        reference, news, lag = self._retraction.step(t, theta, tick=self._ticks, columns=columns)
        if news == "retracted":
            self.stop = replace(self.stop, retracted=True)
            self._events.append(
                Event(t, "retracted", f"needle drawn back {self._retraction.distance * 1e3:.1f} mm along its axis",
                      self.stop.axis, "controller")
            )  # fmt: skip
        elif news == "held":
            self.stop = replace(self.stop, held=True)
            self._events.append(
                Event(t, "safety_hold", f"the robot lags its retraction by {lag * 1e3:.2f} mm: holding",
                      self.stop.axis, "controller")
            )  # fmt: skip
        return reference
