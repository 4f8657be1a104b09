"""Thesis ch. IV.1, eqs. 18-23: the inverse kinematics in closed form, as printed, with corrected twins.

From a needle tip and direction: the mount point on the needle line (eq. 18), the front gimbal's
point on it (eq. 19), the front and back stages' angles (eqs. 20-23). The printed forms stay
here, named ``*_as_printed``, beside the corrected ones (``docs/thesis_errata.md``). Angles in
rad, lengths in m, points in {F} or {B} as the thesis names them. The corrected forms never return
NaN: out of reach they raise :class:`~obr_pin.errors.UnreachableError`; the ``*_as_printed`` forms
return what the printed formula gives, NaN out of reach included. Nothing here imports the
Pinocchio route (an import contract holds it).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from obr_pin import limits
from obr_pin.errors import UnreachableError
from obr_pin.thesis._checks import (
    StageGeometry,
    _angle,
    _finite,
    _length,
    _offset,
    _symbol,
    _transform_matrix,
    _vector3,
)
from obr_pin.validation import finite_vector, unit_vector

__all__ = [
    "back_stage_ik",
    "back_stage_ik_as_printed",
    "front_point_on_needle_line",
    "front_stage_ik",
    "front_stage_ik_as_printed",
    "inverse_kinematics",
    "mount_point_from_tip",
    "rhombus_ik",
    "wrap_angle",
]

FloatArray = npt.NDArray[np.float64]


def mount_point_from_tip(p_n: FloatArray, r_n: FloatArray, l_n: float) -> FloatArray:
    """Thesis eq. 18: p_m = p_n - l_n r_n [m] (r_n unit)."""
    p_n, r_n = finite_vector(p_n, 3, "p_n"), unit_vector(r_n, "r_n")
    return _finite(p_n - _length(l_n, "l_n") * r_n, "p_m")


def front_point_on_needle_line(p_m: FloatArray, r_n: FloatArray, geometry: StageGeometry) -> tuple[FloatArray, float]:
    """Thesis eqs. 19-20: the front end-effector on the needle line, in {F}, and l_d [m].

    The thesis only states that p_m, p_f and p_n are collinear; the missing condition is that p_f
    lies in the front end-effector plane z_F = d_fg (eq. 12). Returns (p_f in {F}, l_d), where l_d
    is the distance from p_m along the needle to that plane (negative: behind the hub).

    Raises:
        UnreachableError: the needle is parallel to the front plane (``stage="needle"``).
        InputError: malformed input, r_n not unit.
    """
    p_m, r_n = finite_vector(p_m, 3, "p_m"), unit_vector(r_n, "r_n")
    transform = _transform_matrix(geometry)
    rotation, origin = transform[:3, :3], transform[:3, 3]
    m_front = rotation.T @ (np.asarray(p_m) - origin)  # eq. 20
    r_front = rotation.T @ np.asarray(r_n)
    if abs(r_front[2]) < 1e-12:
        raise UnreachableError("the needle line is parallel to the front end-effector plane", stage="needle")
    l_d = (_symbol(geometry, "d_fg") - m_front[2]) / r_front[2]
    return _finite(m_front + l_d * r_front, "p_f"), float(l_d)


def front_stage_ik_as_printed(p_f: FloatArray, *, l_f: float, l_fg: float) -> tuple[float, float]:
    """Thesis eq. 21 as printed: (theta1, theta2) [rad] from the in-plane point p_f (x, y) [m].

    It is exact only for theta_g = 45 deg (k_f = l_fg / sqrt 2 stands for l_fg sin(theta_g) and
    l_fg cos(theta_g) at once). Angles come out of atan2 unwrapped. Returns NaN when the point is
    out of reach (|c_f| > 1, or the point at the base origin, where c_f divides by zero), as the printed
    formula does; :func:`front_stage_ik` raises instead.
    """
    px, py = (np.float64(v) for v in _planar_point(p_f))  # numpy: overflow gives inf, then NaN, as printed
    l_f, l_fg = _length(l_f, "l_f"), _length(l_fg, "l_fg")
    k = l_fg / np.sqrt(2.0)
    m = l_f + k
    a = 2 * m * px - 2 * k * py
    b = 2 * k * px + 2 * m * py
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        c = (px**2 + py**2 + 2 * m * k) / np.sqrt(a**2 + b**2)
        theta2 = np.arctan2(c, -np.sqrt(1 - c**2)) - np.arctan2(a, b)
        n1 = px * np.cos(theta2) + py * np.sin(theta2) - l_f - k
        n2 = -px * np.sin(theta2) + py * np.cos(theta2) + k
    return float(np.arctan2(n2, n1) + theta2), float(theta2)


def rhombus_ik(x: float, y: float, *, l: float, l_g: float, theta_g: float) -> tuple[float, float]:  # noqa: E741
    """Eq. 21 generalised to any theta_g: (theta_a, theta_b) [rad, unwrapped] of one rhombus.

    The point (x, y) = l u(theta_a) + l u(theta_b) + l_g u(theta_b - theta_g), with u(a) = (cos a,
    sin a); m = l + l_g cos(theta_g) and k = l_g sin(theta_g) replace eq. 21's l_f + l_fg/sqrt 2 and
    l_fg/sqrt 2, and m^2 + k^2 - l^2 replaces its 2 m k (equal only at 45 deg). The branch is the
    thesis's (the parallelogram with theta_a < theta_b hanging below the pivot).

    Raises:
        UnreachableError: (x, y) is outside the annulus the rhombus reaches (with the distance in mm).
        InputError: not finite numbers, or a non-positive length.
    """
    x, y = _offset(x, "x"), _offset(y, "y")
    l, l_g, theta_g = _length(l, "l"), _length(l_g, "l_g"), _angle(theta_g, "theta_g")  # noqa: E741
    k = l_g * np.sin(theta_g)
    m = l + l_g * np.cos(theta_g)
    radius, reach = math.hypot(x, y), math.hypot(m, k)
    gap = max(radius - (reach + l), (reach - l) - radius)
    if gap > 0.0:  # outside the annulus (checked first: no squares of huge coordinates)
        raise UnreachableError(
            f"point at {radius * 1e3:.3f} mm from the pivot is {gap * 1e3:.3f} mm outside the rhombus annulus",
            excess=gap,
            unit="m",
        )
    a = 2 * m * x - 2 * k * y
    b = 2 * k * x + 2 * m * y
    norm = float(np.hypot(a, b))
    c = (x**2 + y**2 + m**2 + k**2 - l**2) / norm if norm > 0 else np.inf  # = eq. 21's 2 m k at 45 deg
    if abs(c) > 1.0:
        outside = max(gap, 0.0)
        raise UnreachableError(
            f"point at {radius * 1e3:.3f} mm from the pivot is {outside * 1e3:.3f} mm outside the rhombus annulus",
            excess=outside,
            unit="m",
        )
    theta_b = np.arctan2(c, -np.sqrt(1 - c**2)) - np.arctan2(a, b)
    n1 = x * np.cos(theta_b) + y * np.sin(theta_b) - m
    n2 = -x * np.sin(theta_b) + y * np.cos(theta_b) + k
    return float(np.arctan2(n2, n1) + theta_b), float(theta_b)


def front_stage_ik(p_f: FloatArray, *, l_f: float, l_fg: float, theta_g: float) -> tuple[float, float]:
    """Thesis eq. 21, for any theta_g (:func:`rhombus_ik`): (theta1, theta2) [rad, unwrapped]."""
    x, y = _planar_point(p_f)
    return rhombus_ik(x, y, l=l_f, l_g=l_fg, theta_g=theta_g)


def _planar_point(p_f: FloatArray) -> tuple[float, float]:
    """(x, y) of an in-plane point given as (x, y) or (x, y, z) [m]."""
    array = np.asarray(p_f) if not isinstance(p_f, (str, bytes)) else np.zeros(0)
    size = 3 if array.shape == (3,) else 2
    point = finite_vector(p_f, size, "p_f")
    return float(point[0]), float(point[1])


def back_stage_ik_as_printed(p_b: FloatArray, *, l_b: float, l_bg: float, d_bg: float) -> tuple[float, float, float]:
    """Thesis eq. 23 as printed: (theta3, theta4, theta5) [rad] from p_b in {B} [m].

    l_bo is not defined in the thesis: it is d_bg (eq. 13). The printed denominator of c_3 and s_3,
    p_by^2 + l_bo^2, should be y_ee^2 + l_bo^2 (= p_by^2 + p_bz^2); both are positive, so atan2
    gives the same theta3 and the slip is harmless. Like eq. 21, it assumes theta_g = 45 deg.
    """
    px, py, pz = finite_vector(p_b, 3, "p_b")  # numpy scalars: overflow gives inf, then NaN, as printed
    l_b, l_bg, d_bg = _length(l_b, "l_b"), _length(l_bg, "l_bg"), _offset(d_bg, "d_bg")
    with np.errstate(invalid="ignore", over="ignore"):
        y_ee = -np.sqrt(py**2 + pz**2 - d_bg**2)
    if not np.isfinite(y_ee):  # out of reach: NaN, as the printed formula gives
        return math.nan, math.nan, math.nan
    with np.errstate(invalid="ignore", over="ignore"):
        c3 = (py * y_ee + pz * d_bg) / (py**2 + d_bg**2)
        s3 = (-py * d_bg + pz * y_ee) / (py**2 + d_bg**2)
    theta4, theta5 = front_stage_ik_as_printed(np.array([px, y_ee]), l_f=l_b, l_fg=l_bg)
    return float(np.arctan2(s3, c3)), theta4, theta5


def back_stage_ik(
    p_b: FloatArray, *, l_b: float, l_bg: float, d_bg: float, theta_g: float
) -> tuple[float, float, float]:
    """Thesis eq. 23 corrected (denominator y_ee^2 + d_bg^2) and for any theta_g.

    Raises:
        UnreachableError: p_b is closer to the axis-3 line than d_bg, or outside the rhombus annulus.
        InputError: malformed input.
    """
    px, py, pz = (float(v) for v in finite_vector(p_b, 3, "p_b"))
    d_bg = _offset(d_bg, "d_bg")
    height = math.hypot(py, pz)
    if height < abs(d_bg):
        raise UnreachableError(
            f"point is {(abs(d_bg) - height) * 1e3:.3f} mm inside the d_bg cylinder about axis 3",
            stage="back",
            excess=abs(d_bg) - height,
            unit="m",
        )
    y_ee = -math.sqrt(height - abs(d_bg)) * math.sqrt(height + abs(d_bg))  # the stage hangs below its pivot
    theta4, theta5 = rhombus_ik(px, y_ee, l=l_b, l_g=l_bg, theta_g=theta_g)
    denominator = y_ee**2 + d_bg**2
    theta3 = np.arctan2((-py * d_bg + pz * y_ee) / denominator, (py * y_ee + pz * d_bg) / denominator)
    return float(theta3), theta4, theta5


def wrap_angle(angle: float, lower: float) -> float:
    """``angle`` shifted by whole turns into [lower, lower + 2 pi) [rad] (the rule of
    :func:`obr_pin.limits.wrap_angle`, with its arguments checked)."""
    return float(limits.wrap_angle(_angle(angle, "angle"), _angle(lower, "lower")))


def inverse_kinematics(tip: npt.ArrayLike, direction: npt.ArrayLike, geometry: StageGeometry) -> FloatArray:
    """Thesis eqs. 18-23 (corrected forms), zero mounting offset (r_s = r_n): theta (5,) [rad].

    Stage angles are wrapped to [pi, 3 pi) for axes 1, 2, 4, 5 (the stages hang below their pivots)
    and to (-pi, pi] for axis 3. Joint limits are not checked (``Robot.inverse_kinematics`` does).

    Raises:
        InputError: tip or direction not three finite numbers, or direction not a unit vector.
        UnreachableError: a stage cannot reach its point (the message says which and by how much),
            or the needle is parallel to the front plane.
    """
    tip, direction = _vector3(tip, "tip"), unit_vector(direction, "direction")
    g = {name: _symbol(geometry, name) for name in ("l_f", "l_fg", "l_b", "l_bg", "d_bg", "theta_g", "l_s", "l_n")}
    p_m = mount_point_from_tip(tip, direction, g["l_n"])  # eq. 18
    p_f_front, _ = front_point_on_needle_line(p_m, direction, geometry)  # eqs. 19-20
    try:
        theta1, theta2 = front_stage_ik(p_f_front, l_f=g["l_f"], l_fg=g["l_fg"], theta_g=g["theta_g"])
    except UnreachableError as error:
        raise UnreachableError(f"front stage: {error}", stage="front", excess=error.excess, unit="m") from None
    p_b = p_m - g["l_s"] * direction  # eq. 22 with r_s = r_n
    try:
        theta3, theta4, theta5 = back_stage_ik(p_b, l_b=g["l_b"], l_bg=g["l_bg"], d_bg=g["d_bg"], theta_g=g["theta_g"])
    except UnreachableError as error:
        raise UnreachableError(f"back stage: {error}", stage="back", excess=error.excess, unit="m") from None
    return np.array(
        [
            wrap_angle(theta1, np.pi),
            wrap_angle(theta2, np.pi),
            theta3,
            wrap_angle(theta4, np.pi),
            wrap_angle(theta5, np.pi),
        ]
    )
