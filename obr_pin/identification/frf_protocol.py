"""The thesis's frequency-response protocol (ch. V.1) as independent experiments.

Per axis and frequency one :class:`~obr_pin.experiment.protocol.Experiment`: settle at a pose,
``zero_duration`` of holding (thesis: 30 s), then ``sine_duration`` of a sinusoidal motor torque
on the excited axis (thesis: 30 s), at 100 log-spaced frequencies between 1 and 100 Hz (thesis).

**Input and output.** The input is the motor torque the amplifier applied to the excited axis
(``Recording.applied``, [N m] at the motor shaft), the output its encoder's motor angle
(``counts * 2 pi / counts_per_revolution`` [rad]): a collocated pair that needs no belief about
gear ratios or the encoder zero, and what :func:`obr_pin.sim.linear.collocated_frf` describes.

**Holding.** Every axis runs a PD on its encoder angle around the pose, with the nominal
model's gravity torque at the pose as a constant feed-forward (:class:`SineDwellController`).
The held axes get a stiff PD (they are part of the plant the excited axis sees). The excited axis
gets a low-bandwidth PD (``hold_bandwidth``, about 1 Hz with the nominal inertia), enough to stop
it drifting under gravity-model error and asymmetric friction, and the sine is added to its torque.
Its FRF is estimated from the *applied* torque, not the sine: in closed loop, y = G u holds for
the total input u whatever the feedback adds, so Y(w) / U(w) = G(jw) exactly when nothing but the
excitation drives the loop. Noise fed back by the PD would correlate u with it and bias Y/U towards
-1/C; here the loop's only noise is encoder quantisation and friction, and one DFT bin over many
periods keeps only what is coherent with the excitation.

**Amplitudes.** The sine amplitude at f is the torque that moves the excited link by
``motion_amplitude`` (3 deg) in the nominal closed loop (nominal link inertia plus reflected rotor,
nominal gravity stiffness, the hold PD), capped at ``torque_fraction`` of the drive's continuous
torque less the gravity hold (so the amplifier never limits and the motor stays within its thermal
rating). Tendon resonances add motion above the cap frequency, but at the motor, where the link
barely moves. The cap binds from about 10 Hz on; below it the torque shrinks with f^2 because an
inertia needs torque J w^2 x for a motion x. At 1 Hz a 3 deg motion of a front link takes about
1 mN m, well below the drives' friction (a few mN m): there is no safe amplitude that stays above
friction at the lowest frequencies (the torque into an inertia is fixed by the motion, whatever
the feedback does). Those points come out friction-dominated; their ``distortion`` says so and the
fit weights them down (:mod:`obr_pin.identification.tf_fit`). The protocol's ``friction_ratio``
tells, per experiment, the planned torque over the nominal friction (the bare motors' datasheet
level: the drives' own is a few times more, so the real margin is smaller).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from obr_pin.control.joint_pd import JointPD
from obr_pin.errors import InputError
from obr_pin.experiment.protocol import Experiment, HeldReference
from obr_pin.experiment.signals import AXES, EncoderConversion, Measurement, Reference
from obr_pin.frozen import FrozenDict
from obr_pin.robot import Robot, load
from obr_pin.validation import finite_vector, positive_number

__all__ = ["PROTOCOL_NAME", "FrfProtocol", "SineDwellController", "frf_experiments"]

FloatArray = npt.NDArray[np.float64]
#: ``metadata["protocol"]`` of the experiments (the estimator checks it).
PROTOCOL_NAME = "frf-sine-dwell"


@dataclass(frozen=True)
class FrfProtocol:
    """The settings of a sine-dwell campaign (see the module docstring).

    Attributes:
        frequencies: excitation frequencies [Hz], increasing.
        zero_duration: holding before the sine [s].
        sine_duration: the sine [s].
        settle_fraction: share of the sine the estimator drops as transient [-].
        motion_amplitude: planned link motion of the excited axis [rad].
        torque_fraction: cap of the sine amplitude, as a share of the continuous torque, less the
            gravity hold [-].
        hold_bandwidth: natural frequency of the excited axis's PD loop on the nominal inertia [Hz].
        hold_damping_ratio: its damping ratio [-].
        held_kp, held_kd: PD gains of the held axes [N m/rad], [N m s/rad] (link side).
        rate_cutoff: the PDs' rate filter [Hz].
    """

    frequencies: tuple[float, ...]
    zero_duration: float = 30.0
    sine_duration: float = 30.0
    settle_fraction: float = 1.0 / 6.0
    motion_amplitude: float = math.radians(3.0)
    torque_fraction: float = 0.9
    hold_bandwidth: float = 1.0
    hold_damping_ratio: float = 0.7
    held_kp: float = 5.0
    held_kd: float = 0.1
    rate_cutoff: float = 10.0

    def __post_init__(self) -> None:
        values = np.asarray(self.frequencies, dtype=float)
        if values.ndim != 1 or values.size < 1 or not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise InputError(f"frequencies must be positive finite numbers [Hz], not {self.frequencies!r}")
        if np.any(np.diff(values) <= 0):
            raise InputError("frequencies must be strictly increasing")
        if values[-1] >= 250.0:
            raise InputError(f"frequencies must stay well below the 500 Hz Nyquist frequency, not {values[-1]} Hz")
        object.__setattr__(self, "frequencies", tuple(float(f) for f in values))
        for name in ("zero_duration", "sine_duration", "motion_amplitude", "hold_bandwidth", "rate_cutoff"):
            positive_number(getattr(self, name), name, "a positive number")
        for name in ("settle_fraction", "torque_fraction", "hold_damping_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 < value < 1.0 + (name == "hold_damping_ratio")):
                raise InputError(f"{name} must be in (0, 1), not {value!r}")
        for name in ("held_kp", "held_kd"):
            if not (isinstance(getattr(self, name), int | float) and getattr(self, name) >= 0):
                raise InputError(f"{name} must be >= 0, not {getattr(self, name)!r}")
        if (1.0 - self.settle_fraction) * self.sine_duration * values[0] < 2.0:
            raise InputError(
                f"the analysed part of the sine ({(1 - self.settle_fraction) * self.sine_duration:g} s) must hold "
                f"at least 2 periods of the lowest frequency ({values[0]:g} Hz)"
            )

    @classmethod
    def thesis(cls) -> FrfProtocol:
        """Thesis ch. V.1: 100 log-spaced frequencies 1-100 Hz, 30 s holding, 30 s sine."""
        return cls(tuple(np.geomspace(1.0, 100.0, 100)))

    @classmethod
    def quick(cls, count: int = 20) -> FrfProtocol:
        """For tests and quick runs: ``count`` log-spaced frequencies 1-160 Hz, 0.5 s holding, 3 s
        sine, the first third of it dropped (the slowest transient, the hold loop's, decays in about
        0.3 s). The band goes past the thesis's 100 Hz because the drawn robots' tendon resonances
        reach ~135 Hz (front axes, +15 % on their stiffness). The 2/4 fit is still not robust on
        every robot with a quick grid (a resonance that friction damps to a few dB between two points
        can be fitted as a real pole pair): docs/frf_identification.md has the seeds it misses."""
        return cls(tuple(np.geomspace(1.0, 160.0, count)), zero_duration=0.5, sine_duration=3.0, settle_fraction=1 / 3)

    @property
    def duration(self) -> float:
        """One experiment's robot time [s]."""
        return self.zero_duration + self.sine_duration


class SineDwellController:
    """PD around a pose with a constant feed-forward on every axis, plus a sine on one.

    Motor torque (5,) [N m]: the :class:`~obr_pin.control.JointPD` law (no model gravity, the
    feed-forward ``bias``) plus ``amplitude sin(2 pi frequency (t - start))`` on ``axis`` (1-5) for
    t >= ``start``. Picklable: the model it needs (for the PD's checks only) is built from
    ``load_arguments`` in the process that runs it, once per process.

    Args:
        load_arguments: the nominal model's ``obr_pin.load`` arguments.
        gear_ratio: the ratios the software believes (5,) [-].
        kp, kd: PD gains (5,) link side.
        bias: constant link torques (5,) [N m] (the nominal gravity torque at the pose).
        axis: the excited axis (1-5).
        frequency: [Hz]; amplitude: [N m, motor side]; start: [s] from the run's start.
        period: control period [s]; rate_cutoff: the PD's rate filter [Hz].
    """

    def __init__(
        self,
        load_arguments: Mapping[str, float],
        gear_ratio: npt.ArrayLike,
        kp: npt.ArrayLike,
        kd: npt.ArrayLike,
        bias: npt.ArrayLike,
        *,
        axis: int,
        frequency: float,
        amplitude: float,
        start: float,
        period: float = 1e-3,
        rate_cutoff: float = 50.0,
    ) -> None:
        if axis not in range(1, AXES + 1):
            raise InputError(f"axis must be 1-5, not {axis!r}")
        self.axis = axis
        self.frequency = positive_number(frequency, "frequency", "in Hz")
        if not (isinstance(amplitude, int | float) and math.isfinite(amplitude) and amplitude >= 0):
            raise InputError(f"amplitude must be a finite torque >= 0 [N m], not {amplitude!r}")
        self.amplitude = float(amplitude)
        self.start = float(start)
        self.pd = JointPD(
            _robot(tuple(sorted(dict(load_arguments).items()))),
            gear_ratio,
            kp=kp,
            kd=kd,
            period=period,
            rate_cutoff=rate_cutoff,
            gravity="none",
            bias=bias,
        )
        self.period = self.pd.period
        self._omega = 2.0 * math.pi * self.frequency

    def reset(self) -> None:
        self.pd.reset()

    def update(self, t: float, measurement: Measurement, reference: Reference) -> FloatArray:
        command = self.pd.update(t, measurement, reference)
        if t >= self.start - 1e-9:
            command[self.axis - 1] += self.amplitude * math.sin(self._omega * (t - self.start))
        return command


@functools.lru_cache(maxsize=4)
def _robot(arguments: tuple[tuple[str, float], ...]) -> Robot:
    return load(rotor_as_armature=False, **dict(arguments))  # type: ignore[arg-type]


@dataclass(frozen=True)
class _AxisPlan:
    """What the nominal model says about one axis at the pose (link side)."""

    inertia: float  # link inertia plus reflected rotor [kg m^2]
    gravity_stiffness: float  # dG_i/dtheta_i [N m/rad]
    kp: float
    kd: float
    amplitude_cap: float  # [N m, motor side]
    friction: float  # nominal Coulomb level [N m, motor side]
    gear_ratio: float


def frf_experiments(
    conversion: EncoderConversion,
    *,
    protocol: FrfProtocol | None = None,
    axes: Sequence[int] = (1, 2, 3, 4, 5),
    pose: npt.ArrayLike | None = None,
    nominal_parameters: Any = None,
) -> list[Experiment]:
    """The protocol's experiments, axis by axis, frequency by frequency (``len(axes) x
    len(frequencies)``, each independent: it settles at the pose first).

    Args:
        conversion: the software's encoder conversion (design or calibrated); the pose is read
            through it and the PD runs on its angles.
        protocol: the settings (default :meth:`FrfProtocol.thesis`).
        axes: axes to excite (1-5).
        pose: link angles (5,) [rad] as the conversion reads them (default: the model's home, the
            middle of every axis's range).
        nominal_parameters: the design knowledge (default ``obr_pin.sim.parameters.nominal()``):
            model, rotor inertias, friction levels, drive limits.

    Returns:
        Experiments named ``frf-axis{a}-{k:03d}`` with metadata ``protocol``, ``axis``,
        ``frequency_hz``, ``amplitude_nm``, ``zero_duration``, ``sine_duration``,
        ``settle_fraction``, ``pose``, ``hold_kp``, ``hold_kd``, ``rate_cutoff``, ``friction_ratio``.
    """
    from obr_pin.sim.parameters import PlantParameters, nominal

    protocol = FrfProtocol.thesis() if protocol is None else protocol
    if not isinstance(protocol, FrfProtocol):
        raise InputError(f"protocol must be an FrfProtocol, not {type(protocol).__name__}")
    if not isinstance(conversion, EncoderConversion):
        raise InputError(f"conversion must be an EncoderConversion, not {type(conversion).__name__}")
    axes = tuple(axes)
    if not axes or any(a not in range(1, AXES + 1) for a in axes) or len(set(axes)) != len(axes):
        raise InputError(f"axes must be distinct numbers 1-5, not {axes!r}")
    params = nominal() if nominal_parameters is None else nominal_parameters
    if not isinstance(params, PlantParameters):
        raise InputError(f"nominal_parameters must be PlantParameters, not {type(params).__name__}")
    arguments = FrozenDict(dict(params.load_arguments))
    robot = _robot(tuple(sorted(arguments.items())))
    theta = robot.home.copy() if pose is None else finite_vector(pose, AXES, "pose")
    mass = robot.mass_matrix(theta)
    gravity = robot.gravity_torque(theta)
    gear = conversion.gear_ratio
    inertia = np.diag(mass) + params.drive.rotor_inertia / gear**2
    step = 1e-6
    stiffness = np.array(
        [
            (robot.gravity_torque(theta + step * e)[i] - robot.gravity_torque(theta - step * e)[i]) / (2 * step)
            for i, e in enumerate(np.eye(AXES))
        ]
    )
    plans = {}
    for axis in axes:
        i = axis - 1
        omega = 2 * math.pi * protocol.hold_bandwidth
        kp = inertia[i] * omega**2
        kd = 2 * protocol.hold_damping_ratio * inertia[i] * omega
        cap = protocol.torque_fraction * params.amplifier.continuous_torque[i] - abs(gear[i] * gravity[i])
        if cap <= 0:
            raise InputError(f"axis {axis}: the gravity hold leaves no torque for the sine at this pose")
        plans[axis] = _AxisPlan(
            float(inertia[i]), float(stiffness[i]), float(kp), float(kd), float(cap),
            float(np.mean(params.friction.coulomb[i])), float(gear[i]),
        )  # fmt: skip
    experiments = []
    held_command = gear * gravity
    for axis in axes:
        plan = plans[axis]
        kp = np.full(AXES, protocol.held_kp)
        kd = np.full(AXES, protocol.held_kd)
        kp[axis - 1], kd[axis - 1] = plan.kp, plan.kd
        for k, frequency in enumerate(protocol.frequencies):
            amplitude = _amplitude(plan, frequency, protocol.motion_amplitude)
            controller = functools.partial(
                SineDwellController,
                arguments,
                gear.copy(),
                kp.copy(),
                kd.copy(),
                gravity.copy(),
                axis=axis,
                frequency=frequency,
                amplitude=amplitude,
                start=protocol.zero_duration,
                rate_cutoff=protocol.rate_cutoff,
            )
            metadata: dict[str, Any] = {
                "protocol": PROTOCOL_NAME,
                "axis": axis,
                "frequency_hz": frequency,
                "amplitude_nm": amplitude,
                "zero_duration": protocol.zero_duration,
                "sine_duration": protocol.sine_duration,
                "settle_fraction": protocol.settle_fraction,
                "pose": theta.tolist(),
                "hold_kp": kp.tolist(),
                "hold_kd": kd.tolist(),
                "rate_cutoff": protocol.rate_cutoff,
                "friction_ratio": amplitude / plan.friction if plan.friction > 0 else math.inf,
            }
            experiments.append(
                Experiment(
                    name=f"frf-axis{axis}-{k:03d}",
                    duration=protocol.duration,
                    controller=controller,
                    reference=HeldReference(theta),
                    conversion=conversion,
                    start=theta,
                    held_command=held_command,
                    metadata=metadata,
                )
            )
    return experiments


def _amplitude(plan: _AxisPlan, frequency: float, motion: float) -> float:
    """Motor torque amplitude [N m] for a link motion ``motion`` [rad] in the nominal hold loop
    (link impedance kp + k_g - J w^2 + j kd w), capped (module docstring)."""
    omega = 2 * math.pi * frequency
    impedance = abs(complex(plan.kp + plan.gravity_stiffness - plan.inertia * omega**2, plan.kd * omega))
    return float(min(plan.amplitude_cap, plan.gear_ratio * motion * impedance))
