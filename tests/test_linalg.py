"""The compiled small linear algebra (``obr_pin.closed_loop._linalg``) against numpy's LAPACK and
against the plain column-by-column Householder form, entry for entry.

With several right-hand sides the kernels run their loops along rows for speed; each entry must
still see the same operations in the same order as the textbook column loop (written here in plain
Python floats, IEEE double as the kernels'), so the solutions are bit for bit those of the form the
closure was verified with. Against LAPACK: the same R up to the signs of its rows and the same
least-squares solutions, to 1e-12 of the largest entry (rounding on these well-conditioned draws).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from obr_pin.closed_loop._linalg import back_substitute, householder_qr, qr_apply_transpose, qr_least_squares

SHAPES = [(12, 10), (6, 6), (16, 3), (4, 1)]  # the closure's passive block first


def column_qr(a: list[list[float]]) -> tuple[list[list[float]], list[float]]:
    """The column-by-column Householder QR (dgeqrf's layout) in plain Python floats."""
    m, n = len(a), len(a[0])
    tau = [0.0] * n
    for j in range(n):
        norm = 0.0
        for i in range(j, m):
            norm += a[i][j] * a[i][j]
        norm = math.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if a[j][j] >= 0.0 else norm
        v0 = a[j][j] - alpha
        for i in range(j + 1, m):
            a[i][j] /= v0
        tau[j] = -v0 / alpha
        a[j][j] = alpha
        for c in range(j + 1, n):
            dot = a[j][c]
            for i in range(j + 1, m):
                dot += a[i][j] * a[i][c]
            dot *= tau[j]
            a[j][c] -= dot
            for i in range(j + 1, m):
                a[i][c] -= dot * a[i][j]
    return a, tau


def column_solve(factored: list[list[float]], tau: list[float], b: list[list[float]]) -> list[list[float]]:
    """Q^T b then R^-1 b[:n], column by column, in plain Python floats."""
    m, n, k = len(factored), len(factored[0]), len(b[0])
    for j in range(n):
        if tau[j] == 0.0:
            continue
        for c in range(k):
            dot = b[j][c]
            for i in range(j + 1, m):
                dot += factored[i][j] * b[i][c]
            dot *= tau[j]
            b[j][c] -= dot
            for i in range(j + 1, m):
                b[i][c] -= dot * factored[i][j]
    for c in range(k):
        for i in range(n - 1, -1, -1):
            total = b[i][c]
            for p in range(i + 1, n):
                total -= factored[i][p] * b[p][c]
            b[i][c] = total / factored[i][i]
    return b


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("columns", [1, 5, 12])
@pytest.mark.parametrize("shape", SHAPES)
def test_the_kernels_equal_the_column_form_bit_for_bit(seed: int, columns: int, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal(shape)
    b = rng.standard_normal((shape[0], columns))
    factored, tau = a.copy(), np.empty(shape[1])
    ratio = householder_qr(factored, tau)
    reference, reference_tau = column_qr(a.tolist())
    assert np.array_equal(factored, np.array(reference))
    assert np.array_equal(tau, np.array(reference_tau))
    diagonal = np.abs(np.diag(factored))
    assert ratio == diagonal.min() / diagonal.max()
    solved = b.copy()
    qr_least_squares(factored, tau, solved)
    assert np.array_equal(solved, np.array(column_solve(reference, reference_tau, b.tolist())))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("shape", SHAPES)
def test_the_kernels_agree_with_lapack(seed: int, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(100 + seed)
    a = rng.standard_normal(shape)
    b = rng.standard_normal((shape[0], 3))
    factored, tau = a.copy(), np.empty(shape[1])
    householder_qr(factored, tau)
    r = np.linalg.qr(a, mode="r")
    signs = np.sign(np.diag(r)) * np.sign(np.diag(factored))
    np.testing.assert_allclose(np.triu(factored[: shape[1]]), signs[:, None] * r, rtol=0, atol=1e-12 * np.abs(r).max())
    solved = b.copy()
    qr_least_squares(factored, tau, solved)
    expected = np.linalg.lstsq(a, b, rcond=None)[0]
    np.testing.assert_allclose(solved[: shape[1]], expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    rotated = b.copy()  # Q^T is orthogonal: the columns keep their norms
    qr_apply_transpose(factored, tau, rotated)
    np.testing.assert_allclose(np.linalg.norm(rotated, axis=0), np.linalg.norm(b, axis=0), rtol=1e-13)


@pytest.mark.parametrize("columns", [1, 4])
def test_back_substitution_solves_the_triangle(columns: int) -> None:
    rng = np.random.default_rng(7)
    upper = np.triu(rng.standard_normal((6, 6))) + 6 * np.eye(6)
    b = rng.standard_normal((6, columns))
    solved = b.copy()
    back_substitute(upper, solved)
    np.testing.assert_allclose(upper @ solved, b, rtol=0, atol=1e-13)


def test_no_right_hand_side_is_no_work() -> None:
    """k = 0 columns (a model without actuated joints asks for G of no columns): nothing is read or
    written. Checked on the kernels' Python form too, where an index past a zero-size array raises
    (the compiled form has no bounds check: such a read or write would go unseen there)."""
    rng = np.random.default_rng(3)
    factored, tau = rng.standard_normal((6, 4)), np.empty(4)
    householder_qr(factored, tau)
    before = factored.copy()
    empty = np.empty((6, 0))
    qr_apply_transpose.py_func(factored, tau, empty)
    back_substitute.py_func(factored, empty)
    qr_least_squares(factored, tau, empty)
    assert empty.shape == (6, 0) and np.array_equal(factored, before)
