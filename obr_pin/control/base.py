"""The base of the belief-built controllers: period check, torque limit, gravity, events, margins.

A :class:`BeliefController` is an :class:`~obr_pin.experiment.protocol.Controller` built from a
:class:`~obr_pin.control.belief.Belief`. It clips its command to the amplifiers' limit
(``AmplifierLimits.datasheet()``: continuous or peak torque, motor side) and records a
``"saturation"`` event when an axis starts being clipped; it states its stability margins on the
believed model (:meth:`margins`) and refuses gains unstable there (:meth:`check_stability`).
"""

from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from obr_pin.control._kernels import clip_mask
from obr_pin.control.belief import Belief
from obr_pin.control.stability import StabilityMargins, require_stable, stability_margins
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.protocol import Event
from obr_pin.sim.actuators import AmplifierLimits
from obr_pin.validation import finite_vector

__all__ = ["BeliefController"]

FloatArray = npt.NDArray[np.float64]
_LOG = logging.getLogger(__name__)
_LIMITS = ("continuous", "peak")
_GRAVITY = ("measured", "reference")


class BeliefController:
    """Shared machinery (see the module docstring); subclasses define ``update`` and
    ``linear_feedback``."""

    name = "controller"

    def __init__(self, belief: Belief, *, period: float, torque_limit: Literal["continuous", "peak"]) -> None:
        if not isinstance(belief, Belief):
            raise InputError(f"a controller is built from a Belief, not {type(belief).__name__}")
        if torque_limit not in _LIMITS:
            raise InputError(f"torque_limit must be one of {_LIMITS}, not {torque_limit!r}")
        self.belief = belief
        self.period = period
        self.gear_ratio = belief.gear_ratio.copy()
        limits = AmplifierLimits.datasheet()
        self.torque_limit = (limits.continuous_torque if torque_limit == "continuous" else limits.peak_torque).copy()
        self._events: list[Event] = []
        self._clipped = np.zeros(5, dtype=bool)
        self._last_gravity = np.zeros(5)
        self._previous_t = math.nan
        self.gravity_failures = 0
        self.saturated_ticks = 0

    @staticmethod
    def _gravity_option(value: object) -> str:
        if value not in _GRAVITY:
            raise InputError(f"gravity must be one of {_GRAVITY}, not {value!r}")
        return str(value)

    def reset(self) -> None:
        """Forget the previous run (time, events, clipping, the last gravity torque)."""
        self._events = []
        self._clipped = np.zeros(5, dtype=bool)
        self._last_gravity = np.zeros(5)
        self._previous_t = math.nan
        self.gravity_failures = 0
        self.saturated_ticks = 0

    def settle_reading(self, theta: npt.ArrayLike) -> FloatArray:
        """The read angles [rad] at which this controller holds the robot still with its links at
        ``theta`` (5,) [rad]: ``theta`` itself for controllers on the encoder angles (the links then
        sag by the tendon stretch); a stretch-compensating controller overrides it."""
        return finite_vector(theta, 5, "theta").copy()

    def drain_events(self) -> list[Event]:
        """Events since the last call (saturation onsets, held gravity)."""
        events, self._events = self._events, []
        return events

    def _tick(self, t: float) -> None:
        interval = t - self._previous_t
        if math.isfinite(interval) and abs(interval - self.period) > 1e-6 * self.period:
            raise InputError(
                f"{type(self).__name__} was built for a period of {self.period:g} s but is called {interval:g} s "
                "apart (its rate and integral would scale with the mismatch); call reset() after a pause"
            )
        self._previous_t = t

    def gravity_at(self, theta: FloatArray) -> FloatArray:
        """The belief's G(theta) (5,) [N m, link side]; where the model cannot close the pose the
        last value is held, ``gravity_failures`` counts the periods and an event is recorded once."""
        try:
            self._last_gravity = self.belief.gravity_torque(theta)
        except ObrPinError as error:
            if self.gravity_failures == 0:
                _LOG.warning("%s holds its last gravity torque: %s", type(self).__name__, error)
                self._events.append(
                    Event(self._previous_t, "model", f"gravity held: the model cannot close the pose ({error})",
                          source="controller")
                )  # fmt: skip
            self.gravity_failures += 1
        return self._last_gravity

    def _limited(self, command: FloatArray) -> FloatArray:
        """``command`` (5,) [N m] clipped to the torque limit, with a saturation event per axis at
        its onset."""
        clipped = np.empty(5, dtype=bool)
        return self._clip(command, clipped, clip_mask(command, self.torque_limit, clipped))

    def _clip(self, command: FloatArray, clipped: npt.NDArray[np.bool_], anything: bool) -> FloatArray:
        """:meth:`_limited` with the mask ``clipped`` (|command| above the limit) already formed."""
        if anything:
            self.saturated_ticks += 1
            for axis in np.flatnonzero(clipped & ~self._clipped).tolist():
                detail = f"command clipped to {self.torque_limit[axis] * 1e3:.1f} mN m"
                self._events.append(Event(self._previous_t, "saturation", detail, axis + 1, "controller"))
            command = np.clip(command, -self.torque_limit, self.torque_limit)
        self._clipped = clipped
        return command

    def linear_feedback(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        raise NotImplementedError

    def margins(self, theta: npt.ArrayLike | None = None) -> StabilityMargins:
        """Spectral radius and per-axis gain/phase margins on the believed model at rest at
        ``theta`` [rad] (default home): :func:`~obr_pin.control.stability.stability_margins`."""
        return stability_margins(self, theta=theta)

    def check_stability(self, theta: npt.ArrayLike | None = None) -> float:
        """The closed loop's spectral radius at ``theta`` (default home).

        Raises:
            UnstableGainsError: not below :data:`~obr_pin.control.stability.SPECTRAL_RADIUS_LIMIT`.
        """
        return require_stable(self, type(self).__name__, theta=theta)
