"""Homing and limits: the axes' stops (the thesis's limit positions, ch. V.2) and the encoder offsets.

Protocol (:func:`protocol`): for each stop, the other axes go to a companion pose chosen on the
model to keep every passive joint clear while the axis sweeps from 4.5 deg inside its nominal
limit to 4 deg beyond it (true stops lie within a few degrees of the nominal ones); the axis then
approaches at ``speed_deg`` (far below the 20 deg/s that damages a stop) with its push torque
bounded (:class:`~obr_pin.identification.push.StopPush`), presses alternately at two levels and
backs off. A stop that no companion pose makes safe to touch is not approached, and the protocol
says so (axis 3: with the needle in the front gimbal, the gimbals or the needle's slide reach
their ends near -45 and +28 deg, before the axis-3 stops at about +-50 deg).

At rest on a stop, with stop force F, tendon torque tau, gravity torque G and stop stiffness k_s
(lower stop: the stop pushes up, tau + F = G; upper: tau - F = G), the link sits at

.. math::

    \\theta = \\theta_s + (\\tau - G) / k_s, \\qquad \\tau = (u - h) / r

with u the applied motor torque and h what the motor's static friction holds. The press segments
and the approach before contact (free motion near the limits, where the gravity load differs most
from a sweep's) go into the sweep fit (:func:`obr_pin.identification.gear_ratio.fit_gear_ratios`):
there the encoders (through the tendon stretch s tau) and the markers measure each segment's link
angle, and the presses' commanded loads separate the tendon stiffness from the encoder offset.
The stop angle is where contact begins, zero stop force: :func:`fit_stops` extrapolates each
segment there and propagates the fit's covariance, the stop stiffness's prior and the gravity
model's uncertainty. Biases accounted for: tendon stretch (the encoders sit on the motors), stop
compliance, gravity, the holding friction (a nuisance per segment). :func:`rehome` finds the
encoder offsets after a later power-up from presses on the calibrated stops, without motion capture.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from obr_pin.errors import DataError, InputError, ObrPinError
from obr_pin.experiment import EncoderConversion, Experiment, Recording, ReferenceTable
from obr_pin.frozen import frozen
from obr_pin.identification.gear_ratio import FRICTION_PRIOR, HOLDING_SPREAD, GearRatioEstimate
from obr_pin.identification.motion import minimum_jerk, path_margin, pose_margin
from obr_pin.identification.push import StopPush, contact_time
from obr_pin.robot import Robot

__all__ = ["STOP_STIFFNESS_PRIOR", "StopEstimate", "fit_stops", "protocol", "reached", "rehome", "stop_pose"]

FloatArray = npt.NDArray[np.float64]

#: Relative one-sigma width of the prior on the stop compliance about the design stiffness (chosen:
#: a polymer bumper's stiffness is known to a few tens of percent).
STOP_STIFFNESS_PRIOR = 0.3
#: How far inside the nominal limit an approach starts, and how far beyond it the reference runs
#: [deg]: the true stops lie within +-3 deg of the nominal ones (chosen: what the thesis-era
#: assembly tolerates); beyond a stop 3 deg out, the reference still runs 2 deg on, enough for
#: the contact to show through the tendon's stretch (:data:`~obr_pin.identification.push.CONTACT_LAG`).
APPROACH_INSIDE_DEG, APPROACH_BEYOND_DEG = 4.5, 5.0
_SIDES = {"lower": -1, "upper": 1}


@dataclass(frozen=True)
class StopEstimate:
    """The stops of the five axes [rad], link side, where contact begins.

    Attributes:
        lower, upper: (5,) stop angles (where not measured: the nominal limit).
        sigma_lower, sigma_upper: (5,) one sigma (where not measured: the nominal limit's spread).
        measured: (5, 2) whether each (lower, upper) stop was measured.
        holding: (5, 2) mean torque the motors' static friction held in the press segments [N m,
            motor side] (NaN where not measured).
        spread: (5, 2) standard deviation of the segments' stop angles [rad] (a consistency check of
            the stop model; NaN where not measured).
        notes: why a stop was not measured.
    """

    lower: FloatArray
    upper: FloatArray
    sigma_lower: FloatArray
    sigma_upper: FloatArray
    measured: npt.NDArray[np.bool_]
    holding: FloatArray
    spread: FloatArray
    notes: tuple[str, ...] = ()


def stop_pose(
    robot: Robot,
    axis: int,
    side: str,
    *,
    margin_deg: float = 12.0,
    inside_deg: float = APPROACH_INSIDE_DEG,
    beyond_deg: float = APPROACH_BEYOND_DEG,
    samples: int = 160,
    seed: int = 0,
) -> FloatArray | None:
    """A companion pose (5,) [rad] for pressing ``axis`` (1-5) on its ``side`` (``"lower"`` or
    ``"upper"``) stop: the axis at its nominal limit, the others where the whole approach (from
    ``inside_deg`` inside to ``beyond_deg`` beyond) keeps ``margin_deg`` of clearance from every
    other limit (random search about home, then a coordinate search); None if none was found."""
    if side not in _SIDES:
        raise InputError(f"side must be 'lower' or 'upper', not {side!r}")
    i, sign = axis - 1, _SIDES[side]
    limit = (robot.theta_lower if sign < 0 else robot.theta_upper)[i]
    rng = np.random.default_rng([seed, axis, sign + 1])

    def ends(pose: FloatArray) -> tuple[FloatArray, FloatArray]:
        inside, beyond = pose.copy(), pose.copy()
        inside[i] = limit - sign * math.radians(inside_deg)
        beyond[i] = limit + sign * math.radians(beyond_deg)
        return inside, beyond

    def score(pose: FloatArray) -> float:
        a, b = ends(pose)
        if pose_margin(robot, a).worst(exclude=(i,)) < 0.0:
            return -math.inf
        return path_margin(robot, a, b, exclude=(i,))

    best, best_score = None, -math.inf
    for _ in range(samples):
        pose = robot.home + rng.uniform(-1.0, 1.0, 5) * math.radians(40.0)
        pose[i] = limit
        value = score(pose)
        if value > best_score:
            best, best_score = pose, value
    if best is None or best_score == -math.inf:
        return None
    step = math.radians(4.0)
    for _ in range(3):  # a few rounds of coordinate search to centre it
        for j in range(5):
            if j == i:
                continue
            for delta in (step, -step):
                trial = best.copy()
                trial[j] += delta
                value = score(trial)
                if value > best_score:
                    best, best_score = trial, value
        step /= 2.0
    return best if best_score >= math.radians(margin_deg) else None


def protocol(
    robot: Robot,
    conversion: EncoderConversion,
    *,
    stops: Sequence[tuple[int, str]] | None = None,
    speed_deg: float = 6.0,
    levels: Sequence[float] = (0.5, 0.3, 0.15, 0.3, 0.5, 0.3),
    approach_limit: float = 0.25,
    segment: float = 0.7,
    ramp: float = 0.15,
    margin_deg: float = 12.0,
    inside_deg: float = APPROACH_INSIDE_DEG,
    beyond_deg: float = APPROACH_BEYOND_DEG,
    capture: bool = True,
    kp: float = 20.0,
    kd: float = 0.15,
    period: float = 1e-3,
) -> tuple[list[Experiment], list[str]]:
    """Experiments that press each stop (module docstring), and notes on the stops left out.

    Args:
        robot: the nominal model (limits, passive joints, gravity feed-forward).
        conversion: the calibrated conversion (the approaches start 4.5 deg inside the nominal limits,
            so the software must know where its links are to much better than that).
        stops: (axis 1-5, ``"lower"``/``"upper"``) to press; default all ten.
        speed_deg: approach speed [deg/s] (peak of the minimum-jerk approach).
        levels: the press levels in turn [N m, link side, beyond gravity], each held ``segment``
            [s]. The lowest must keep the link on its stop whatever the nominal gravity's error
            and the motor's friction (together up to ~0.1 N m), or the link lifts off and meets
            the stop again; some level must be reached from above and from below (the friction's
            hysteresis there tells the friction from the tendon's compliance).
        approach_limit: the torque limit while approaching [N m, link side].
        segment: duration of each press segment [s].
        ramp: time over which the limit moves from one level to the next [s].
        margin_deg: clearance of the companion poses [deg].
        inside_deg, beyond_deg: where the approach starts inside the nominal limit and how far
            beyond it the reference runs [deg]: the inside distance must exceed the stops' spread
            plus what the conversion may be off (after a new power-up, the offsets' few degrees).
        capture: record motion capture (optical stop angles).
        kp, kd: the controller's PD gains (link side).
        period: the rig's control period [s].
    """
    if not 0.0 < speed_deg < 10.0:
        raise InputError(f"speed_deg must be in (0, 10) deg/s (stops are damaged at 20), not {speed_deg!r}")
    sequence = tuple(float(v) for v in levels)
    if len(sequence) < 2 or min(sequence) <= 0.0:
        raise InputError(f"levels must be two or more positive torques [N m], not {levels!r}")
    if not any(a > b for a, b in zip((approach_limit, *sequence), sequence, strict=False)) or not any(
        a < b for a, b in zip((approach_limit, *sequence), sequence, strict=False)
    ):
        raise InputError("levels must both load and unload the stop (the friction cannot be told apart otherwise)")
    if not 0.0 < ramp < 0.5 * segment:
        raise InputError(f"ramp must be in (0, segment / 2) [s], not {ramp!r}")
    wanted = stops if stops is not None else [(a, s) for a in range(1, 6) for s in ("lower", "upper")]
    experiments, notes = [], []
    for axis, side in wanted:
        pose = stop_pose(robot, axis, side, margin_deg=margin_deg, inside_deg=inside_deg, beyond_deg=beyond_deg)
        if pose is None:
            notes.append(
                f"axis {axis} {side} stop not approached: no pose keeps {margin_deg:g} deg clear of the passive "
                "limits (gimbals, needle slide, rhombus openings) over the approach"
            )
            continue
        i, sign = axis - 1, _SIDES[side]
        limit = (robot.theta_lower if sign < 0 else robot.theta_upper)[i]
        inside, beyond = pose.copy(), pose.copy()
        inside[i] = limit - sign * math.radians(inside_deg)
        beyond[i] = limit + sign * math.radians(beyond_deg)
        speed = np.full(5, math.radians(speed_deg))
        approach, _ = minimum_jerk(np.array([inside, beyond]), speed=speed, period=period)
        back, _ = minimum_jerk(np.array([beyond, inside]), speed=2 * speed, period=period)
        pressing = round(len(sequence) * segment / period)
        rest = round(0.3 / period)
        theta = np.vstack([approach.theta, np.tile(beyond, (pressing, 1)), back.theta, np.tile(inside, (rest, 1))])
        t_press = len(approach) * period
        segments = [(t_press + k * segment, t_press + (k + 1) * segment) for k in range(len(sequence))]
        schedule = [(0.0, approach_limit), (t_press, approach_limit)]
        for (a, b), level in zip(segments, sequence, strict=True):
            schedule += [(a + ramp, level), (b, level)]
        schedule.append((segments[-1][1] + ramp, max(approach_limit, *sequence)))
        # the motor's last motion before each segment: toward the stop (load) or away (unload)
        previous = approach_limit
        directions = []
        for level in sequence:
            directions.append(sign if level > previous else -sign)
            previous = level
        controller = functools.partial(
            StopPush, robot, conversion.gear_ratio, axis=axis, schedule=tuple(schedule), kp=kp, kd=kd, period=period
        )
        gravity = robot.gravity_torque(inside, check_limits=False)
        experiments.append(
            Experiment(
                f"stop_{axis}_{side}",
                len(theta) * period,
                controller,
                ReferenceTable(theta),
                conversion,
                start=inside,
                held_command=conversion.gear_ratio * gravity,
                capture=capture,
                metadata={
                    "procedure": "homing",
                    "axis": axis,
                    "side": side,
                    "segments": [list(s) for s in segments],
                    "levels": list(sequence),
                    "directions": directions,
                    "approach_deg": [inside_deg, beyond_deg],
                },
            )
        )
    return experiments, notes


def reached(recording: Recording) -> bool:
    """Whether a press recording's axis met its stop (it fell behind its reference); a stop that
    lies beyond the approach leaves a recording that must not be fitted as a press."""
    meta = recording.metadata
    if meta.get("procedure") != "homing":
        raise DataError(f"{recording.name}: not a homing recording (metadata procedure {meta.get('procedure')!r})")
    return contact_time(recording, int(meta["axis"])) is not None


def fit_stops(
    recordings: Sequence[Recording],
    *,
    fit: GearRatioEstimate,
    robot: Robot,
    stop_stiffness: npt.ArrayLike,
    notes: Sequence[str] = (),
    gravity_uncertainty: float = 0.1,
) -> StopEstimate:
    """The stop angles from the press recordings, through the sweep-and-press fit (module docstring).

    For each settled press segment j of a stop, the fit gives the link angle
    theta_j = theta_0 + r phi_j - s tau_j with tau_j = (u_j - h_j)/r (optical and encoder data
    together, the holding torque h_j a nuisance); the stop is where the force vanishes,
    theta_s = mean_j (theta_j - (tau_j - G_j)/k_s), with k_s the design stop stiffness. Its variance
    is the fit's covariance propagated, plus the stop stiffness's prior width and a relative
    ``gravity_uncertainty`` of the nominal G.

    Args:
        recordings: the homing recordings (each must have been in the fit).
        fit: :func:`obr_pin.identification.gear_ratio.fit_gear_ratios` of the sweeps and presses.
        robot: the nominal model (its nominal limits stand where a stop was not measured).
        stop_stiffness: (5,) design stop stiffness [N m/rad] (prior width :data:`STOP_STIFFNESS_PRIOR`).
        notes: reasons for stops not in the recordings (carried into the result).
        gravity_uncertainty: relative one sigma of the nominal model's gravity torque.

    Raises:
        DataError: a recording that is not a homing press, or one the fit did not use.
    """
    k_stop = np.asarray(stop_stiffness, dtype=float)
    if k_stop.shape != (5,) or not np.all(k_stop > 0.0):
        raise InputError(f"stop_stiffness must be 5 positive numbers [N m/rad], not {stop_stiffness!r}")
    lower, upper = robot.theta_lower.copy(), robot.theta_upper.copy()
    spread = math.radians(3.0) / math.sqrt(3.0)  # an unmeasured stop: uniform within +-3 deg of nominal
    sigma = np.full((5, 2), spread)
    measured = np.zeros((5, 2), dtype=bool)
    holding = np.full((5, 2), np.nan)
    residual = np.full((5, 2), np.nan)
    cov = np.asarray(fit.covariance)
    for recording in recordings:
        meta = recording.metadata
        if meta.get("procedure") != "homing":
            raise DataError(f"{recording.name}: not a homing recording (metadata procedure {meta.get('procedure')!r})")
        axis, side = int(meta["axis"]), str(meta["side"])
        if side not in _SIDES or not 1 <= axis <= 5:
            raise DataError(f"{recording.name}: metadata name axis {axis!r} and side {side!r}")
        used = [(j, g) for j, g in enumerate(fit.segments) if g.recording == recording.name]
        if not used:
            raise DataError(f"{recording.name}: none of its press segments is in the fit (was it fitted?)")
        i, column = axis - 1, 0 if side == "lower" else 1
        theta0, r, s = float(fit.theta_at_zero[i]), float(fit.gear_ratio[i]), float(fit.compliance[i])
        c = 1.0 / float(k_stop[i])
        values, jac = [], np.zeros(cov.shape[0])
        d_c, gravity_var = 0.0, 0.0
        n = len(used)
        for j, g in used:
            tau = (g.applied - g.holding) / r
            link = theta0 + r * g.motor - s * tau
            values.append(link - c * (tau - g.gravity))
            jac[i] += 1.0 / n
            jac[5 + i] += (g.motor + (s + c) * tau / r) / n
            jac[10 + i] += -tau / n
            jac[15 + j] += (s + c) / r / n
            d_c += -(tau - g.gravity) / n
            gravity_var += (c * gravity_uncertainty * g.gravity / n) ** 2
        variance = float(jac @ cov @ jac) + (d_c * STOP_STIFFNESS_PRIOR * c) ** 2 + gravity_var
        value = float(np.mean(values))
        (lower if column == 0 else upper)[i] = value
        sigma[i, column] = math.sqrt(variance)
        holding[i, column] = float(np.mean([g.holding for _, g in used]))
        residual[i, column] = float(np.std(values))
        measured[i, column] = True
    return StopEstimate(
        lower=frozen(lower),
        upper=frozen(upper),
        sigma_lower=frozen(sigma[:, 0]),
        sigma_upper=frozen(sigma[:, 1]),
        measured=measured,
        holding=frozen(holding),
        spread=frozen(residual),
        notes=tuple(notes),
    )


def rehome(
    recordings: Sequence[Recording],
    *,
    robot: Robot,
    stops: StopEstimate,
    prior: EncoderConversion,
    compliance: npt.ArrayLike,
    stop_stiffness: npt.ArrayLike,
    prior_sigma: float = math.radians(3.0) / math.sqrt(3.0),
) -> tuple[EncoderConversion, FloatArray, npt.NDArray[np.bool_]]:
    """Encoder offsets after a new power-up, from presses on calibrated stops (no motion capture).

    Each settled press segment j of axis i gives
    ``theta_0 = theta_s + (tau_j - G_j)/k_s + s tau_j - r phi_j`` with ``tau_j = (u_j - h_j)/r``
    and h_j = +f+ or -f- by the sign of the motor's last motion (module docstring): linear in
    (theta_0, f+, f-), solved by least squares over the segments of every press of the axis with
    the priors :data:`~obr_pin.identification.gear_ratio_model.FRICTION_PRIOR` and
    :data:`~obr_pin.identification.gear_ratio_model.HOLDING_SPREAD`. An axis without presses keeps
    ``prior``'s offset (axis 3, whose stops cannot be reached with the needle engaged, needs
    another reference: a pose fixture or motion capture).

    Args:
        recordings: press recordings (:func:`protocol`, run through ``prior``).
        robot: the calibrated model (G at the stop poses).
        stops: the calibrated stops.
        prior: the conversion before homing (the calibrated gear ratios, the offsets assumed).
        compliance: (5,) static tendon compliance s = 1/k [rad/(N m)].
        stop_stiffness: (5,) stop stiffness [N m/rad].
        prior_sigma: one sigma of the prior's offsets [rad] (default: uniform within +-3 deg).

    Returns:
        The conversion, the one sigma of its offsets (5,) [rad] (the stops' uncertainty included),
        and which axes were homed (5,).

    Raises:
        DataError: a recording is not a press, presses a stop never calibrated, or never reached it.
    """
    gear_ratio = prior.gear_ratio
    counts_per_revolution = prior.counts_per_revolution
    ratio = np.asarray(gear_ratio, dtype=float)
    s_all = np.asarray(compliance, dtype=float)
    k_stop = np.asarray(stop_stiffness, dtype=float)
    rows: dict[int, list[tuple[FloatArray, float, float]]] = {}  # axis: (coefficients, value, sigma)
    stop_var: dict[int, list[float]] = {}
    resolution = 2 * math.pi / counts_per_revolution
    for recording in recordings:
        meta = recording.metadata
        if meta.get("procedure") != "homing":
            raise DataError(f"{recording.name}: not a homing recording")
        axis, side = int(meta["axis"]), str(meta["side"])
        i, column = axis - 1, 0 if side == "lower" else 1
        if not stops.measured[i, column]:
            raise DataError(f"axis {axis}'s {side} stop was never calibrated; it cannot home on it")
        stop = float((stops.lower if column == 0 else stops.upper)[i])
        stop_var.setdefault(i, []).append(float((stops.sigma_lower if column == 0 else stops.sigma_upper)[i]) ** 2)
        lever = (s_all[i] + 1.0 / k_stop[i]) / ratio[i]  # [rad per N m of motor torque]
        for (a, b), d in zip(meta["segments"], meta["directions"], strict=True):
            keep = (recording.t >= 0.5 * (a + b)) & (recording.t < b)
            if keep.sum() < 10:
                raise DataError(f"{recording.name}: the press segment {a:.2f}..{b:.2f} s is not in the recording")
            behind = float(np.mean(recording.reference[keep, i] - recording.theta[keep, i]))
            if abs(behind) < math.radians(0.5):
                raise DataError(
                    f"{recording.name}: axis {axis} followed its reference: it never reached its {side} stop"
                )
            phi = float(np.mean(recording.counts[keep, i])) * resolution
            u = float(recording.applied[keep, i].mean())
            pose = recording.reference[keep].mean(axis=0)
            pose[i] = stop
            try:
                gravity = float(robot.gravity_torque(pose, check_limits=False)[i])
            except ObrPinError as error:
                raise DataError(f"{recording.name}: the model cannot close the stop pose ({error})") from None
            # theta_0 + lever * d * f = stop + (u/r - G)/k_s + s u/r - r phi
            value = stop + (u / ratio[i] - gravity) / k_stop[i] + s_all[i] * u / ratio[i] - ratio[i] * phi
            coefficients = np.array([1.0, lever * d if d > 0 else 0.0, lever * d if d < 0 else 0.0])
            sigma = math.hypot(lever * HOLDING_SPREAD, ratio[i] * resolution / math.sqrt(12.0))
            rows.setdefault(i, []).append((coefficients, value, sigma))
    offsets, sigmas = prior.theta_at_zero.copy(), np.full(5, float(prior_sigma))
    homed = np.zeros(5, dtype=bool)
    f_mean, f_sigma = FRICTION_PRIOR
    for i, entries in rows.items():
        design = [c / s for c, _, s in entries]
        design += [np.array([0.0, 1.0 / f_sigma, 0.0]), np.array([0.0, 0.0, 1.0 / f_sigma])]
        target = [v / s for _, v, s in entries] + [f_mean / f_sigma, f_mean / f_sigma]
        matrix, vector = np.array(design), np.array(target)
        solution, *_ = np.linalg.lstsq(matrix, vector, rcond=None)
        covariance = np.linalg.inv(matrix.T @ matrix)
        offsets[i] = float(solution[0])
        sigmas[i] = math.sqrt(float(covariance[0, 0]) + float(np.mean(stop_var[i])))
        homed[i] = True
    return EncoderConversion(ratio, offsets, counts_per_revolution), sigmas, homed
