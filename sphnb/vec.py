"""Small fixed-length vectors as tuples, for code that is the same in 2-D and 3-D.

A position, velocity or gradient inside compiled code is a tuple of `dim` floats.
The functions below work on such tuples; numba specialises each one for the tuple
length it sees (2 or 3), so a term written once with them compiles to the same
straight-line arithmetic as hand-unrolled code, and the dimension of a run is fixed
when its passes are compiled (`load` and `zeros` take it as a compile-time constant).

They also run as plain Python on tuples or NumPy rows, which is how the tests and the
NumPy reference implementations use them.
"""
import math

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from .jit import JIT_OPTIONS, term

__all__ = ["load", "load_at", "store", "add_into", "zeros", "take", "add", "sub", "scale", "axpy", "dot", "norm2", "wrap_separation"]


def _length(t, name):
    if not isinstance(t, types.UniTuple) or t.count not in (2, 3):
        raise TypingError(f"{name}: expected a tuple of 2 or 3 numbers, got {t}")
    return t.count


def _literal_dim(dim, name):
    if not isinstance(dim, types.IntegerLiteral) or dim.literal_value not in (2, 3):
        raise TypingError(f"{name}: the dimension must be the compile-time constant 2 or 3, got {dim}")
    return dim.literal_value


# ------------------------------------------------------------------ array rows


def load(a, i, dim):
    """Row i of an (N, dim) array as a tuple."""
    return tuple(float(a[i, k]) for k in range(dim))


@overload(load, prefer_literal=True, jit_options=JIT_OPTIONS)
def _load(a, i, dim):
    n = _literal_dim(dim, "load")
    if n == 2:
        return lambda a, i, dim: (a[i, 0], a[i, 1])
    return lambda a, i, dim: (a[i, 0], a[i, 1], a[i, 2])


def load_at(a, i, col, dim):
    """Columns col .. col + dim - 1 of row i of `a` as a tuple."""
    return tuple(float(a[i, col + k]) for k in range(dim))


@overload(load_at, prefer_literal=True, jit_options=JIT_OPTIONS)
def _load_at(a, i, col, dim):
    n = _literal_dim(dim, "load_at")
    if n == 2:
        return lambda a, i, col, dim: (a[i, col], a[i, col + 1])
    return lambda a, i, col, dim: (a[i, col], a[i, col + 1], a[i, col + 2])


def store(a, i, v):
    """a[i, :] = v."""
    for k in range(len(v)):
        a[i, k] = v[k]


@overload(store, jit_options=JIT_OPTIONS)
def _store(a, i, v):
    n = _length(v, "store")

    def impl(a, i, v):
        for k in range(n):
            a[i, k] = v[k]

    return impl


def add_into(a, i, v):
    """a[i, :] += v."""
    for k in range(len(v)):
        a[i, k] += v[k]


@overload(add_into, jit_options=JIT_OPTIONS)
def _add_into(a, i, v):
    n = _length(v, "add_into")

    def impl(a, i, v):
        for k in range(n):
            a[i, k] += v[k]

    return impl


def zeros(dim):
    """The zero vector."""
    return (0.0,) * dim


@overload(zeros, prefer_literal=True, jit_options=JIT_OPTIONS)
def _zeros(dim):
    n = _literal_dim(dim, "zeros")
    if n == 2:
        return lambda dim: (0.0, 0.0)
    return lambda dim: (0.0, 0.0, 0.0)


def take(x, y, z, dim):
    """(x, y) in 2-D, (x, y, z) in 3-D: a vector from the per-axis fields of a flat named tuple
    (numba's parallel loops cannot pass named tuples that hold tuples)."""
    return (x, y, z)[:dim]


@overload(take, prefer_literal=True, jit_options=JIT_OPTIONS)
def _take(x, y, z, dim):
    if _literal_dim(dim, "take") == 2:
        return lambda x, y, z, dim: (x, y)
    return lambda x, y, z, dim: (x, y, z)


# ------------------------------------------------------------------ algebra


def add(a, b):
    """a + b."""
    return tuple(x + y for x, y in zip(a, b))


@overload(add, jit_options=JIT_OPTIONS)
def _add(a, b):
    if _length(a, "add") == 2:
        return lambda a, b: (a[0] + b[0], a[1] + b[1])
    return lambda a, b: (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    """a - b."""
    return tuple(x - y for x, y in zip(a, b))


@overload(sub, jit_options=JIT_OPTIONS)
def _sub(a, b):
    if _length(a, "sub") == 2:
        return lambda a, b: (a[0] - b[0], a[1] - b[1])
    return lambda a, b: (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s, a):
    """s a for a number s."""
    return tuple(s * x for x in a)


@overload(scale, jit_options=JIT_OPTIONS)
def _scale(s, a):
    if _length(a, "scale") == 2:
        return lambda s, a: (s * a[0], s * a[1])
    return lambda s, a: (s * a[0], s * a[1], s * a[2])


def axpy(a, s, b):
    """a + s b."""
    return tuple(x + s * y for x, y in zip(a, b))


@overload(axpy, jit_options=JIT_OPTIONS)
def _axpy(a, s, b):
    if _length(a, "axpy") == 2:
        return lambda a, s, b: (a[0] + s * b[0], a[1] + s * b[1])
    return lambda a, s, b: (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


def dot(a, b):
    """a . b."""
    return sum(x * y for x, y in zip(a, b))


@overload(dot, jit_options=JIT_OPTIONS)
def _dot(a, b):
    if _length(a, "dot") == 2:
        return lambda a, b: a[0] * b[0] + a[1] * b[1]
    return lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm2(a):
    """|a|^2."""
    return dot(a, a)


@overload(norm2, jit_options=JIT_OPTIONS)
def _norm2(a):
    if _length(a, "norm2") == 2:
        return lambda a: a[0] * a[0] + a[1] * a[1]
    return lambda a: a[0] * a[0] + a[1] * a[1] + a[2] * a[2]


# ------------------------------------------------------------------ periodic images


def _image(d, length, periodic):
    return d - length * round(d / length) if periodic else d


def wrap_separation(d, lengths, periodic):
    """The minimum image of a separation d: along each periodic axis of the given length,
    d is wrapped into [-L/2, L/2]. `periodic` is a tuple of booleans; when it is a
    compile-time constant the non-periodic axes cost nothing."""
    return tuple(_image(x, L, p) for x, L, p in zip(d, lengths, periodic))


@term
def _minimum_image(d, length, periodic):
    if periodic:
        return d - length * np.rint(d / length)
    return d


@overload(wrap_separation, jit_options=JIT_OPTIONS)
def _wrap_separation(d, lengths, periodic):
    if _length(d, "wrap_separation") == 2:
        return lambda d, lengths, periodic: (_minimum_image(d[0], lengths[0], periodic[0]),
                                             _minimum_image(d[1], lengths[1], periodic[1]))
    return lambda d, lengths, periodic: (_minimum_image(d[0], lengths[0], periodic[0]),
                                         _minimum_image(d[1], lengths[1], periodic[1]),
                                         _minimum_image(d[2], lengths[2], periodic[2]))


def norm(a):
    """|a| (Python side)."""
    return math.sqrt(norm2(a))


@term
def capped(a, cap):
    """`a` scaled down to length `cap` where it is longer (the shifting and declumping caps)."""
    a2 = norm2(a)
    if a2 > cap * cap:
        return scale(cap / np.sqrt(a2), a)
    return a
