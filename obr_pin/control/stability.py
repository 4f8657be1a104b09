"""Stability margins of a controller against the model the software believes (never the truth).

The loop: the robot linearised at rest at a pose (:func:`obr_pin.sim.linear.linearise`: links and
motors coupled by the tendons, friction left out) with the BELIEF's parameters: the nominal design
set with the belief's gear ratios and tendon stiffness, its links' mass matrix and gravity (the
rotor armature taken off: the motors are their own bodies behind the tendons); discretised with a
zero-order hold at the control period; the DAQ's one-period delay (a command computed at sample k
is applied during period k + 1); the read angles r phi (motor angle through the belief's ratio) as
the controller's input; the controller's own linearisation (:meth:`linear_feedback`: its rate
filter, integrator, gravity feed-forward at the measured angles) closing the loop.

:func:`stability_margins` returns the discrete closed loop's spectral radius (the verdict: below 1
is stable) and per axis the gain and phase margins of the loop broken at that axis's motor torque
with the other four closed (python-control's ``stability_margins`` on the frequency response from
0.1 Hz to Nyquist). Without friction the model is the worst case for a limit cycle: stiction hides
a slightly unstable tendon mode on the plant until something excites it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import control
import numpy as np
import numpy.typing as npt

from obr_pin._threads import single_thread
from obr_pin.control.belief import Belief
from obr_pin.errors import InputError, ObrPinError, UnstableGainsError
from obr_pin.sim.actuators import MOTOR_ROTOR_INERTIA
from obr_pin.sim.linear import LinearisedPlant, linearise
from obr_pin.sim.parameters import DESIGN_TENDON_DAMPING_RATIO, nominal
from obr_pin.validation import finite_vector

__all__ = [
    "DECAY_TIME_LIMIT",
    "SPECTRAL_RADIUS_LIMIT",
    "Linearisable",
    "StabilityMargins",
    "belief_linearisation",
    "closed_loop_spectral_radius",
    "gravity_stiffness",
    "require_stable",
    "spectral_radius_limit",
    "stability_margins",
]

FloatArray = npt.NDArray[np.float64]
StateSpace = tuple[FloatArray, FloatArray, FloatArray, FloatArray]

#: The slowest decay accepted as stable [s]: a mode decaying by e in 0.5 s is the slowest a tracking
#: loop may ring and still settle within a dwell (chosen). At period T the spectral radius must stay
#: below exp(-T / DECAY_TIME_LIMIT) (:func:`spectral_radius_limit`): the criterion is one of
#: continuous time, the same at any loop rate.
DECAY_TIME_LIMIT = 0.5
#: :func:`spectral_radius_limit` at the DAQ's 1 kHz [-] (0.998002).
SPECTRAL_RADIUS_LIMIT = math.exp(-1e-3 / DECAY_TIME_LIMIT)
_STEP = 1e-6  # [rad] central differences of gravity: truncation ~1e-12 relative, far below its use


class Linearisable(Protocol):
    """A controller with a linear description: ``period`` [s], ``belief``, and
    ``linear_feedback(theta)`` -> (A, B, C, D) of the discrete map from the read-angle deviation (5,)
    [rad] to the motor-torque deviation (5,) [N m] at rest at ``theta``."""

    period: float
    belief: Belief

    def linear_feedback(self, theta: FloatArray) -> StateSpace: ...


@dataclass(frozen=True)
class StabilityMargins:
    """A controller's margins on the believed model at one pose.

    Attributes:
        spectral_radius: largest |z| of the discrete closed loop [-] (< 1: stable).
        gain_margin: (5,) factor by which each axis's loop gain may grow before instability [-]
            (inf: no phase crossover).
        phase_margin_deg: (5,) [deg] (inf: no gain crossover).
        crossover_hz: (5,) gain crossover frequency [Hz] (NaN: none).
        theta: (5,) the pose [rad].
        period: the control period [s].
    """

    spectral_radius: float
    gain_margin: FloatArray
    phase_margin_deg: FloatArray
    crossover_hz: FloatArray
    theta: FloatArray
    period: float

    @property
    def stable(self) -> bool:
        """Whether the spectral radius is below :func:`spectral_radius_limit` at ``period``."""
        return self.spectral_radius < spectral_radius_limit(self.period)

    @property
    def gain_margin_db(self) -> FloatArray:
        """(5,) [dB]."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(self.gain_margin)

    def describe(self) -> str:
        """One line per axis plus the verdict."""
        lines = [f"closed loop spectral radius {self.spectral_radius:.4f} ({'stable' if self.stable else 'UNSTABLE'})"]
        for i in range(5):
            lines.append(
                f"  axis {i + 1}: gain margin {self.gain_margin_db[i]:6.1f} dB, phase margin "
                f"{self.phase_margin_deg[i]:6.1f} deg at {self.crossover_hz[i]:6.1f} Hz"
            )
        return "\n".join(lines)


class _BelievedLinks:
    """The belief's links as :func:`~obr_pin.sim.linear.linearise` needs them: the mass matrix
    without the rotor armature (G^T diag(armature) G is the armature on the actuated diagonal, G
    being the identity on the actuated rows), the belief's gravity, the model's home."""

    def __init__(self, belief: Belief) -> None:
        self.belief = belief
        robot = belief.robot
        self.home = robot.home
        self.armature = np.asarray(robot.params.armature, dtype=float) if robot.rotor_as_armature else np.zeros(5)

    def mass_matrix(self, theta: FloatArray) -> FloatArray:
        return self.belief.robot.mass_matrix(theta, check_limits=False) - np.diag(self.armature)

    def gravity_torque(self, theta: FloatArray, *, check_limits: bool = False) -> FloatArray:
        return self.belief.gravity_torque(theta)


def belief_linearisation(
    belief: Belief, *, theta: npt.ArrayLike | None = None, damping_ratio: float = DESIGN_TENDON_DAMPING_RATIO
) -> LinearisedPlant:
    """The robot the belief describes, linearised at rest at ``theta`` [rad] (default home): the
    nominal design set with the belief's gear ratios and tendon stiffness (the design estimate
    where the belief has none), tendon damping for a mode damping ratio of ``damping_ratio`` [-].

    Raises:
        InputError: the model cannot close the pose, or a malformed argument.
    """
    if not isinstance(belief, Belief):
        raise InputError(f"belief must be a Belief, not {type(belief).__name__}")
    ratio = float(damping_ratio)
    if not (math.isfinite(ratio) and 0.0 <= ratio < 1.0):
        raise InputError(f"damping_ratio must be in [0, 1), not {damping_ratio!r}")
    links = _BelievedLinks(belief)
    pose = links.home if theta is None else finite_vector(theta, 5, "theta")
    design = nominal()
    gear = belief.gear_ratio
    stiffness = design.drive.tendon_stiffness if belief.tendon_stiffness is None else belief.tendon_stiffness
    rotor = np.array(MOTOR_ROTOR_INERTIA)
    try:
        link_inertia = np.diag(links.mass_matrix(pose))
    except ObrPinError as error:
        raise InputError(
            f"the believed model cannot be linearised at {np.rad2deg(pose).round(2)} deg: {error}"
        ) from None
    reflected = rotor / gear**2
    effective = link_inertia * reflected / (link_inertia + reflected)
    damping = 2.0 * ratio * np.sqrt(stiffness * effective)
    drive = replace(
        design.drive, gear_ratio=gear, rotor_inertia=rotor, tendon_stiffness=stiffness, tendon_damping=damping
    )
    params = replace(design, drive=drive)
    return linearise(links, params, theta=pose)  # type: ignore[arg-type]  # duck-typed links


def gravity_stiffness(belief: Belief, theta: FloatArray) -> FloatArray:
    """dG/dtheta (5, 5) [N m/rad] of the belief's gravity at ``theta`` (central differences)."""
    return np.column_stack(
        [
            (belief.gravity_torque(theta + _STEP * e) - belief.gravity_torque(theta - _STEP * e)) / (2 * _STEP)
            for e in np.eye(5)
        ]
    )


def _plant(linear: LinearisedPlant, gear_ratio: FloatArray, period: float) -> StateSpace:
    """Motor torques (5,) -> read angles r phi (5,), ZOH at ``period``, with the one-period delay."""
    inverse = np.linalg.inv(linear.inertia)
    n = 10
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-inverse @ linear.stiffness, -inverse @ linear.damping]])
    force = np.vstack([np.zeros((5, 5)), np.eye(5)])
    B = np.vstack([np.zeros((n, 5)), inverse @ force])
    C = np.hstack([np.zeros((5, 5)), np.diag(gear_ratio), np.zeros((5, n))])
    discrete = control.c2d(control.ss(A, B, C, np.zeros((5, 5))), period, method="zoh")
    Ad, Bd, Cd = np.asarray(discrete.A), np.asarray(discrete.B), np.asarray(discrete.C)
    # delay state d_k = u_{k-1}: x_{k+1} = Ad x_k + Bd d_k
    A_delayed = np.block([[Ad, Bd], [np.zeros((5, 2 * n)), np.zeros((5, 5))]])
    B_delayed = np.vstack([np.zeros((2 * n, 5)), np.eye(5)])
    C_delayed = np.hstack([Cd, np.zeros((5, 5))])
    return A_delayed, B_delayed, C_delayed, np.zeros((5, 5))


def _closed(plant: StateSpace, feedback: StateSpace) -> FloatArray:
    Ap, Bp, Cp, _ = plant
    Ak, Bk, Ck, Dk = feedback
    return np.block([[Ap + Bp @ Dk @ Cp, Bp @ Ck], [Bk @ Cp, Ak]])


def closed_loop_spectral_radius(controller: Linearisable, *, theta: npt.ArrayLike | None = None) -> float:
    """Largest |z| of the discrete closed loop of ``controller`` on its belief at ``theta``."""
    pose = controller.belief.robot.home if theta is None else finite_vector(theta, 5, "theta")
    with single_thread():  # BLAS threads spinning up for the model's small factorisations cost ms a call
        linear = belief_linearisation(controller.belief, theta=pose)
        feedback = controller.linear_feedback(pose)
    plant = _plant(linear, controller.belief.gear_ratio, controller.period)
    return float(np.max(np.abs(np.linalg.eigvals(_closed(plant, feedback)))))


def _response(system: StateSpace, z: npt.NDArray[np.complex128]) -> npt.NDArray[np.complex128]:
    A, B, C, D = system
    eye = np.eye(A.shape[0])
    return (
        np.array([C @ np.linalg.solve(zk * eye - A, B) + D for zk in z])
        if A.size
        else np.broadcast_to(D, (len(z), *D.shape)).astype(complex)
    )


def stability_margins(
    controller: Linearisable, *, theta: npt.ArrayLike | None = None, frequencies: int = 1200
) -> StabilityMargins:
    """Spectral radius and per-axis margins of ``controller`` on its belief at rest at ``theta``
    [rad] (default home); see the module docstring. ``frequencies``: log-spaced points."""
    period = controller.period
    pose = controller.belief.robot.home if theta is None else finite_vector(theta, 5, "theta")
    with single_thread():  # BLAS threads spinning up for the model's small factorisations cost ms a call
        linear = belief_linearisation(controller.belief, theta=pose)
        feedback = controller.linear_feedback(pose)
    plant = _plant(linear, controller.belief.gear_ratio, period)
    radius = float(np.max(np.abs(np.linalg.eigvals(_closed(plant, feedback)))))
    omega = 2 * np.pi * np.logspace(-1, math.log10(0.999 * 0.5 / period), int(frequencies))
    z = np.exp(1j * omega * period)
    loop = np.einsum("kij,kjl->kil", _response(feedback, z), _response(plant, z))  # u -> u (5 x 5)
    gain_margin, phase_margin, crossover = np.full(5, np.inf), np.full(5, np.inf), np.full(5, np.nan)
    for i in range(5):
        others = np.eye(5)
        others[i, i] = 0.0
        ratio = np.empty(len(z), dtype=complex)
        for k in range(len(z)):
            opened = np.linalg.solve(np.eye(5) - others @ loop[k], np.eye(5)[:, i])
            ratio[k] = -(loop[k] @ opened)[i]  # negative-feedback convention: closed loop L / (1 + L)
        gm, pm, _, _, wgc, _ = control.stability_margins(control.frd(ratio, omega))
        gain_margin[i] = np.inf if gm is None or not np.isfinite(gm) else float(gm)
        phase_margin[i] = np.inf if pm is None or not np.isfinite(pm) else float(pm)
        crossover[i] = np.nan if wgc is None or not np.isfinite(wgc) else float(wgc) / (2 * np.pi)
    return StabilityMargins(radius, gain_margin, phase_margin, crossover, pose.copy(), period)


def spectral_radius_limit(period: float) -> float:
    """The largest spectral radius [-] accepted as stable for a loop of ``period`` [s]:
    exp(-period / :data:`DECAY_TIME_LIMIT`) (0.998 at 1 kHz, 0.999 at 2 kHz)."""
    return math.exp(-float(period) / DECAY_TIME_LIMIT)


def require_stable(controller: Linearisable, who: str, *, theta: npt.ArrayLike | None = None) -> float:
    """The spectral radius of ``controller``'s loop at ``theta``, or :class:`UnstableGainsError` if
    it is not below :func:`spectral_radius_limit` at the controller's period."""
    pose = controller.belief.robot.home if theta is None else finite_vector(theta, 5, "theta")
    radius = closed_loop_spectral_radius(controller, theta=pose)
    limit = spectral_radius_limit(controller.period)
    if not radius < limit:
        raise UnstableGainsError(
            f"{who}'s gains are unstable on the believed model at {np.rad2deg(pose).round(2).tolist()} deg: the "
            f"discrete closed loop (one-period delay, rate filter, tendons) has a pole at |z| = {radius:.4f}, "
            f"not below {limit:.6f} (a decay slower than {DECAY_TIME_LIMIT} s at {controller.period:g} s a period); "
            "lower kp/kd (see obr_pin.control.gains) or check_stability=False to build it anyway",
            spectral_radius=radius,
            limit=limit,
            theta=pose.copy(),
        )
    return radius
