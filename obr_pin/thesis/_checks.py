"""Input checks and the geometry protocol the thesis closed forms share (thesis ch. IV.1).

Kept private: :mod:`obr_pin.thesis.kinematics` and :mod:`obr_pin.thesis.inverse_kinematics` state
the equations; these turn bad input into :class:`~obr_pin.errors.InputError` naming the argument.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError
from obr_pin.validation import finite_number, finite_vector

FloatArray = npt.NDArray[np.float64]


def _angle(value: object, name: str) -> float:
    return finite_number(value, name, unit="rad")


def _length(value: object, name: str) -> float:
    # a robot's lengths: positive and at most 1 km (squares of larger ones approach float64's range)
    return finite_number(value, name, low=0.0, high=1e3, low_open=True, unit="m")


def _offset(value: object, name: str) -> float:
    return finite_number(value, name, unit="m")


def _finite(result: FloatArray, what: str) -> FloatArray:
    if not np.all(np.isfinite(result)):
        raise InputError(f"{what} is not finite: the inputs are too large for float64", argument=what)
    return result


class StageGeometry(Protocol):
    """The thesis symbols the closed forms need (``obr_pin.parameters.ObrParameters`` has them)."""

    @property
    def l_f(self) -> float: ...
    @property
    def l_b(self) -> float: ...
    @property
    def l_fg(self) -> float: ...
    @property
    def d_fg(self) -> float: ...
    @property
    def l_bg(self) -> float: ...
    @property
    def d_bg(self) -> float: ...
    @property
    def l_s(self) -> float: ...
    @property
    def l_n(self) -> float: ...
    @property
    def theta_g(self) -> float: ...
    @property
    def transform_front_to_back(self) -> object: ...


def _transform_matrix(geometry: StageGeometry) -> FloatArray:
    try:
        transform = geometry.transform_front_to_back
    except AttributeError:
        raise InputError(
            f"geometry must have the thesis symbols (ObrParameters), not {type(geometry).__name__}",
            argument="geometry",
        ) from None
    homogeneous = getattr(transform, "homogeneous", transform)
    try:
        matrix = np.asarray(homogeneous, dtype=float)
    except (TypeError, ValueError):
        matrix = np.zeros(0)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise InputError(
            "geometry.transform_front_to_back must be a finite 4x4 transform (or pin.SE3)", argument="geometry"
        )
    return matrix


def _symbol(geometry: StageGeometry, name: str) -> float:
    try:
        value = getattr(geometry, name)
    except AttributeError:
        raise InputError(f"geometry has no thesis symbol {name!r}: pass ObrParameters", argument="geometry") from None
    if name in ("d_fg", "d_bg"):
        return _offset(value, f"geometry.{name}")
    if name == "theta_g":
        return _angle(value, "geometry.theta_g")
    return _length(value, f"geometry.{name}")


def _vector3(value: npt.ArrayLike, name: str) -> FloatArray:
    return finite_vector(value, 3, name)
