"""Vectors as tuples of three component arrays (private to the optics package).

Contiguous element-wise products of the components are several times faster in numpy than
reductions over a trailing axis of length 3; the public functions take and return (..., 3)
arrays and use these internally.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Vec = tuple[NDArray, NDArray, NDArray]


def split3(v: NDArray) -> Vec:
    return v[..., 0], v[..., 1], v[..., 2]


def stack3(v: Vec) -> NDArray:
    return np.stack(np.broadcast_arrays(*v), axis=-1)


def dot(a: Vec, b: Vec) -> NDArray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def neg(a: Vec) -> Vec:
    return (-a[0], -a[1], -a[2])


def unit(v: Vec) -> tuple[Vec, NDArray]:
    """v/|v| and |v|; zero vectors stay zero."""
    norm = np.sqrt(dot(v, v))
    inv = 1.0 / np.where(norm > 0, norm, 1.0)
    return (v[0] * inv, v[1] * inv, v[2] * inv), norm


def select(mask: NDArray, a: Vec, b: Vec) -> Vec:
    return tuple(np.where(mask, x, y) for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


def as_vec(v) -> Vec:
    return split3(np.asarray(v, dtype=float))
