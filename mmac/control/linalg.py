"""Small dense linear algebra for the compiled step (numba), on float64 C-contiguous arrays.

The arrays of one evaluation are small (a few joints, tens of parameters): a BLAS call's
overhead would dominate the small products, so those are blocked loops that may
reassociate their sums (LLVM then vectorizes them: round-off-level differences from
plain loops); the large ones call BLAS straight into their output. See
docs/performance.md for the measurements behind the thresholds.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def matmul(A, B, out):
    """out = A B: BLAS for large products (into ``out``, no temporary), :func:`axpy_rows`
    for small ones (where a BLAS call's overhead would dominate, e.g. on the 2-link arm).
    (docs/performance.md: loops for the large products too were measured slower.)"""
    if A.shape[0] * A.shape[1] * B.shape[1] > 4096:
        np.dot(A, B, out)
        return out
    return axpy_rows(A, B, out)


@njit(cache=True, error_model="numpy", inline="always")
def matmul_t(A, W, out):
    """out = A Wᵀ: BLAS for large products, :func:`dot_rows` for small ones (as :func:`matmul`)."""
    if A.shape[0] * A.shape[1] * W.shape[0] > 4096:
        np.dot(A, W.T, out)
        return out
    return dot_rows(A, W, out)


# the small products' loops may reassociate their sums (and fuse multiply-adds), so
# that LLVM vectorizes them: round-off-level changes against the plain loops
_REASSOC = {"reassoc", "nsz", "contract"}


@njit(cache=True, error_model="numpy", fastmath=_REASSOC)
def dot_rows(A, W, out):
    """out = A Wᵀ (rows of A against rows of W), two rows of A and four of W at a time."""
    N, C = A.shape
    R = W.shape[0]
    for i in range(0, N, 2):
        two = i + 1 < N
        a = A[i]
        b = A[i + 1] if two else A[i]
        r = 0
        while r + 3 < R:
            w0, w1, w2, w3 = W[r], W[r + 1], W[r + 2], W[r + 3]
            s0 = s1 = s2 = s3 = t0 = t1 = t2 = t3 = 0.0
            for c in range(C):
                x, y = a[c], b[c]
                u0, u1, u2, u3 = w0[c], w1[c], w2[c], w3[c]
                s0 += x * u0
                s1 += x * u1
                s2 += x * u2
                s3 += x * u3
                t0 += y * u0
                t1 += y * u1
                t2 += y * u2
                t3 += y * u3
            out[i, r], out[i, r + 1], out[i, r + 2], out[i, r + 3] = s0, s1, s2, s3
            if two:
                out[i + 1, r], out[i + 1, r + 1], out[i + 1, r + 2], out[i + 1, r + 3] = t0, t1, t2, t3
            r += 4
        while r < R:
            w = W[r]
            s0 = t0 = 0.0
            for c in range(C):
                s0 += a[c] * w[c]
                t0 += b[c] * w[c]
            out[i, r] = s0
            if two:
                out[i + 1, r] = t0
            r += 1
    return out


@njit(cache=True, error_model="numpy", fastmath=_REASSOC)
def axpy_rows(A, B, out):
    """out = A B, as sums of rows of B, eight rows at a time."""
    N, K = A.shape
    J = B.shape[1]
    for i in range(N):
        o = out[i]
        for j in range(J):
            o[j] = 0.0
        k = 0
        while k + 7 < K:
            a0, a1, a2, a3, a4, a5, a6, a7 = A[i, k], A[i, k + 1], A[i, k + 2], A[i, k + 3], A[i, k + 4], A[i, k + 5], A[i, k + 6], A[i, k + 7]
            b0, b1, b2, b3, b4, b5, b6, b7 = B[k], B[k + 1], B[k + 2], B[k + 3], B[k + 4], B[k + 5], B[k + 6], B[k + 7]
            for j in range(J):
                o[j] += (a0 * b0[j] + a1 * b1[j] + a2 * b2[j] + a3 * b3[j]) + (a4 * b4[j] + a5 * b5[j] + a6 * b6[j] + a7 * b7[j])
            k += 8
        while k < K:
            a, b = A[i, k], B[k]
            for j in range(J):
                o[j] += a * b[j]
            k += 1
    return out


@njit(cache=True, error_model="numpy", inline="always")
def matvec(A, x, out):
    """out = A @ x in plain loops (small A: no BLAS call overhead)."""
    for i in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[i, k] * x[k]
        out[i] = acc
    return out


@njit(cache=True, error_model="numpy", inline="always")
def solve(A: np.ndarray, b: np.ndarray, LU: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x = A⁻¹ b for a small square A: Gaussian elimination with partial pivoting, in the
    scratch LU (n, n) and x (n,). A singular or non-finite A gives non-finite entries
    (the callers' checks name them), not an exception."""
    n = b.shape[0]
    for r in range(n):  # element loops: a slice assignment costs about 70 ns here
        x[r] = b[r]
        for c in range(n):
            LU[r, c] = A[r, c]
    for k in range(n):
        p = k
        for r in range(k + 1, n):
            if abs(LU[r, k]) > abs(LU[p, k]):
                p = r
        if p != k:
            for c in range(n):
                LU[k, c], LU[p, c] = LU[p, c], LU[k, c]
            x[k], x[p] = x[p], x[k]
        piv = LU[k, k]
        if piv == 0.0 or not np.isfinite(piv):
            x[:] = np.nan
            return x
        for r in range(k + 1, n):
            f = LU[r, k] / piv
            for c in range(k + 1, n):
                LU[r, c] -= f * LU[k, c]
            x[r] -= f * x[k]
    for k in range(n - 1, -1, -1):
        acc = x[k]
        for c in range(k + 1, n):
            acc -= LU[k, c] * x[c]
        x[k] = acc / LU[k, k]
    return x

