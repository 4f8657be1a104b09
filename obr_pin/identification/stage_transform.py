"""The stage transform T_F^B (thesis eq. 14) from the markers on the two bases.

The capture system reports markers in its own world frame, which is unknown, so both bases are
registered in it: each base's planned marker positions (in its frame, {B} or {F}) are matched to
the markers' mean observed positions by the rigid least-squares fit of Kabsch and Umeyama (SVD,
no scale), and ``T_F^B = (T_B^W)^-1 T_F^W``. The bases do not move, so every captured frame of
every recording counts (the capture system must not have been recalibrated between them: checked).

Outliers: samples more than 5.5 noise deviations from their marker's median (a stray reflection)
are dropped before averaging; then a marker whose registration residual is beyond 4.6 robust
deviations (chi-square, 3 dof, 1e-4) is dropped and the fit repeated (a knocked marker), as long
as four markers remain. Uncertainty: the residuals give the scatter per coordinate (placement,
static bias and noise together), and the pose covariance is that scatter times the inverse normal
matrix of the registration; the stage arguments' covariance follows by linear propagation.

Resolution: what a layout can resolve is set by its markers' spread, not by the capture length
(see :mod:`obr_pin.identification.layout`); :func:`capture_duration` is the capture that brings the
noise's share of the tilt below a fraction of the tilt to resolve, and :func:`protocol` holds the
robot that long.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.errors import DataError, InputError
from obr_pin.experiment import (
    Controller,
    EncoderConversion,
    Experiment,
    HeldReference,
    MarkerSpec,
    MarkerStream,
    Recording,
)
from obr_pin.frozen import frozen
from obr_pin.parameters import stage_transform_to_arguments

__all__ = [
    "STAGE_ARGUMENTS",
    "BaseRegistration",
    "StageTransformEstimate",
    "capture_duration",
    "estimate_stage_transform",
    "protocol",
    "register_base",
]

FloatArray = npt.NDArray[np.float64]

#: The xacro arguments of the stage transform, in the order of the covariances [m, m, m, rad, rad, rad].
STAGE_ARGUMENTS = ("stage_x", "stage_y", "stage_z", "stage_roll", "stage_pitch", "stage_yaw")
BASE_FRAMES = {"back": "back_base", "front": "front_base"}
_SAMPLE_OUTLIER = 5.5  # [noise deviations] a sample this far from its marker's median is dropped
_MARKER_OUTLIER = 4.6  # [robust deviations] chi-square 3 dof at 1e-4
_MIN_MARKERS = 4  # markers a base keeps after outlier rejection (3 fix a pose; one more checks it)
_WORLD_MOVED = 5e-4  # [m] a base marker's mean moving this far (beyond noise) between recordings


@dataclass(frozen=True)
class BaseRegistration:
    """One base in the capture world.

    Attributes:
        base: ``"back"`` ({B}) or ``"front"`` ({F}).
        world_from_base: (4, 4) homogeneous transform, base frame to capture world [m].
        covariance: (6, 6) of (rotation vector in the base frame [rad], translation in the world [m]).
        scatter: per-coordinate scatter of the marker residuals [m] (placement, bias, noise).
        residuals: (K, 3) [m] per used marker, world frame.
        markers: names of the markers used; ``rejected``: names dropped as outliers.
        samples: captured samples averaged per used marker (K,).
    """

    base: str
    world_from_base: FloatArray
    covariance: FloatArray
    scatter: float
    residuals: FloatArray
    markers: tuple[str, ...]
    rejected: tuple[str, ...]
    samples: npt.NDArray[np.int64]

    @property
    def se3(self) -> pin.SE3:
        """:attr:`world_from_base` as a ``pin.SE3``."""
        return pin.SE3(self.world_from_base[:3, :3].copy(), self.world_from_base[:3, 3].copy())

    @property
    def sigma_rotation_deg(self) -> FloatArray:
        """(3,) one-sigma rotation about the base's x, y, z axes [deg]."""
        return np.rad2deg(np.sqrt(np.diag(self.covariance)[:3]))


@dataclass(frozen=True)
class StageTransformEstimate:
    """T_F^B with its uncertainty.

    Attributes:
        transform: (4, 4) {F} in {B} [m].
        arguments: the xacro arguments ``stage_x .. stage_yaw`` [m, rad].
        covariance: (6, 6) of the arguments in :data:`STAGE_ARGUMENTS` order.
        back, front: the two base registrations it comes from.
    """

    transform: FloatArray
    arguments: dict[str, float]
    covariance: FloatArray
    back: BaseRegistration
    front: BaseRegistration

    @property
    def sigma(self) -> dict[str, float]:
        """One-sigma uncertainty of each argument [m or rad]."""
        return {k: float(math.sqrt(v)) for k, v in zip(STAGE_ARGUMENTS, np.diag(self.covariance), strict=True)}


def protocol(
    conversion: EncoderConversion,
    controller: Callable[[], Controller],
    *,
    hold: npt.ArrayLike,
    layout: Sequence[MarkerSpec],
    rms: float = 1e-3,
    rate: float = 10.0,
    tilt_deg: float = 0.3,
    period: float = 1e-3,
) -> list[Experiment]:
    """One experiment: hold ``hold`` (5,) [rad, as ``conversion`` reads] with ``controller`` (a
    factory) and capture for :func:`capture_duration` of ``layout`` (at least 2 s, a whole number
    of control periods ``period`` [s]).

    ``rms`` [m] and ``rate`` [Hz] are the capture system's stated noise and rate.
    """
    duration = max(2.0, capture_duration(layout, rms=rms, rate=rate, tilt_deg=tilt_deg))
    duration = math.ceil(duration / period) * period
    pose = np.asarray(hold, dtype=float)
    return [
        Experiment(
            "stage_transform_hold",
            duration,
            controller,
            HeldReference(pose),
            conversion,
            start=pose,
            capture=True,
            metadata={"procedure": "stage_transform", "tilt_deg": tilt_deg},
        )
    ]


def capture_duration(
    layout: Sequence[MarkerSpec], *, rms: float = 1e-3, rate: float = 10.0, tilt_deg: float = 0.3, share: float = 0.1
) -> float:
    """Capture time [s] that brings the noise's one-sigma share of each base's tilt estimate to
    ``share`` x ``tilt_deg``: N frames give sigma_noise / sqrt(N sum r^2) about each axis, with
    sigma_noise = rms / sqrt 3 per coordinate and r the markers' distances from the axis through
    their centroid; the least-resolved axis of either base decides.

    Raises:
        DataError: a base has fewer than three markers in the layout.
    """
    sigma = rms / math.sqrt(3.0)
    target = math.radians(tilt_deg) * share
    frames = 1.0
    for frame in BASE_FRAMES.values():
        points = np.array([m.offset for m in layout if m.frame == frame], dtype=float)
        if points.shape[0] < 3:
            raise DataError(f"the layout has {points.shape[0]} markers on {frame}; a registration needs 3")
        centred = points - points.mean(axis=0)
        spread = [float(np.sum(np.delete(centred, axis, axis=1) ** 2)) for axis in range(3)]
        frames = max(frames, (sigma / target) ** 2 / min(spread))
    return math.ceil(frames) / rate


def register_base(streams: Sequence[MarkerStream], base: str, *, frame_name: str | None = None) -> BaseRegistration:
    """Register base ``base`` (``"back"`` or ``"front"``) in the capture world (module docstring).

    Raises:
        DataError: no stream, fewer than three (after outliers four) seen markers on the base,
            markers in a line, or base markers that moved between recordings.
    """
    if base not in BASE_FRAMES:
        raise InputError(f"base must be 'back' or 'front', not {base!r}")
    frame = frame_name or BASE_FRAMES[base]
    if not streams:
        raise DataError("no motion-capture stream to register the bases from")
    planned, means, counts, names, sigma_noise = _base_means(streams, frame)
    keep = np.ones(len(names), dtype=bool)
    while True:
        rotation, translation = _kabsch(planned[keep], means[keep])
        residuals = means - (planned @ rotation.T + translation)
        norms = np.linalg.norm(residuals, axis=1)
        used = int(keep.sum())
        dof = max(3 * used - 6, 1)
        scatter = math.sqrt(float(np.sum(residuals[keep] ** 2)) / dof)
        robust = max(float(np.median(norms[keep])) / 1.538, sigma_noise / math.sqrt(float(counts[keep].min())))
        worst = int(np.argmax(np.where(keep, norms, -1.0)))
        if used <= _MIN_MARKERS or norms[worst] <= _MARKER_OUTLIER * max(robust, 1e-12):
            break
        keep[worst] = False
    if used < 3:
        raise DataError(f"{frame}: {used} markers left, a registration needs at least 3")
    points = planned[keep] - planned[keep].mean(axis=0)
    if np.linalg.svd(points, compute_uv=False)[1] < 1e-3:
        raise DataError(f"{frame}: the seen markers lie on a line; their rotation about it is unknown")
    jacobian = np.zeros((3 * used, 6))
    for k, p in enumerate(planned[keep]):
        jacobian[3 * k : 3 * k + 3, :3] = -rotation @ pin.skew(p)
        jacobian[3 * k : 3 * k + 3, 3:] = np.eye(3)
    covariance = scatter**2 * np.linalg.inv(jacobian.T @ jacobian)
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return BaseRegistration(
        base=base,
        world_from_base=frozen(transform),
        covariance=frozen(covariance),
        scatter=scatter,
        residuals=frozen(residuals[keep]),
        markers=tuple(n for n, k in zip(names, keep, strict=True) if k),
        rejected=tuple(n for n, k in zip(names, keep, strict=True) if not k),
        samples=counts[keep].astype(np.int64),
    )


def estimate_stage_transform(
    recordings: Sequence[Recording | MarkerStream],
    *,
    back: BaseRegistration | None = None,
    front: BaseRegistration | None = None,
) -> StageTransformEstimate:
    """T_F^B from the base markers of ``recordings`` (those with motion capture), or from given
    registrations (e.g. refined ones).

    Raises:
        DataError: no recording with motion capture, or a base that cannot be registered.
    """
    streams = _streams(recordings)
    back = back if back is not None else register_base(streams, "back")
    front = front if front is not None else register_base(streams, "front")
    return combine(back, front)


def combine(back: BaseRegistration, front: BaseRegistration) -> StageTransformEstimate:
    """T_F^B = (T_B^W)^-1 T_F^W from two registrations, with the propagated covariance."""

    def arguments(perturbation: FloatArray) -> FloatArray:
        b, f = _perturbed(back.se3, perturbation[:6]), _perturbed(front.se3, perturbation[6:])
        values = stage_transform_to_arguments(b.actInv(f))
        return np.array([values[k] for k in STAGE_ARGUMENTS])

    step = 1e-7
    jacobian = np.zeros((6, 12))
    for i in range(12):
        delta = np.zeros(12)
        delta[i] = step
        jacobian[:, i] = (arguments(delta) - arguments(-delta)) / (2 * step)
    joint = np.zeros((12, 12))
    joint[:6, :6], joint[6:, 6:] = back.covariance, front.covariance
    transform = back.se3.actInv(front.se3)
    return StageTransformEstimate(
        transform=frozen(transform.homogeneous),
        arguments=stage_transform_to_arguments(transform),
        covariance=frozen(jacobian @ joint @ jacobian.T),
        back=back,
        front=front,
    )


# ---------------------------------------------------------------------- helpers
def _streams(recordings: Sequence[Recording | MarkerStream]) -> list[MarkerStream]:
    streams: list[MarkerStream] = []
    for item in recordings:
        if isinstance(item, MarkerStream):
            streams.append(item)
        elif isinstance(item, Recording):
            if item.mocap is not None:
                streams.append(item.mocap)
        else:
            raise InputError(f"expected Recordings or MarkerStreams, not {type(item).__name__}")
    if not streams:
        raise DataError("none of the recordings has motion capture; the bases need markers")
    return streams


def _base_means(
    streams: Sequence[MarkerStream], frame: str
) -> tuple[FloatArray, FloatArray, FloatArray, list[str], float]:
    """Planned points, mean observed positions, sample counts and names of the base's markers."""
    specs: dict[str, MarkerSpec] = {}
    series: dict[str, list[FloatArray]] = {}
    sigma_noise = max(s.rms for s in streams) / math.sqrt(3.0)
    for stream in streams:
        for k, spec in enumerate(stream.markers):
            if spec.frame != frame:
                continue
            if spec.name in specs and specs[spec.name].offset != spec.offset:
                raise DataError(f"marker {spec.name} has two planned placements in the recordings")
            specs[spec.name] = spec
            values = stream.positions[:, k]
            series.setdefault(spec.name, []).append(values[np.all(np.isfinite(values), axis=1)])
    names, planned, means, counts = [], [], [], []
    for name, chunks in series.items():
        samples = np.vstack(chunks)
        if samples.shape[0] == 0:
            continue
        median = np.median(samples, axis=0)
        inliers = samples[np.linalg.norm(samples - median, axis=1) <= _SAMPLE_OUTLIER * sigma_noise]
        if inliers.shape[0] == 0:
            continue
        mean = inliers.mean(axis=0)
        goods = [c[np.linalg.norm(c - median, axis=1) <= _SAMPLE_OUTLIER * sigma_noise] for c in chunks]
        goods = [g for g in goods if g.shape[0]]
        reference = max(goods, key=len)  # the world must be one frame across the recordings
        for good in goods:
            gap = float(np.linalg.norm(good.mean(axis=0) - reference.mean(axis=0)))
            allowed = _WORLD_MOVED + 5.0 * sigma_noise * math.sqrt(1.0 / good.shape[0] + 1.0 / reference.shape[0])
            if gap > allowed:
                raise DataError(
                    f"marker {name} sits {gap * 1e3:.2f} mm apart in two recordings: the base or the capture "
                    "system's world frame moved between them"
                )
        names.append(name)
        planned.append(specs[name].offset)
        means.append(mean)
        counts.append(inliers.shape[0])
    if len(names) < 3:
        raise DataError(f"{frame}: {len(names)} markers seen, a registration needs at least 3")
    return np.array(planned, dtype=float), np.array(means), np.array(counts), names, sigma_noise


def _kabsch(planned: FloatArray, observed: FloatArray) -> tuple[FloatArray, FloatArray]:
    """R, t minimising sum |observed - (R planned + t)|^2 (Kabsch/Umeyama without scale)."""
    a, b = planned.mean(axis=0), observed.mean(axis=0)
    u, _, vt = np.linalg.svd((observed - b).T @ (planned - a))
    d = np.sign(np.linalg.det(u @ vt))
    rotation = u @ np.diag([1.0, 1.0, d]) @ vt
    return rotation, b - rotation @ a


def _perturbed(transform: pin.SE3, delta: FloatArray) -> pin.SE3:
    """The transform with its rotation turned by delta[:3] (base frame) and moved by delta[3:] (world)."""
    return pin.SE3(transform.rotation @ pin.exp3(delta[:3]), transform.translation + delta[3:])
