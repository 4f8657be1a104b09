"""Input checks shared by the library: a vector of finite real numbers of a given size."""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError

__all__ = ["finite_vector", "positive_number"]

FloatArray = npt.NDArray[np.float64]


def finite_vector(value: npt.ArrayLike, size: int, name: str) -> FloatArray:
    """``value`` as a float array of shape (size,).

    Raises:
        InputError: complex, not numbers, of another shape, or not finite (NaN, inf).
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (size,):
        if not _all_finite(value):  # the fast path of the simulator's 1 kHz loop (~0.3 us)
            raise InputError(f"{name} must be finite, got {value.tolist()}")
        return value
    if np.iscomplexobj(value):
        raise InputError(f"{name} must be real, got complex values {np.asarray(value).tolist()}")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":  # strings, bools, objects: not numbers, however they would convert
            raise TypeError
        array = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of {size} numbers, not {value!r}") from None
    if array.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), not {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} must be finite, got {array.tolist()}")
    return array


def positive_number(value: object, name: str, what: str) -> float:
    """``value`` as a float: a finite, positive real number (not a bool); ``what`` names its unit.

    Raises:
        InputError: anything else.
    """
    number = float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else math.nan
    if not (math.isfinite(number) and number > 0):
        raise InputError(f"{name} must be {what}, finite and positive, not {value!r}")
    return number


@numba.njit(cache=True, nogil=True)
def _all_finite(array: FloatArray) -> bool:
    """Whether every entry is finite (compiled: numpy's isfinite + all cost ~1 us on a 5-vector)."""
    for value in array:
        if not math.isfinite(value):
            return False
    return True
