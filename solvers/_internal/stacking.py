"""The two-sided form ``l <= C x <= u`` that OSQP, casadi and others take, and back.

``C = [A; G; I_B]`` with ``B`` the variables that have a finite bound, ``l = [b; -inf; lb_B]``,
``u = [b; h; ub_B]``. With the two-sided convention (multiplier positive at an active upper
side, negative at an active lower side, stationarity ``Px + q + C'w = 0``) the blocks of ``w``
are exactly our ``y``, ``z`` and ``z_box[B]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solvers.problem import QP

__all__ = ["TwoSided", "cached_two_sided", "two_sided"]


@dataclass(frozen=True, eq=False)
class TwoSided:
    """``l <= C x <= u`` for a QP; ``bounded`` lists the variables whose bounds are rows."""

    C: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    n_eq: int
    n_ineq: int
    bounded: np.ndarray
    n: int

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(y, z, z_box)`` from the stacked two-sided multipliers ``w``."""
        w = np.asarray(w, dtype=float).reshape(-1)
        m, p = self.n_eq, self.n_ineq
        z_box = np.zeros(self.n)
        z_box[self.bounded] = w[m + p:]
        return w[:m].copy(), w[m:m + p].copy(), z_box

    def stack(self, y: np.ndarray | None, z: np.ndarray | None,
              z_box: np.ndarray | None) -> np.ndarray:
        """The stacked multiplier ``w`` from ``(y, z, z_box)`` (``None`` counts as zero)."""
        m, p = self.n_eq, self.n_ineq
        parts = [
            np.zeros(m) if y is None else y,
            np.zeros(p) if z is None else z,
            np.zeros(self.bounded.size) if z_box is None else np.asarray(z_box)[self.bounded],
        ]
        return np.concatenate(parts)


def two_sided(qp: QP, *, bounds_as_rows: bool = True) -> TwoSided:
    """Stack ``qp``'s constraints as ``l <= C x <= u`` (bounds as rows unless told not to)."""
    if bounds_as_rows:
        bounded = np.flatnonzero(np.isfinite(qp.lb) | np.isfinite(qp.ub))
    else:
        bounded = np.zeros(0, dtype=int)
    I_B = sp.csc_matrix(
        (np.ones(bounded.size), (np.arange(bounded.size), bounded)), shape=(bounded.size, qp.n)
    )
    blocks = [M for M in (qp.A, qp.G, I_B) if M.shape[0]]
    C = blocks[0] if len(blocks) == 1 else sp.vstack(blocks or [qp.A], format="csc")
    l = np.concatenate([qp.b, np.full(qp.n_ineq, -np.inf), qp.lb[bounded]])
    u = np.concatenate([qp.b, qp.h, qp.ub[bounded]])
    return TwoSided(C=C, l=l, u=u, n_eq=qp.n_eq, n_ineq=qp.n_ineq, bounded=bounded, n=qp.n)


def cached_two_sided(qp: QP, *, bounds_as_rows: bool = True) -> TwoSided:
    """:func:`two_sided`, computed once per QP object."""
    from solvers._internal.cache import derived

    return derived(qp, f"two_sided(bounds_as_rows={bounds_as_rows})",
                   lambda: two_sided(qp, bounds_as_rows=bounds_as_rows))
