"""Small dense-vector kernels that avoid BLAS.

``numpy``'s ``a @ b`` on two vectors calls BLAS ``ddot``, whose worker threads spin while
waiting; on a shared machine a 20000-long dot product then takes milliseconds instead of
microseconds. The residuals take several dot products per solve, so they use these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dot", "norm2"]


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum_i a_i b_i`` without BLAS."""
    return float(np.multiply(a, b).sum())


def norm2(a: np.ndarray) -> float:
    """Euclidean norm without BLAS."""
    return float(np.sqrt(np.multiply(a, a).sum()))
