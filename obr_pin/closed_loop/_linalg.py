"""Small dense linear algebra, compiled, without BLAS or LAPACK.

The matrices of a closed chain are small (a 12 x 10 constraint block, a 15 x 15 mass matrix, 5 x 5
reduced systems). Through numpy or scipy such operations go to the threaded OpenBLAS, whose worker
threads, once woken, make a call cost milliseconds whenever another process is busy on the machine
(``tests/test_blas_threads.py`` counts their CPU time). These loops run in the calling thread only;
numba compiles them (``cache=True``: once per checkout) and never calls BLAS here, because they use
no ``np.dot``, ``@`` or ``np.linalg``.

All arrays are float64, C- or F-contiguous; outputs are written in place. Shapes are the caller's
contract (checked by the Python wrappers that call these, never inside, where a wrong size would
read out of bounds).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

__all__ = [
    "back_substitute",
    "cholesky_solve",
    "damped_least_squares",
    "householder_qr",
    "lu_solve",
    "matmul",
    "orthonormal_complement",
    "qr_apply_transpose",
    "qr_least_squares",
    "qr_pseudo_inverse",
]

FloatArray = npt.NDArray[np.float64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def matmul(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """out (m, k) = a (m, n) @ b (n, k)."""
    m, n = a.shape
    k = b.shape[1]
    for i in range(m):
        for j in range(k):
            total = 0.0
            for p in range(n):
                total += a[i, p] * b[p, j]
            out[i, j] = total


@_jit
def orthonormal_complement(unit: FloatArray, out: FloatArray) -> None:
    """Two orthonormal columns orthogonal to the unit vector ``unit`` (3,) into ``out`` (3, 2)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(unit[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.array(
        [
            unit[1] * helper[2] - unit[2] * helper[1],
            unit[2] * helper[0] - unit[0] * helper[2],
            unit[0] * helper[1] - unit[1] * helper[0],
        ]
    )
    norm = math.sqrt(first[0] ** 2 + first[1] ** 2 + first[2] ** 2)
    for i in range(3):
        out[i, 0] = first[i] / norm
    out[0, 1] = unit[1] * out[2, 0] - unit[2] * out[1, 0]
    out[1, 1] = unit[2] * out[0, 0] - unit[0] * out[2, 0]
    out[2, 1] = unit[0] * out[1, 0] - unit[1] * out[0, 0]


@_jit
def householder_qr(a: FloatArray, tau: FloatArray) -> float:
    """Householder QR of a tall ``a`` (m, n), m >= n, in place (LAPACK dgeqrf's layout: R in the upper
    triangle, the reflectors' tails below it, their scales in ``tau`` (n,)).

    Returns min |R_ii| / max |R_ii| (0 for a zero matrix): the caller's rank test.
    """
    m, n = a.shape
    for j in range(n):
        norm = 0.0
        for i in range(j, m):
            norm += a[i, j] * a[i, j]
        norm = math.sqrt(norm)
        if norm == 0.0:
            tau[j] = 0.0
            continue
        alpha = -norm if a[j, j] >= 0.0 else norm
        v0 = a[j, j] - alpha
        for i in range(j + 1, m):
            a[i, j] /= v0
        tau[j] = -v0 / alpha
        a[j, j] = alpha
        for c in range(j + 1, n):
            dot = a[j, c]
            for i in range(j + 1, m):
                dot += a[i, j] * a[i, c]
            dot *= tau[j]
            a[j, c] -= dot
            for i in range(j + 1, m):
                a[i, c] -= dot * a[i, j]
    largest, smallest = 0.0, math.inf
    for j in range(n):
        value = abs(a[j, j])
        largest = max(largest, value)
        smallest = min(smallest, value)
    return smallest / largest if largest > 0.0 else 0.0


@_jit
def qr_apply_transpose(factored: FloatArray, tau: FloatArray, b: FloatArray) -> None:
    """b (m, k) <- Q^T b, Q from :func:`householder_qr`. With several right-hand sides the loops
    run along b's rows (C-ordered: the k columns at once); each entry sees the same operations in
    the same order as in the column-by-column form used for one (``tests/test_linalg.py`` compares
    them bit for bit)."""
    m, n = factored.shape
    k = b.shape[1]
    if k == 0:
        return
    if k > 1:
        dots = np.empty(k)
        for j in range(n):
            if tau[j] != 0.0:
                _reflect_rows(factored, j, tau[j], b, dots)
        return
    for j in range(n):
        if tau[j] == 0.0:
            continue
        dot = b[j, 0]
        for i in range(j + 1, m):
            dot += factored[i, j] * b[i, 0]
        dot *= tau[j]
        b[j, 0] -= dot
        for i in range(j + 1, m):
            b[i, 0] -= dot * factored[i, j]


@_jit
def _reflect_rows(factored: FloatArray, j: int, scale: float, b: FloatArray, dots: FloatArray) -> None:
    """b <- (I - scale v v^T) b for the reflector v = (1, factored[j+1:, j]) on rows j.. of b (m, k),
    row by row (``dots`` (k,) work): per column dot = b[j] + sum_i v_i b[i] in row order, then
    b[j] -= scale dot, b[i] -= scale dot v_i."""
    m, k = b.shape
    for c in range(k):
        dots[c] = b[j, c]
    for i in range(j + 1, m):
        v = factored[i, j]
        for c in range(k):
            dots[c] += v * b[i, c]
    for c in range(k):
        dots[c] *= scale
        b[j, c] -= dots[c]
    for i in range(j + 1, m):
        v = factored[i, j]
        for c in range(k):
            b[i, c] -= dots[c] * v


@_jit
def back_substitute(factored: FloatArray, b: FloatArray) -> None:
    """b[:n] (n, k) <- R^-1 b[:n], R the upper triangle of ``factored`` (m, n); with several
    right-hand sides row by row, each entry's subtractions in the column form's order."""
    n = factored.shape[1]
    k = b.shape[1]
    if k == 0:
        return
    if k > 1:
        for i in range(n - 1, -1, -1):
            for p in range(i + 1, n):
                r = factored[i, p]
                for c in range(k):
                    b[i, c] -= r * b[p, c]
            diagonal = factored[i, i]
            for c in range(k):
                b[i, c] = b[i, c] / diagonal
        return
    for i in range(n - 1, -1, -1):
        total = b[i, 0]
        for p in range(i + 1, n):
            total -= factored[i, p] * b[p, 0]
        b[i, 0] = total / factored[i, i]


@_jit
def qr_least_squares(factored: FloatArray, tau: FloatArray, b: FloatArray) -> None:
    """Least-squares solutions in place: b[:n] (n, k) <- argmin |A x - b| for the factored full
    column rank A (m, n); b (m, k) is overwritten (its rows past n hold the residual's Q^T part)."""
    qr_apply_transpose(factored, tau, b)
    back_substitute(factored, b)


@_jit
def qr_pseudo_inverse(factored: FloatArray, tau: FloatArray, out: FloatArray) -> None:
    """out (n, m) = A^+ = R^-1 Q[:, :n]^T for the factored full column rank A (m, n)."""
    m, n = factored.shape
    work = np.zeros((m, m))
    for i in range(m):
        work[i, i] = 1.0
    qr_apply_transpose(factored, tau, work)  # Q^T
    back_substitute(factored, work)
    for i in range(n):
        for j in range(m):
            out[i, j] = work[i, j]


@_jit
def cholesky_solve(s: FloatArray, b: FloatArray) -> bool:
    """b (n, k) <- S^-1 b for a symmetric positive definite S (n, n), factored in place (lower
    triangle). Returns False (b untouched past the failing step) if S is not positive definite."""
    n = s.shape[0]
    for j in range(n):
        diagonal = s[j, j]
        for p in range(j):
            diagonal -= s[j, p] * s[j, p]
        if not diagonal > 0.0:
            return False
        s[j, j] = math.sqrt(diagonal)
        for i in range(j + 1, n):
            total = s[i, j]
            for p in range(j):
                total -= s[i, p] * s[j, p]
            s[i, j] = total / s[j, j]
    for c in range(b.shape[1]):
        for i in range(n):
            total = b[i, c]
            for p in range(i):
                total -= s[i, p] * b[p, c]
            b[i, c] = total / s[i, i]
        for i in range(n - 1, -1, -1):
            total = b[i, c]
            for p in range(i + 1, n):
                total -= s[p, i] * b[p, c]
            b[i, c] = total / s[i, i]
    return True


@_jit
def lu_solve(a: FloatArray, b: FloatArray) -> float:
    """b (n, k) <- A^-1 b by LU with partial pivoting, ``a`` (n, n) overwritten.

    Returns min |U_ii| / max |U_ii| (0: singular, b then unusable).
    """
    n = a.shape[0]
    for j in range(n):
        pivot = j
        for i in range(j + 1, n):
            if abs(a[i, j]) > abs(a[pivot, j]):
                pivot = i
        if pivot != j:
            for c in range(n):
                a[j, c], a[pivot, c] = a[pivot, c], a[j, c]
            for c in range(b.shape[1]):
                b[j, c], b[pivot, c] = b[pivot, c], b[j, c]
        if a[j, j] == 0.0:
            return 0.0
        for i in range(j + 1, n):
            factor = a[i, j] / a[j, j]
            a[i, j] = factor
            for c in range(j + 1, n):
                a[i, c] -= factor * a[j, c]
            for c in range(b.shape[1]):
                b[i, c] -= factor * b[j, c]
    for c in range(b.shape[1]):
        for i in range(n - 1, -1, -1):
            total = b[i, c]
            for p in range(i + 1, n):
                total -= a[i, p] * b[p, c]
            b[i, c] = total / a[i, i]
    largest, smallest = 0.0, math.inf
    for j in range(n):
        largest = max(largest, abs(a[j, j]))
        smallest = min(smallest, abs(a[j, j]))
    return smallest / largest if largest > 0.0 else 0.0


@_jit
def damped_least_squares(a: FloatArray, b: FloatArray, damping: float, out: FloatArray) -> bool:
    """out (n,) = argmin |A x - b|^2 + (damping |A|_F)^2 |x|^2 for any A (m, n), rank deficient too.

    The smaller Gram matrix is factored: (A^T A + l I) x = A^T b when m >= n, x = A^T (A A^T + l I)^-1 b
    otherwise (the same x). With ``damping`` ~1e-10 it is the minimum-norm least-squares step of a
    Gauss-Newton iteration to ~1e-20 relative on well-posed rows, and stays bounded on redundant ones.
    Returns False if the damped Gram matrix is not positive definite (NaN in A or b).
    """
    m, n = a.shape
    scale = 0.0
    for i in range(m):
        for j in range(n):
            scale += a[i, j] * a[i, j]
    regular = damping * damping * scale
    if regular == 0.0:
        regular = 1e-300
    if m >= n:
        gram = np.empty((n, n))
        rhs = np.empty((n, 1))
        for i in range(n):
            for j in range(n):
                total = 0.0
                for p in range(m):
                    total += a[p, i] * a[p, j]
                gram[i, j] = total
            gram[i, i] += regular
            total = 0.0
            for p in range(m):
                total += a[p, i] * b[p]
            rhs[i, 0] = total
        if not cholesky_solve(gram, rhs):
            return False
        for i in range(n):
            out[i] = rhs[i, 0]
        return True
    gram = np.empty((m, m))
    rhs = np.empty((m, 1))
    for i in range(m):
        for j in range(m):
            total = 0.0
            for p in range(n):
                total += a[i, p] * a[j, p]
            gram[i, j] = total
        gram[i, i] += regular
        rhs[i, 0] = b[i]
    if not cholesky_solve(gram, rhs):
        return False
    for j in range(n):
        total = 0.0
        for p in range(m):
            total += a[p, j] * rhs[p, 0]
        out[j] = total
    return True
