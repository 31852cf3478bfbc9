"""Kernel gradient correction of the pressure force (docs/method.md, "Kernel correction").

On a particle lattice the SPH gradient of a linear field is not exact: with
M_i = -sum_j V_j x_ij (x) grad_i W_ij the estimate of grad f is M_i grad f, and M_i = I only
for an infinitely fine kernel. For the Wendland C2 kernel on a square lattice at h = 1.3 dx,
M = 0.974 I: a pool at rest then feels 2.6 % too little pressure gradient and settles by
compressing, which put a 1 % offset on the hydrostatic pressure at every resolution. With
B_i = M_i^-1 (Bonet & Lok 1999; Vila 1999), the pair force and continuity use B_ij grad_i W_ij,
B_ij = (B_i + B_j)/2, which is exact for a linear pressure field in the interior and still
antisymmetric in the pair, so momentum is conserved; using it in both keeps the pressure
work equal to the elastic energy continuity stores.

Near a free surface M_i loses rank (the missing half of the support), and its inverse
would amplify the force that holds the surface at p = 0; there B_i blends back to the
identity: B_i = w M_i^-1 + (1 - w) I with w rising linearly from 0 at
div r = FREE_SURFACE_DIV_R_SHARE dim (the surface test) to 1 at FULL_SUPPORT_DIV_R_SHARE dim.

Matrices are flat tuples of dim^2 numbers, row by row (4 in 2-D, 9 in 3-D).
"""
from numba.core.errors import TypingError
from numba import types
from numba.extending import overload

from ..jit import JIT_OPTIONS, term as jit
from ..vec import _literal_dim
from .shifting import FREE_SURFACE_DIV_R_SHARE

#: div r / dim above which the support counts as full (the matrix is inverted outright):
#: 0.974 inside a square lattice at h = 1.3 dx, 0.996 on the staggered lattice at 1.84
FULL_SUPPORT_DIV_R_SHARE = 0.95


def _count(m, name):
    if not isinstance(m, types.UniTuple) or m.count not in (4, 9):
        raise TypingError(f"{name}: expected a flat 2x2 or 3x3 matrix (4 or 9 numbers), got {m}")
    return m.count


def identity(dim):
    """I as a flat tuple."""
    return tuple(1.0 if a == b else 0.0 for a in range(dim) for b in range(dim))


@overload(identity, prefer_literal=True, jit_options=JIT_OPTIONS)
def _identity(dim):
    if _literal_dim(dim, "identity") == 2:
        return lambda dim: (1.0, 0.0, 0.0, 1.0)
    return lambda dim: (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def outer2_axpy(m, s, a, b):
    """m + s a (x) b (rows from a, columns from b)."""
    n = len(a)
    return tuple(m[k * n + l] + s * a[k] * b[l] for k in range(n) for l in range(n))


@overload(outer2_axpy, jit_options=JIT_OPTIONS)
def _outer2_axpy(m, s, a, b):
    if _count(m, "outer2_axpy") == 4:
        return lambda m, s, a, b: (m[0] + s * a[0] * b[0], m[1] + s * a[0] * b[1],
                                   m[2] + s * a[1] * b[0], m[3] + s * a[1] * b[1])
    return lambda m, s, a, b: (m[0] + s * a[0] * b[0], m[1] + s * a[0] * b[1], m[2] + s * a[0] * b[2],
                               m[3] + s * a[1] * b[0], m[4] + s * a[1] * b[1], m[5] + s * a[1] * b[2],
                               m[6] + s * a[2] * b[0], m[7] + s * a[2] * b[1], m[8] + s * a[2] * b[2])


def outer_axpy(m, s, d):
    """m + s d (x) d."""
    return outer2_axpy(m, s, d, d)


@overload(outer_axpy, jit_options=JIT_OPTIONS)
def _outer_axpy(m, s, d):
    _count(m, "outer_axpy")
    return lambda m, s, d: outer2_axpy(m, s, d, d)


def matmul(a, b):
    """a b for flat square matrices."""
    n = int(round(len(a) ** 0.5))
    return tuple(sum(a[k * n + q] * b[q * n + l] for q in range(n)) for k in range(n) for l in range(n))


@overload(matmul, jit_options=JIT_OPTIONS)
def _matmul(a, b):
    if _count(a, "matmul") == 4:
        return lambda a, b: (a[0] * b[0] + a[1] * b[2], a[0] * b[1] + a[1] * b[3],
                             a[2] * b[0] + a[3] * b[2], a[2] * b[1] + a[3] * b[3])

    def impl3(a, b):
        return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
                a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
                a[3] * b[0] + a[4] * b[3] + a[5] * b[6], a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
                a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
                a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
                a[6] * b[2] + a[7] * b[5] + a[8] * b[8])
    return impl3


def matvec(m, v):
    """m v."""
    n = len(v)
    return tuple(sum(m[a * n + b] * v[b] for b in range(n)) for a in range(n))


@overload(matvec, jit_options=JIT_OPTIONS)
def _matvec(m, v):
    if _count(m, "matvec") == 4:
        return lambda m, v: (m[0] * v[0] + m[1] * v[1], m[2] * v[0] + m[3] * v[1])
    return lambda m, v: (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
                         m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
                         m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def mean_matvec(m_i, m_j, v):
    """(m_i + m_j)/2 v."""
    a, b = matvec(m_i, v), matvec(m_j, v)
    return tuple(0.5 * (x + y) for x, y in zip(a, b))


@overload(mean_matvec, jit_options=JIT_OPTIONS)
def _mean_matvec(m_i, m_j, v):
    if _count(m_i, "mean_matvec") == 4:
        def impl2(m_i, m_j, v):
            return (0.5 * ((m_i[0] + m_j[0]) * v[0] + (m_i[1] + m_j[1]) * v[1]),
                    0.5 * ((m_i[2] + m_j[2]) * v[0] + (m_i[3] + m_j[3]) * v[1]))
        return impl2

    def impl3(m_i, m_j, v):
        return (0.5 * ((m_i[0] + m_j[0]) * v[0] + (m_i[1] + m_j[1]) * v[1] + (m_i[2] + m_j[2]) * v[2]),
                0.5 * ((m_i[3] + m_j[3]) * v[0] + (m_i[4] + m_j[4]) * v[1] + (m_i[5] + m_j[5]) * v[2]),
                0.5 * ((m_i[6] + m_j[6]) * v[0] + (m_i[7] + m_j[7]) * v[1] + (m_i[8] + m_j[8]) * v[2]))
    return impl3


def inverse(m):
    """m^-1 by the adjugate (m must be invertible)."""
    if len(m) == 4:
        det = m[0] * m[3] - m[1] * m[2]
        return (m[3] / det, -m[1] / det, -m[2] / det, m[0] / det)
    a, b, c, d, e, f, g, h, k = m
    co = (e * k - f * h, -(d * k - f * g), d * h - e * g)
    det = a * co[0] + b * co[1] + c * co[2]
    return (co[0] / det, -(b * k - c * h) / det, (b * f - c * e) / det,
            co[1] / det, (a * k - c * g) / det, -(a * f - c * d) / det,
            co[2] / det, -(a * h - b * g) / det, (a * e - b * d) / det)


@overload(inverse, jit_options=JIT_OPTIONS)
def _inverse(m):
    if _count(m, "inverse") == 4:
        def impl2(m):
            det = m[0] * m[3] - m[1] * m[2]
            return (m[3] / det, -m[1] / det, -m[2] / det, m[0] / det)
        return impl2

    def impl3(m):
        a, b, c, d, e, f, g, h, k = m
        c0 = e * k - f * h
        c1 = -(d * k - f * g)
        c2 = d * h - e * g
        det = a * c0 + b * c1 + c * c2
        return (c0 / det, -(b * k - c * h) / det, (b * f - c * e) / det,
                c1 / det, (a * k - c * g) / det, -(a * f - c * d) / det,
                c2 / det, -(a * h - b * g) / det, (a * e - b * d) / det)
    return impl3


def determinant(m):
    """det m of a flat 2 x 2 or 3 x 3 matrix."""
    if len(m) == 4:
        return m[0] * m[3] - m[1] * m[2]
    return m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6])


@overload(determinant, jit_options=JIT_OPTIONS)
def _determinant(m):
    if _count(m, "determinant") == 4:
        return lambda m: m[0] * m[3] - m[1] * m[2]
    return lambda m: (m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
                      + m[2] * (m[3] * m[7] - m[4] * m[6]))


def trace(m):
    """The trace of a flat 2 x 2 or 3 x 3 matrix."""
    return m[0] + m[3] if len(m) == 4 else m[0] + m[4] + m[8]


@overload(trace, jit_options=JIT_OPTIONS)
def _trace(m):
    if _count(m, "trace") == 4:
        return lambda m: m[0] + m[3]
    return lambda m: m[0] + m[4] + m[8]


@jit
def support_weight(div_r, dim):
    """w of the blend: 0 at the free-surface test, 1 where the support is full."""
    lo = FREE_SURFACE_DIV_R_SHARE * dim
    hi = FULL_SUPPORT_DIV_R_SHARE * dim
    return min(max((div_r - lo) / (hi - lo), 0.0), 1.0)


def blend(b, w):
    """w b + (1 - w) I."""
    n = int(round(len(b) ** 0.5))
    eye = identity(n)
    return tuple(w * x + (1.0 - w) * y for x, y in zip(b, eye))


@overload(blend, jit_options=JIT_OPTIONS)
def _blend(b, w):
    if _count(b, "blend") == 4:
        return lambda b, w: (w * b[0] + (1.0 - w), w * b[1], w * b[2], w * b[3] + (1.0 - w))
    return lambda b, w: (w * b[0] + (1.0 - w), w * b[1], w * b[2],
                         w * b[3], w * b[4] + (1.0 - w), w * b[5],
                         w * b[6], w * b[7], w * b[8] + (1.0 - w))


@jit
def correction_matrix(m, div_r, dim):
    """B_i from M_i and div r_i (= trace M_i): M^-1 with a full support, blended to I
    towards the free surface, I at it (where M may be singular)."""
    w = support_weight(div_r, dim)
    if w <= 0.0:
        return blend(m, 0.0)  # I, shaped like m
    return blend(inverse(m), w)


def load_matrix(a, i, col, dim):
    """The flat dim x dim matrix held in row i of `a` from column `col` on."""
    return tuple(float(a[i, col + k]) for k in range(dim * dim))


@overload(load_matrix, prefer_literal=True, jit_options=JIT_OPTIONS)
def _load_matrix(a, i, col, dim):
    if _literal_dim(dim, "load_matrix") == 2:
        return lambda a, i, col, dim: (a[i, col], a[i, col + 1], a[i, col + 2], a[i, col + 3])
    return lambda a, i, col, dim: (a[i, col], a[i, col + 1], a[i, col + 2], a[i, col + 3], a[i, col + 4],
                                   a[i, col + 5], a[i, col + 6], a[i, col + 7], a[i, col + 8])


def zero_matrix(dim):
    """The zero matrix as a flat tuple."""
    return (0.0,) * (dim * dim)


@overload(zero_matrix, prefer_literal=True, jit_options=JIT_OPTIONS)
def _zero_matrix(dim):
    if _literal_dim(dim, "zero_matrix") == 2:
        return lambda dim: (0.0, 0.0, 0.0, 0.0)
    return lambda dim: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jit
def velocity_gradient(h_sum, b):
    """grad v_i = H_i B_i with H_i = sum_j V_j (v_j - v_i) (x) grad_i W_ij (fluid j): exact for a
    linear velocity field where the support is full (H = A M for v = A x), blended like B_i
    towards a free surface. Row a, column b holds d v_a / d x_b."""
    return matmul(h_sum, b)
