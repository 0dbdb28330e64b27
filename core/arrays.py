"""Array type aliases shared by the whole core (defined here only), and one array helper the
Picard windows and the identification's quadrature grid share."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray", "IntArray", "BoolArray", "split_evenly"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def split_evenly(edges: FloatArray, count: IntArray) -> FloatArray:
    """``edges`` with each interval ``[edges[i], edges[i+1]]`` cut into ``count[i]`` equal parts
    (sorted, unique; ``edges`` itself where every count is 1)."""
    if np.all(count == 1):
        return edges
    lengths = np.diff(edges)
    seg = np.repeat(np.arange(lengths.size), count)
    first = np.cumsum(count) - count
    k = np.arange(seg.size) - first[seg]
    return np.unique(np.append(edges[seg] + lengths[seg] * (k / count[seg]), edges[-1]))
