"""Class-posterior fusion by the normalized geometric mean (appendix "Semantic Fusion Probability").

``P(c | s) = K exp( (1/N) sum_t log P_t(c | s) )`` with ``K`` chosen so that ``sum_c P(c | s) = 1``.
"""

from __future__ import annotations

import numpy as np

from onnverify.errors import FusionError, InvalidValueError, ShapeError

__all__ = ["fuse_posteriors"]


def fuse_posteriors(posteriors: np.ndarray, *, weights: np.ndarray | None = None) -> np.ndarray:
    """Normalized geometric mean of ``N`` frame posteriors over the last axis (classes).

    ``posteriors`` has shape (N, K) (one object) or (N, n, K) (n objects seen in N frames).
    ``weights`` (length N, >= 0, not all 0) generalizes the plain ``1/N`` average of the
    appendix to ``w_t / sum w``. Computed in log space with the maximum subtracted, so tiny
    probabilities do not underflow. Classes given probability 0 by some frame get 0. Raises
    ``FusionError`` when every class has probability 0 in some frame (the frames disagree
    completely and the normalization constant ``K`` does not exist).
    """
    Q = np.asarray(posteriors, dtype=float)
    if Q.ndim not in (2, 3) or Q.shape[0] == 0:
        raise ShapeError(f"posteriors: expected shape (N, K) or (N, n, K) with N >= 1, got {Q.shape}", field="posteriors")
    if not np.all(np.isfinite(Q)) or np.any(Q < 0):
        raise InvalidValueError("posteriors: expected finite probabilities >= 0", field="posteriors")
    if weights is None:
        w = np.full(Q.shape[0], 1.0 / Q.shape[0])
    else:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (Q.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InvalidValueError(
                f"weights: expected {Q.shape[0]} finite values >= 0, not all 0, got {np.asarray(weights).tolist()}",
                field="weights",
            )
        w = w / w.sum()
    with np.errstate(divide="ignore"):
        logQ = np.log(Q)
    # A zero weight must not let a zero probability veto a class: 0 * log 0 is taken as 0.
    wshape = (-1,) + (1,) * (Q.ndim - 1)
    with np.errstate(invalid="ignore"):
        terms = np.where(w.reshape(wshape) > 0, w.reshape(wshape) * logQ, 0.0)
    log_mean = terms.sum(axis=0)
    top = log_mean.max(axis=-1, keepdims=True)
    if np.any(~np.isfinite(top)):
        where = np.argwhere(~np.isfinite(top[..., 0])).ravel().tolist()
        raise FusionError(
            f"posteriors: the frames give every class probability 0 for object(s) {where}; "
            "their normalized geometric mean is undefined",
            field="posteriors",
        )
    fused = np.exp(log_mean - top)
    return fused / fused.sum(axis=-1, keepdims=True)
