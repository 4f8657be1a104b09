"""Thesis ch. IV.1: forward and inverse kinematics in closed form, as printed, with corrected twins.

The forward forms (eqs. 12-17) are here; the inverse ones (eqs. 18-23) in
:mod:`obr_pin.thesis.inverse_kinematics`, re-exported here (one namespace for the chapter).

Each function implements one printed equation (numbers in the docstrings). Where the print is
wrong, the printed form stays here, named ``*_as_printed``, and the corrected one sits beside it;
``docs/thesis_errata.md`` lists the differences and the tests that show them. Angles in rad,
lengths in m, points in the frame the thesis names ({F}: front base, {B}: back base).

Inputs are checked (finite numbers, positive lengths, unit directions; :class:`InputError` naming
the argument otherwise). The corrected forms never return NaN: out of reach they raise
:class:`UnreachableError`; the ``*_as_printed`` forms return what the printed formula gives, NaN
out of reach included. Nothing here imports the Pinocchio route (an import contract holds it).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError
from obr_pin.thesis._checks import StageGeometry, _angle, _finite, _length, _offset, _symbol, _transform_matrix
from obr_pin.thesis.inverse_kinematics import (
    back_stage_ik,
    back_stage_ik_as_printed,
    front_point_on_needle_line,
    front_stage_ik,
    front_stage_ik_as_printed,
    inverse_kinematics,
    mount_point_from_tip,
    rhombus_ik,
    wrap_angle,
)
from obr_pin.validation import finite_vector, unit_vector

__all__ = [
    "StageGeometry",
    "back_dh_transforms",
    "back_end_effector",
    "back_stage_ik",
    "back_stage_ik_as_printed",
    "front_dh_transforms",
    "front_dh_transforms_as_printed",
    "front_end_effector",
    "front_point_on_needle_line",
    "front_stage_ik",
    "front_stage_ik_as_printed",
    "inverse_kinematics",
    "mount_point",
    "mount_point_from_tip",
    "needle_tip",
    "needle_tip_from_line",
    "rhombus_ik",
    "stage_points",
    "wrap_angle",
]

FloatArray = npt.NDArray[np.float64]


def _dh(theta: float, a: float, alpha: float = 0.0, d: float = 0.0) -> FloatArray:
    """Modified (Craig) DH transform of one row: Rx(alpha) Tx(a) Rz(theta) Tz(d)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _translation(x: float, z: float) -> FloatArray:
    transform = np.eye(4)
    transform[0, 3], transform[2, 3] = x, z
    return transform


def front_dh_transforms_as_printed(
    theta1: float, theta2: float, *, l_f: float, l_fg: float, d_fg: float, theta_g: float
) -> list[FloatArray]:
    """Thesis eqs. 1-4 as printed: T_1^B, T_2^1, T_3^2, T_E^3 of the front stage.

    Erratum: eq. 1 carries l_f in its translation, although Table 1 gives a_0 = 0; the product of
    the printed matrices then puts the end-effector l_f further along x than eq. 12 does.
    """
    theta1, theta2, l_f, l_fg, d_fg, theta_g = _front_arguments(theta1, theta2, l_f, l_fg, d_fg, theta_g)
    t1 = _dh(theta1, 0.0)
    t1[0, 3] = l_f
    return [t1, _dh(theta2 - theta1, l_f), _dh(-theta_g, l_f), _translation(l_fg, d_fg)]


def front_dh_transforms(
    theta1: float, theta2: float, *, l_f: float, l_fg: float, d_fg: float, theta_g: float
) -> list[FloatArray]:
    """Thesis eqs. 1-4 corrected to Table 1 (a_0 = 0 in eq. 1): T_1^B, T_2^1, T_3^2, T_E^3."""
    theta1, theta2, l_f, l_fg, d_fg, theta_g = _front_arguments(theta1, theta2, l_f, l_fg, d_fg, theta_g)
    return [_dh(theta1, 0.0), _dh(theta2 - theta1, l_f), _dh(-theta_g, l_f), _translation(l_fg, d_fg)]


def back_dh_transforms(
    theta3: float, theta4: float, theta5: float, *, l_b: float, l_bg: float, d_bg: float, theta_g: float
) -> list[FloatArray]:
    """Thesis eqs. 5-11 (Table 2): T_1^B .. T_E^6 of the back stage (consistent with eq. 13)."""
    theta3, theta4, theta5, l_b, l_bg, d_bg, theta_g = _back_arguments(theta3, theta4, theta5, l_b, l_bg, d_bg, theta_g)
    half_pi = np.pi / 2
    return [
        _dh(half_pi, 0.0),
        _dh(0.0, 0.0, alpha=half_pi),
        _dh(theta3, 0.0),
        _dh(theta4 - half_pi, 0.0, alpha=-half_pi),
        _dh(theta5 - theta4, l_b),
        _dh(-theta_g, l_b),
        _translation(l_bg, d_bg),
    ]


def front_end_effector(
    theta1: float, theta2: float, *, l_f: float, l_fg: float, d_fg: float, theta_g: float
) -> FloatArray:
    """Thesis eq. 12: front end-effector (gimbal centre) p_f in {F} [m]."""
    theta1, theta2, l_f, l_fg, d_fg, theta_g = _front_arguments(theta1, theta2, l_f, l_fg, d_fg, theta_g)
    return np.array(
        [
            l_f * np.cos(theta1) + l_f * np.cos(theta2) + l_fg * np.cos(theta2 - theta_g),
            l_f * np.sin(theta1) + l_f * np.sin(theta2) + l_fg * np.sin(theta2 - theta_g),
            d_fg,
        ]
    )


def back_end_effector(
    theta3: float, theta4: float, theta5: float, *, l_b: float, l_bg: float, d_bg: float, theta_g: float
) -> FloatArray:
    """Thesis eq. 13: back end-effector (gimbal centre) p_b in {B} [m]."""
    theta3, theta4, theta5, l_b, l_bg, d_bg, theta_g = _back_arguments(theta3, theta4, theta5, l_b, l_bg, d_bg, theta_g)
    in_plane_y = l_b * np.sin(theta4) + l_b * np.sin(theta5) + l_bg * np.sin(theta5 - theta_g)
    return np.array(
        [
            l_b * np.cos(theta4) + l_b * np.cos(theta5) + l_bg * np.cos(theta5 - theta_g),
            -d_bg * np.sin(theta3) + in_plane_y * np.cos(theta3),
            d_bg * np.cos(theta3) + in_plane_y * np.sin(theta3),
        ]
    )


def _front_arguments(*values: object) -> tuple[float, ...]:
    theta1, theta2, l_f, l_fg, d_fg, theta_g = values
    return (
        _angle(theta1, "theta1"),
        _angle(theta2, "theta2"),
        _length(l_f, "l_f"),
        _length(l_fg, "l_fg"),
        _offset(d_fg, "d_fg"),
        _angle(theta_g, "theta_g"),
    )


def _back_arguments(*values: object) -> tuple[float, ...]:
    theta3, theta4, theta5, l_b, l_bg, d_bg, theta_g = values
    return (
        _angle(theta3, "theta3"),
        _angle(theta4, "theta4"),
        _angle(theta5, "theta5"),
        _length(l_b, "l_b"),
        _length(l_bg, "l_bg"),
        _offset(d_bg, "d_bg"),
        _angle(theta_g, "theta_g"),
    )


def stage_points(theta: FloatArray, geometry: StageGeometry) -> tuple[FloatArray, FloatArray]:
    """Thesis eqs. 12, 13 and 15: (p_f, p_b) both in {B} [m] for theta (5,) [rad].

    Raises:
        InputError: theta is not five finite real numbers.
    """
    t1, t2, t3, t4, t5 = finite_vector(theta, 5, "theta").tolist()
    g = {name: _symbol(geometry, name) for name in ("l_f", "l_fg", "d_fg", "l_b", "l_bg", "d_bg", "theta_g")}
    p_f_front = front_end_effector(t1, t2, l_f=g["l_f"], l_fg=g["l_fg"], d_fg=g["d_fg"], theta_g=g["theta_g"])
    p_b = back_end_effector(t3, t4, t5, l_b=g["l_b"], l_bg=g["l_bg"], d_bg=g["d_bg"], theta_g=g["theta_g"])
    transform = _transform_matrix(geometry)
    return transform[:3, :3] @ p_f_front + transform[:3, 3], p_b  # eq. 15


def mount_point(p_b: FloatArray, r_s: FloatArray, l_s: float) -> FloatArray:
    """Thesis eq. 16: needle mount p_m = l_s r_s + p_b [m], r_s the unit syringe axis."""
    p_b, r_s = finite_vector(p_b, 3, "p_b"), unit_vector(r_s, "r_s")
    return _finite(_length(l_s, "l_s") * r_s + p_b, "p_m")


def needle_tip_from_line(p_m: FloatArray, p_f: FloatArray, l_n: float) -> FloatArray:
    """Thesis eq. 17: the tip on the line p_m -> p_f at l_n from p_m, (p_m - p_f)/(p_m - p_n) = l_d/l_n.

    Raises:
        InputError: p_m and p_f coincide (no line), or malformed input.
    """
    p_m, p_f, l_n = finite_vector(p_m, 3, "p_m"), finite_vector(p_f, 3, "p_f"), _length(l_n, "l_n")
    span = p_f - p_m
    with np.errstate(over="ignore"):  # points ~1e154 m apart: inf, refused below
        l_d = float(np.sqrt(span @ span))
    if not l_d > 0.0 or not np.isfinite(l_d):
        raise InputError("p_m and p_f coincide (or are too far apart): they define no needle line", argument="p_f")
    return _finite(p_m + (l_n / l_d) * span, "p_n")


def needle_tip(theta: FloatArray, geometry: StageGeometry, *, r_s: FloatArray | None = None) -> FloatArray:
    """Thesis eqs. 12-17: needle tip p_n in {B} [m].

    Args:
        theta: (5,) [rad].
        geometry: the thesis symbols.
        r_s: unit syringe axis in {B}; the thesis reads it from the back-gimbal encoder (its
            "beta"). Default: the zero-offset mounting, where the syringe points at the front
            gimbal, r_s = (p_f - p_b) / |p_f - p_b|.
    """
    p_f, p_b = stage_points(theta, geometry)
    if r_s is None:
        span = p_f - p_b
        with np.errstate(over="ignore"):  # inf is refused by needle_tip_from_line's check
            norm = float(np.sqrt(span @ span))
        if not norm > 0.0:
            raise InputError("the gimbal centres coincide: the needle line is not defined", argument="theta")
        r_s = span / norm
    l_s, l_n = _symbol(geometry, "l_s"), _symbol(geometry, "l_n")
    return needle_tip_from_line(mount_point(p_b, r_s, l_s), p_f, l_n)
