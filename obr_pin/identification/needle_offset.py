"""The needle mounting offset (thesis ch. III.3): how the needle sits on the syringe mechanism.

The thesis measured it with an encoder on the back gimbal. The simulated robot has no gimbal
encoder; what it supports is motion capture of the bodies the needle's loop places: the syringe
(which hangs on the back gimbal) and the needle itself (a marker tree on its hub, and a cap on its
tip during calibration: :data:`obr_pin.identification.layout.CALIBRATION_LAYOUT`). The offset
turns the needle away from the syringe's axis by two small angles (about the syringe's x and y);
since the needle must pass through the front gimbal's centre, it moves where the hub is, how the
syringe hangs and, most, where the tip is (the hub lies l_s off the back gimbal, so the needle
line misses the back gimbal's centre by about l_s times the offset). Why the markers and not the
line through the two gimbal centres alone: the centres come from the calibrated stages, but the
needle line itself has to be seen to be compared with them, and a marker's placement error on
the syringe (0.22 mm over an 80 mm baseline: 0.16 deg) is as large as the offset; over many poses
the offset moves the markers in a pattern a fixed placement error cannot mimic, so both are
fitted: the offset, and a placement correction per marker with the placement prior.

Two estimators. The calibration chain fits the offset together with everything else
(:func:`obr_pin.identification.gear_ratio.fit_gear_ratios` carries the syringe and needle markers
and the offset; :func:`from_fit` reads it out), so that it agrees with the stage transform and the
angles it is measured through. :func:`fit_needle_offset` fits it alone on a calibrated model: for
a needle remounted after a calibration (needles are changed often), a short captured sweep then
suffices. For capture frames of the recordings (at most
``max_frames``, spread over them), the link angles from the counts through the calibrated
conversion less the tendon stretch (``obr_pin.identification.gear_ratio``), the model closed at
those angles with a candidate offset (``Robot.complete``) and the calibrated stage transform, the
markers on the loop's bodies placed by it in the capture world (the back base's registration);
Gauss-Newton on (offset x, offset y, placement corrections), the offset's derivative by central
differences of the loop closed in numpy (:class:`~obr_pin.identification.kinematics.NeedleKinematics`,
so every captured frame can count). Uncertainty: the inverse normal matrix, scaled by the reduced
chi-square where above one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from obr_pin.errors import DataError, FitError, InputError
from obr_pin.experiment import Recording
from obr_pin.frozen import frozen
from obr_pin.identification.gear_ratio import GearRatioEstimate, link_angles
from obr_pin.identification.kinematics import NeedleKinematics
from obr_pin.robot import Robot, load

__all__ = ["NeedleOffsetEstimate", "fit_needle_offset", "from_fit"]

FloatArray = npt.NDArray[np.float64]
_STEP = 1e-5  # [rad] central-difference step of the offset
_MIN_MARKERS = 2


@dataclass(frozen=True)
class NeedleOffsetEstimate:
    """The needle mounting offset.

    Attributes:
        offset: (2,) rotations about the syringe's x and y axes [rad] (the xacro arguments
            ``needle_offset_x``, ``needle_offset_y``).
        covariance: (2, 2) [rad^2].
        marker_corrections: fitted placement corrections of the loop's markers [m] (body frame).
        residual_rms: RMS of the marker residuals [m] (3D); ``chi2``: reduced chi-square.
        frames: capture frames used; ``markers``: names of the markers used.
    """

    offset: FloatArray
    covariance: FloatArray
    marker_corrections: Mapping[str, tuple[float, float, float]]
    residual_rms: float
    chi2: float
    frames: int
    markers: tuple[str, ...]

    @property
    def sigma(self) -> FloatArray:
        """(2,) one sigma [rad]."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def arguments(self) -> dict[str, float]:
        """The xacro arguments."""
        return {"needle_offset_x": float(self.offset[0]), "needle_offset_y": float(self.offset[1])}


def fit_needle_offset(
    recordings: Sequence[Recording],
    *,
    fit: GearRatioEstimate,
    load_arguments: Mapping[str, Any],
    max_frames: int = 3000,
    iterations: int = 8,
) -> NeedleOffsetEstimate:
    """Fit the needle offset (module docstring).

    Args:
        recordings: captured runs (sweeps; homing presses are skipped: the needle hardly moves).
        fit: the gear-ratio fit (conversion, stretch, clock lag, the back base's registration,
            placement prior).
        load_arguments: ``obr_pin.load`` arguments of the calibrated robot (stage transform; its
            needle offset is the starting point).
        max_frames: capture frames used at most, spread evenly over the recordings.
        iterations: Gauss-Newton iterations at most.

    Raises:
        DataError: no captured frames, or fewer than two markers on the syringe and the needle.
        FitError: the offset is not identified (ill-conditioned), or the model cannot close the poses.
    """
    if not isinstance(fit, GearRatioEstimate):
        raise InputError(f"fit must be a GearRatioEstimate, not {type(fit).__name__}")
    arguments = dict(load_arguments)
    robot = load(rotor_as_armature=False, **arguments)
    needle = NeedleKinematics(robot)
    thetas, observed, specs, sigma_n = _frames(recordings, fit, robot, needle, max_frames)
    world = fit.world_from_back.se3
    sigma_p = fit.placement_sigma
    count = len(specs)
    offset = needle.offset.copy()
    planned = np.array([s[2] for s in specs])
    corrections = np.zeros((count, 3))
    biases = np.zeros((count, 3))  # static, in the capture world
    sigma_b = fit.bias_sigma
    size = 2 + 6 * count
    seen = np.all(np.isfinite(observed), axis=2)  # (F, K)
    if seen.sum() < 10:
        raise DataError(f"{int(seen.sum())} samples of the syringe and needle markers; the fit needs more")

    def model(values: FloatArray) -> tuple[FloatArray, FloatArray]:
        rotations = np.zeros((thetas.shape[0], count, 3, 3))
        positions = np.zeros((thetas.shape[0], count, 3))
        for k, (_, frame, _) in enumerate(specs):
            rotations[:, k], positions[:, k] = needle.poses(frame, thetas, values)
        return rotations, positions

    normal = np.eye(size)
    residual_sq, samples = 0.0, 0
    with threadpool_limits(1):
        for _ in range(iterations):
            rotation, position = model(offset)
            local = np.broadcast_to(planned + corrections, position.shape)
            world_points = (position + np.einsum("fkij,fkj->fki", rotation, local)) @ world.rotation.T
            residual = np.where(seen[:, :, None], (observed - world_points - world.translation - biases) / sigma_n, 0.0)
            columns = []
            for axis in range(2):
                plus, minus = offset.copy(), offset.copy()
                plus[axis] += _STEP
                minus[axis] -= _STEP
                (rp, pp), (rm, pm) = model(plus), model(minus)
                moved = (pp + np.einsum("fkij,fkj->fki", rp, local)) - (pm + np.einsum("fkij,fkj->fki", rm, local))
                columns.append(moved @ world.rotation.T / (2 * _STEP))
            jac_offset = np.where(seen[:, :, None, None], np.stack(columns, axis=-1), 0.0) / sigma_n  # (F, K, 3, 2)
            jac_marker = np.where(seen[:, :, None, None], np.einsum("ij,fkjl->fkil", world.rotation, rotation), 0.0)
            jac_marker /= sigma_n
            normal = np.zeros((size, size))
            vector = np.zeros(size)
            normal[:2, :2] = np.einsum("fkia,fkib->ab", jac_offset, jac_offset)
            vector[:2] = np.einsum("fkia,fki->a", jac_offset, residual)
            jac_bias = np.where(seen[:, :, None, None], np.eye(3), 0.0) / sigma_n  # (F, K, 3, 3)
            for k in range(count):
                cols = slice(2 + 6 * k, 8 + 6 * k)
                jac_k = np.concatenate([jac_marker[:, k], jac_bias[:, k]], axis=2)  # (F, 3, 6)
                normal[cols, cols] = np.einsum("fia,fib->ab", jac_k, jac_k)
                normal[:2, cols] = np.einsum("fia,fib->ab", jac_offset[:, k], jac_k)
                normal[cols, :2] = normal[:2, cols].T
                vector[cols] = np.einsum("fia,fi->a", jac_k, residual[:, k])
            residual_sq, samples = float(np.sum(residual**2)), int(seen.sum())
            prior = np.tile(np.array([1.0 / sigma_p**2] * 3 + [1.0 / sigma_b**2] * 3), count)
            normal[np.diag_indices(size)] += np.concatenate([np.zeros(2), prior])
            vector[2:] -= np.concatenate([corrections, biases], axis=1).reshape(-1) * prior
            try:
                step = np.linalg.solve(normal, vector)
            except np.linalg.LinAlgError:
                raise FitError("the needle-offset fit is singular: the markers do not see the offset") from None
            offset = offset + step[:2]
            corrections = corrections + step[2:].reshape(count, 6)[:, :3]
            biases = biases + step[2:].reshape(count, 6)[:, 3:]
            if np.max(np.abs(step[:2])) < 1e-9:
                break
        else:
            raise FitError(f"the needle-offset fit did not converge in {iterations} iterations")
    covariance = np.linalg.inv(normal)
    dof = max(3 * samples - size, 1)
    chi2 = residual_sq / dof
    if chi2 > 1.0:
        covariance = covariance * chi2
    worst = math.sqrt(float(np.max(np.diag(covariance)[:2])))
    if worst > math.radians(1.0):
        raise FitError(
            f"the needle offset is known to only {math.degrees(worst):.2f} deg: the poses do not vary enough, "
            "or the syringe and needle carry too few markers"
        )
    return NeedleOffsetEstimate(
        offset=frozen(offset),
        covariance=frozen(covariance[:2, :2]),
        marker_corrections={
            s[0]: (float(c[0]), float(c[1]), float(c[2])) for s, c in zip(specs, corrections, strict=True)
        },
        residual_rms=float(math.sqrt(residual_sq / max(samples, 1)) * sigma_n),
        chi2=float(chi2),
        frames=int(thetas.shape[0]),
        markers=tuple(s[0] for s in specs),
    )


def _frames(
    recordings: Sequence[Recording], fit: GearRatioEstimate, robot: Robot, needle: NeedleKinematics, max_frames: int
) -> tuple[FloatArray, FloatArray, list[tuple[str, str, FloatArray]], float]:
    """Link angles (F, 5) at the chosen frames, the loop markers' observations (F, K, 3), their
    (name, frame, planned offset) and the capture noise per coordinate [m]."""
    usable = [r for r in recordings if r.mocap is not None and r.metadata.get("procedure") != "homing"]
    if not usable:
        raise DataError("no captured sweep to fit the needle offset to")
    loop_frames = set(needle.frames)
    names: list[tuple[str, str, FloatArray]] = []
    for spec in usable[0].mocap.markers:  # type: ignore[union-attr]
        if spec.frame in loop_frames:
            names.append((spec.name, spec.frame, np.array(spec.offset, dtype=float)))
    if len(names) < _MIN_MARKERS:
        raise DataError(f"{len(names)} markers on the syringe and needle; the offset needs at least {_MIN_MARKERS}")
    total = sum(r.mocap.t.size for r in usable if r.mocap is not None)
    share = min(1.0, max_frames / max(total, 1))
    thetas, observed = [], []
    for recording in usable:
        stream = recording.mocap
        assert stream is not None
        instants = stream.t - fit.clock_offset
        inside = np.flatnonzero((instants >= recording.t[0]) & (instants <= recording.t[-1]))
        if inside.size == 0:
            continue
        chosen = inside[
            np.unique(np.linspace(0, inside.size - 1, max(1, round(share * inside.size))).round().astype(int))
        ]
        thetas.append(link_angles(recording, fit, robot, instants[chosen]))
        by_name = {m.name: j for j, m in enumerate(stream.markers)}
        rows = np.full((chosen.size, len(names), 3), np.nan)
        for k, (name, _, _) in enumerate(names):
            j = by_name.get(name)
            if j is not None:
                rows[:, k] = stream.positions[chosen, j]
        observed.append(rows)
    if not thetas:
        raise DataError("the recordings' capture frames fall outside their runs")
    sigma_n = max(r.mocap.rms for r in usable) / math.sqrt(3.0)  # type: ignore[union-attr]
    return np.vstack(thetas), np.concatenate(observed), names, sigma_n


def from_fit(fit: GearRatioEstimate) -> NeedleOffsetEstimate:
    """The needle offset as the joint fit of :func:`obr_pin.identification.gear_ratio.fit_gear_ratios`
    found it (the syringe and needle markers fitted with everything else: consistent with the
    stage transform and angles it found).

    Raises:
        DataError: the fit saw no syringe or needle markers.
    """
    if fit.needle_offset is None or fit.needle_offset_covariance is None:
        raise DataError("the fit saw no syringe or needle markers: it has no needle offset")
    corrections = {k: v for k, v in fit.marker_corrections.items()}
    return NeedleOffsetEstimate(
        offset=frozen(fit.needle_offset),
        covariance=frozen(fit.needle_offset_covariance),
        marker_corrections=corrections,
        residual_rms=fit.residual_rms,
        chi2=fit.chi2,
        frames=fit.samples,
        markers=tuple(corrections),
    )
