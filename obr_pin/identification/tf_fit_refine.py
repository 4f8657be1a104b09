"""The nonlinear refinement of the transfer-function fit: least squares on the relative complex error.

Contract: :func:`weighted_residuals` is the real-stacked weighted relative error
``(H_model - H_k) / |H_k|`` (with the Coulomb describing function when asked); :func:`refine` the
free ``scipy.optimize.least_squares`` fit from a start (friction level bounded below by zero);
:func:`refine_stable` the same with the denominator held stable as a product of factors
``x^2 + e^p x + e^q`` (p, q within e^20 of their start), its result reported in the polynomial
coefficients. A least squares that fails numerically raises :class:`~obr_pin.errors.FitError`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from obr_pin.errors import FitError

__all__ = ["refine", "refine_stable", "weighted_residuals"]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
#: How far (in natural log) the stable fit's factor coefficients may move from their start.
_LOG_SPAN = 20.0


def weighted_residuals(
    parameters: FloatArray, x: ComplexArray, h: ComplexArray, weight: FloatArray, amplitude: FloatArray,
    m: int, coulomb: bool,
) -> FloatArray:  # fmt: skip
    b = parameters[: m + 1]
    n_end = parameters.size - int(coulomb)
    a = np.concatenate([[1.0], parameters[m + 1 : n_end]])
    numerator = np.polyval(b, x)
    denominator = np.polyval(a, x)
    if coulomb:
        denominator = denominator + 1j * parameters[-1] * numerator / amplitude
    error = weight * (numerator / denominator - h) / np.abs(h)
    return np.concatenate([error.real, error.imag])


def refine_stable(
    start: FloatArray, x: ComplexArray, h: ComplexArray, weight: FloatArray, amplitude: FloatArray,
    m: int, n: int, coulomb: bool,
) -> Any:  # fmt: skip
    """The nonlinear least squares with the denominator a product of factors x^2 + e^p x + e^q
    (and x + e^p for an odd order): stable by construction, started from ``start`` (stable)."""
    roots = np.roots(np.concatenate([[1.0], start[m + 1 : m + 1 + n]]))
    complex_roots = sorted((r for r in roots if r.imag > 1e-12), key=abs)
    real_roots = sorted((r.real for r in roots if abs(r.imag) <= 1e-12), key=abs)
    factors = [(-2 * r.real, abs(r) ** 2) for r in complex_roots]
    factors += [(-(p + q), p * q) for p, q in zip(real_roots[0::2], real_roots[1::2], strict=False)]
    linear = [-real_roots[-1]] if len(real_roots) % 2 else []
    packed = [math.log(max(v, 1e-12)) for pair in factors for v in pair] + [math.log(max(v, 1e-12)) for v in linear]
    extra = list(start[m + 1 + n :])

    def polynomial(theta: FloatArray) -> FloatArray:
        a: FloatArray = np.ones(1)
        logs = theta[m + 1 : m + 1 + len(packed)]
        for i in range(len(factors)):
            a = np.asarray(np.polymul(a, [1.0, math.exp(logs[2 * i]), math.exp(logs[2 * i + 1])]), dtype=float)
        if linear:
            a = np.asarray(np.polymul(a, [1.0, math.exp(logs[-1])]), dtype=float)
        return np.concatenate([theta[: m + 1], a[1:], theta[m + 1 + len(packed) :]])

    def residuals(theta: FloatArray) -> FloatArray:
        return weighted_residuals(polynomial(theta), x, h, weight, amplitude, m, coulomb)

    theta0 = np.concatenate([start[: m + 1], packed, extra])
    lower = np.full(theta0.size, -np.inf)
    upper = np.full(theta0.size, np.inf)
    # the factors' log-coefficients within e^+-_LOG_SPAN of the start: far wider than any fit moves a
    # mode, and exp() stays finite (unbounded, a diverging step overflowed math.exp)
    logs = slice(m + 1, m + 1 + len(packed))
    lower[logs], upper[logs] = theta0[logs] - _LOG_SPAN, theta0[logs] + _LOG_SPAN
    if coulomb:
        lower[-1] = 0.0
        theta0[-1] = max(theta0[-1], 0.0)
    try:
        result = least_squares(residuals, theta0, bounds=(lower, upper), x_scale="jac", xtol=1e-12, ftol=1e-12,
                               gtol=1e-12, max_nfev=2000 * theta0.size, method="trf")  # fmt: skip
    except (ValueError, OverflowError, FloatingPointError) as error:
        raise FitError(f"the stable nonlinear least squares failed: {type(error).__name__}: {error}") from None
    full = polynomial(result.x)
    # report the Jacobian in the polynomial coefficients, as for the other fits
    step = 1e-7 * np.maximum(1.0, np.abs(full))
    base = weighted_residuals(full, x, h, weight, amplitude, m, coulomb)
    jacobian = np.column_stack(
        [(weighted_residuals(full + step[i] * np.eye(full.size)[i], x, h, weight, amplitude, m, coulomb) - base)
         / step[i] for i in range(full.size)]
    )  # fmt: skip
    result.x, result.jac = full, jacobian
    return result


def refine(
    start: FloatArray, x: ComplexArray, h: ComplexArray, weight: FloatArray, amplitude: FloatArray,
    m: int, coulomb: bool, max_nfev: int | None = None,
) -> Any:  # fmt: skip
    lower = np.full(start.size, -np.inf)
    if coulomb:
        lower[-1] = 0.0  # friction only dissipates
    upper = np.full(start.size, np.inf)
    start = np.clip(start, lower, upper)
    try:
        return least_squares(
            weighted_residuals, start, args=(x, h, weight, amplitude, m, coulomb), bounds=(lower, upper),
            x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev or 2000 * start.size, method="trf",
        )  # fmt: skip
    except (ValueError, OverflowError, FloatingPointError) as error:
        raise FitError(f"the nonlinear least squares failed: {type(error).__name__}: {error}") from None
