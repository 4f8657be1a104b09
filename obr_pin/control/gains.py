"""The gains: this library's defaults, and what the thesis's unitless Tables 4 and 6 can mean.

**Units here.** Every controller takes link-side SI gains: Kp [N m/rad], Ki [N m/(rad s)], Kd
[N m s/rad] acting on the angles the motors read (``measurement.theta``), giving link torques that
become motor torques through the gear ratio (u = r tau).

**Defaults** (:data:`DEFAULT_KP`, :data:`DEFAULT_KI`, :data:`DEFAULT_KD`,
:data:`DEFAULT_RATE_CUTOFF`) were chosen per axis on the design model linearised at home (one
period of delay, zero-order hold, tendons of the design stiffness and 5 % damping): gain margins
of 5 dB or more on every axis and phase margins of 23 deg or more at home (22 deg at the
insertion poses of the test path, with the integral), and stable with at least 3 dB and 20 deg
with the tendon stiffness 30 % off either way (the design estimate's uncertainty;
``tests/control/test_stability.py`` pins them). A 2 kHz loop would double the front axes' gain
margin (5.3 -> 10.2 dB at these gains) and let their Kp go from 5 to 8-12 N m/rad. The front
axes 1, 2 are the tight ones: their tendon modes near 115 Hz see 1.5 periods of delay (~60 deg),
so their D action needs a 10 Hz rate filter and their Kp stays near 5; axis 3's heavy back stage
takes Kp 16 with a large filtered Kd; the back axes 4, 5, whose tendon modes lie at 35-40 Hz where
the delay costs little, damp them best with the raw rate.

**The thesis's gains.** Tables 4 (PID + gravity: Kp 300-900, Ki 5-6, Kd 3-6) and 6 (computed
torque: Kp 200-300, Kd 4) come without units. :data:`READINGS` lists the readings a reader might
assume (torque at the link or at the motor, in N m or mN m; angle in rad or deg of the link or of
the motor, or motor encoder counts), each turned into link-side SI by :func:`thesis_gains`;
:func:`study_readings` gives each reading's verdict on the believed model (spectral radius,
margins) and, with a rig, on the robot (tracking, saturated share, crashes).

The reading taken (:data:`CHOSEN_READING`) is **link torque in mN m per degree of link angle**
(Kp [mN m/deg], Ki [mN m/(deg s)], Kd [mN m s/deg]): the thesis's own units (Table 7 gives the
axes' errors in degrees, ch. III the motors' torques in mN m), and it makes Table 6 Kp 11.5-17.2
N m/rad, Kd 0.23 N m s/rad, the size of this robot's stable gains on axis 3 and the back axes. On
the simulated robot, with the truth as belief, Table 6 so read tracks the shortened test path at
about 0.24 mm RMS of the thesis's tip metric without saturating, and Table 4 at about 0.9 mm (the
thesis: 0.678 and 1.56 mm). Every reading in N m saturates the drives (Table 6 as link-side SI 99 %
of a path, 12 mm RMS). The evidence does not single the reading out: mN m of motor torque per
motor radian (Table 6: Kp 23-47) and mN m of link torque per motor radian (Kp 2.2-3.8) also run
without saturating. Under every reading that is not soft, the thesis's front-axis Kd is beyond the
delay limit of the frictionless model (a pole at |z| = 1.06-1.08 for the reading taken): stiction hides
it on the path, which does not move axes 1, 2. ``tests/control/test_gains.py`` pins these verdicts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError

if TYPE_CHECKING:
    from obr_pin.control.belief import Belief
    from obr_pin.experiment.protocol import Rig

__all__ = [
    "DEFAULT_FRICTION_ERROR_RATE",
    "DEFAULT_KD",
    "DEFAULT_KI",
    "DEFAULT_KP",
    "DEFAULT_RATE_CUTOFF",
    "READINGS",
    "THESIS_TABLES",
    "GainReading",
    "study_readings",
    "thesis_gains",
]

FloatArray = npt.NDArray[np.float64]

#: Proportional gains per axis [N m/rad, link side] (see the module docstring).
DEFAULT_KP = (5.0, 5.0, 16.0, 20.0, 20.0)
#: Derivative gains per axis [N m s/rad, link side].
DEFAULT_KD = (0.15, 0.15, 0.9, 0.35, 0.35)
#: Integral gains per axis [N m/(rad s), link side] of the PID: a corner Ki / Kp of 5-6 rad/s, about a
#: fifth of each axis's closed-loop bandwidth, so the integral costs little phase at the crossover.
DEFAULT_KI = (30.0, 30.0, 64.0, 100.0, 100.0)
#: Rate filter cutoffs per axis [Hz] (None: the raw difference).
DEFAULT_RATE_CUTOFF: tuple[float | None, ...] = (10.0, 10.0, 10.0, None, None)
#: The friction compensation's error rate lambda [1/s] (:class:`~obr_pin.control.computed_torque.ComputedTorque`,
#: :class:`~obr_pin.control.stretch_compensated.StretchCompensated`): the friction law is evaluated at the
#: demanded motor speed (dtheta_ref + lambda e) / r instead of the reference's (e in link radians, so
#: lambda e / r = lambda e_motor). The law's sign ramp tanh(w / w_reg) then reaches 76 % of the
#: stiction at a motor error of w_reg / lambda: 2.5 mrad with the identified laws' w_reg = 0.05 rad/s,
#: 0.8 count of the 2000-count encoders, so a motor that stiction holds inside the PD's band
#: F_s / (r Kp) gets the torque to break away once it reads a count off (85 % of F_s). The ramp's
#: width follows the belief's w_reg: a law with another regularisation speed moves it. The rate was
#: chosen on the insertion path over drawn robots (issue 12's notes): 80/s switched fully on the
#: count's step and chattered the front axes' commands several times more for a few hundredths of a
#: mm of tip; at 20/s the band is gone (``examples/computed_torque_ablation.py`` measures what it buys).
DEFAULT_FRICTION_ERROR_RATE = 20.0

#: The thesis's gain tables, as printed (unitless): Table 4 (PID + gravity), Table 6 (computed torque).
THESIS_TABLES: Mapping[str, Mapping[str, tuple[float, ...]]] = {
    "pid_gravity": {"kp": (500, 700, 900, 300, 800), "ki": (6, 6, 5, 5, 5), "kd": (3, 5, 6, 3, 6)},
    "computed_torque": {"kp": (200, 200, 300, 200, 200), "kd": (4, 4, 4, 4, 4)},
}

_DEG = 180.0 / math.pi  # a gain per degree is 57.3 times the same number per radian


@dataclass(frozen=True)
class GainReading:
    """One reading of a unitless gain: the torque's side and unit, the angle's side and unit.

    Attributes:
        name: a short key, e.g. ``"link mN m/deg"``.
        torque_side: ``"link"`` or ``"motor"`` (where the torque acts).
        torque_unit: N m per unit of torque (1 or 1e-3).
        angle_side: ``"link"`` or ``"motor"`` (whose angle the error is).
        angle_unit: ``"rad"``, ``"deg"`` or ``"count"`` (encoder counts).
    """

    name: str
    torque_side: str
    torque_unit: float
    angle_side: str
    angle_unit: str

    def factor(self, gear_ratio: FloatArray, counts_per_revolution: int) -> FloatArray:
        """(5,) link-side SI gain per thesis unit: K_SI = factor x K_thesis. A motor torque u is a
        link torque u / r; a motor angle error is e_link / r; a (motor encoder) count is
        2 pi / cpr of motor angle."""
        factor = np.full(5, self.torque_unit)
        if self.torque_side == "motor":
            factor = factor / gear_ratio  # tau_link = u / r
        if self.angle_unit == "deg":
            factor = factor * _DEG
        elif self.angle_unit == "count":
            factor = factor / (2 * math.pi / counts_per_revolution)  # per motor count
        if self.angle_side == "motor" or self.angle_unit == "count":
            factor = factor / gear_ratio  # e_motor = e_link / r
        return factor


def _readings() -> tuple[GainReading, ...]:
    readings = []
    for torque_side in ("link", "motor"):
        for torque_name, unit in (("N m", 1.0), ("mN m", 1e-3)):
            for angle in ("rad", "deg"):
                for angle_side in ("link", "motor"):
                    name = f"{torque_side} {torque_name}/{angle_side} {angle}"
                    readings.append(GainReading(name, torque_side, unit, angle_side, angle))
            readings.append(GainReading(f"{torque_side} {torque_name}/count", torque_side, unit, "motor", "count"))
    return tuple(readings)


#: Every reading considered (20: torque at link or motor, N m or mN m; angle rad or deg of link or motor,
#: or motor encoder counts). Some coincide in SI (link torque per motor angle = motor torque per link angle).
READINGS: tuple[GainReading, ...] = _readings()
#: The reading chosen (see the module docstring).
CHOSEN_READING = "link mN m/link deg"


def reading(name: str) -> GainReading:
    """The reading called ``name`` (one of :data:`READINGS`)."""
    for candidate in READINGS:
        if candidate.name == name:
            return candidate
    raise InputError(f"unknown gain reading {name!r}; known: {[r.name for r in READINGS]}")


def thesis_gains(
    table: str,
    name: str = CHOSEN_READING,
    *,
    gear_ratio: npt.ArrayLike | None = None,
    counts_per_revolution: int = 2000,
) -> dict[str, FloatArray]:
    """The thesis's gains of ``table`` (``"pid_gravity"``: Table 4, ``"computed_torque"``: Table 6)
    in link-side SI under reading ``name``: ``{"kp": [N m/rad], "kd": [N m s/rad], "ki": [N m/(rad s)]}``
    (ki only for Table 4). ``gear_ratio`` (5,) defaults to the design ratios."""
    from obr_pin.sim.parameters import DESIGN_GEAR_RATIO

    if table not in THESIS_TABLES:
        raise InputError(f"table must be one of {list(THESIS_TABLES)}, not {table!r}")
    ratio = np.array(DESIGN_GEAR_RATIO if gear_ratio is None else gear_ratio, dtype=float)
    if ratio.shape != (5,) or not np.all(np.isfinite(ratio)) or np.any(ratio <= 0):
        raise InputError(f"gear_ratio must be 5 positive numbers, not {gear_ratio!r}")
    factor = reading(name).factor(ratio, counts_per_revolution)
    return {key: factor * np.array(values, dtype=float) for key, values in THESIS_TABLES[table].items()}


def study_readings(
    belief: Belief,
    table: str,
    *,
    readings: Sequence[str] | None = None,
    rig_factory: Callable[[], Rig] | None = None,
    trajectory: Any = None,
) -> list[dict[str, Any]]:
    """What each reading of ``table``'s gains does: on the believed model (spectral radius, per-axis
    gain and phase margins at home) and, with ``rig_factory`` (a fresh rig per reading) and a
    ``trajectory``, on the robot (:func:`~obr_pin.control.insertion.run_insertion` metrics: tracking
    error, saturated share, crash events). The controller is the table's (PID + gravity or computed
    torque) with the thesis's gains, the raw rate (the thesis names no filter), no stability check.

    Returns:
        one dict per reading: ``reading``, ``kp``/``kd``/``ki`` [SI], ``spectral_radius``,
        ``gain_margin_db``, ``phase_margin_deg`` (5 each) and, with a rig, ``metrics``.
    """
    from obr_pin.control.computed_torque import ComputedTorque
    from obr_pin.control.insertion import run_insertion
    from obr_pin.control.pid_gravity import PIDGravity

    names = [r.name for r in READINGS] if readings is None else list(readings)
    rows: list[dict[str, Any]] = []
    for name in names:
        gains = thesis_gains(table, name, gear_ratio=belief.gear_ratio,
                             counts_per_revolution=belief.conversion.counts_per_revolution)  # fmt: skip
        if table == "pid_gravity":
            controller: Any = PIDGravity(belief, kp=gains["kp"], ki=gains["ki"], kd=gains["kd"], rate_cutoff=None,
                                         check_stability=False)  # fmt: skip
        else:
            controller = ComputedTorque(belief, kp=gains["kp"], kd=gains["kd"], rate_cutoff=None, check_stability=False)
        margins = controller.margins()
        row: dict[str, Any] = {
            "reading": name,
            **{key: value.tolist() for key, value in gains.items()},
            "spectral_radius": margins.spectral_radius,
            "stable": margins.stable,
            "gain_margin_db": margins.gain_margin_db.tolist(),
            "phase_margin_deg": margins.phase_margin_deg.tolist(),
        }
        if rig_factory is not None and trajectory is not None:
            _, metrics = run_insertion(rig_factory(), controller, trajectory, belief=belief, name="gain-reading",
                                       check_stability=False)  # fmt: skip
            row["metrics"] = metrics
        rows.append(row)
    return rows
