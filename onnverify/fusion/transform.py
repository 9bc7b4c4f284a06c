"""Rigid and similarity transforms ``T(p) = s R p + t`` and their closed-form least-squares fit.

The fit is Umeyama's (1991) solution of ``min_{s, R, t} sum_k ||s R a_k + t - b_k||^2`` over
rotations ``R`` (``det R = +1``: reflections are excluded, a mirrored map is not a pose) and,
when ``scale=True``, a positive scale ``s``. It is the inner step of the alternating solution of
eq:fusion_obj; the same form is the pose projection ``q^W = R_t q^C + t_t`` of the appendix
("Pose Projection") with ``s = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from onnverify.errors import InvalidValueError, ShapeError

__all__ = ["RigidTransform", "estimate_transform"]


@dataclass(frozen=True, eq=False)
class RigidTransform:
    """``T(p) = scale * rotation @ p + translation`` in R^d (d = 2 or 3), ``det(rotation) = +1``."""

    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        R = np.array(self.rotation, dtype=float)
        t = np.array(self.translation, dtype=float).reshape(-1)
        if R.ndim != 2 or R.shape[0] != R.shape[1] or R.shape[0] not in (2, 3):
            raise ShapeError(f"rotation: expected a 2x2 or 3x3 matrix, got shape {R.shape}", field="rotation")
        if t.shape != (R.shape[0],):
            raise ShapeError(
                f"translation: expected length {R.shape[0]}, got shape {t.shape}", field="translation"
            )
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise InvalidValueError("rotation/translation: expected finite values, found NaN or inf", field="rotation")
        if not np.allclose(R.T @ R, np.eye(R.shape[0]), atol=1e-8) or np.linalg.det(R) <= 0:
            raise InvalidValueError(
                f"rotation: expected an orthogonal matrix with det +1, got det={np.linalg.det(R):.6g}",
                field="rotation",
            )
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise InvalidValueError(f"scale: expected a finite value > 0, got {self.scale!r}", field="scale")
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "dim", R.shape[0])

    @classmethod
    def identity(cls, dim: int) -> RigidTransform:
        """The identity transform of R^dim."""
        return cls(np.eye(dim), np.zeros(dim))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """``T(p)`` for each row ``p`` of ``points`` (n x d), returned as a new array."""
        P = np.asarray(points, dtype=float)
        return self.scale * P @ self.rotation.T + self.translation

    def compose(self, other: RigidTransform) -> RigidTransform:
        """``self o other``: first ``other``, then ``self``."""
        return RigidTransform(
            self.rotation @ other.rotation,
            self.scale * self.rotation @ other.translation + self.translation,
            self.scale * other.scale,
        )

    def inverse(self) -> RigidTransform:
        """``T^{-1}(q) = R^T (q - t) / s``."""
        Rt = self.rotation.T
        return RigidTransform(Rt, -(Rt @ self.translation) / self.scale, 1.0 / self.scale)

    def as_matrix(self) -> np.ndarray:
        """The homogeneous (d+1) x (d+1) matrix."""
        M = np.eye(self.dim + 1)
        M[: self.dim, : self.dim] = self.scale * self.rotation
        M[: self.dim, self.dim] = self.translation
        return M


def _fit_batch(src: np.ndarray, dst: np.ndarray, scale: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Umeyama fit for a batch: ``src``, ``dst`` of shape (H, k, d); returns R (H,d,d), t (H,d), s (H,)."""
    mu_s = src.mean(axis=1)
    mu_d = dst.mean(axis=1)
    xs = src - mu_s[:, None, :]
    xd = dst - mu_d[:, None, :]
    k = src.shape[1]
    sigma = np.einsum("hki,hkj->hij", xd, xs) / k  # cross-covariance, Umeyama eq. (38)
    U, S, Vt = np.linalg.svd(sigma)
    d = src.shape[2]
    D = np.ones((src.shape[0], d))
    # det(U) det(V) < 0 means the best orthogonal fit is a reflection; flip the weakest axis.
    D[:, -1] = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    D[D[:, -1] == 0, -1] = 1.0
    R = np.einsum("hij,hj,hjk->hik", U, D, Vt)
    if scale:
        var_s = np.einsum("hki,hki->h", xs, xs) / k
        s = np.where(var_s > 0, np.einsum("hj,hj->h", S, D) / np.where(var_s > 0, var_s, 1.0), 1.0)
        s = np.where(s > 0, s, 1.0)
    else:
        s = np.ones(src.shape[0])
    t = mu_d - s[:, None] * np.einsum("hij,hj->hi", R, mu_s)
    return R, t, s


def estimate_transform(src: np.ndarray, dst: np.ndarray, *, scale: bool = False) -> RigidTransform:
    """Closed-form ``argmin_{s,R,t} sum_k ||s R src_k + t - dst_k||^2`` with ``det R = +1``.

    Umeyama's SVD solution of the inner problem of eq:fusion_obj for fixed correspondences
    (``s = 1`` unless ``scale=True``). With one pair the rotation is undetermined and the
    identity is returned (any rotation is a minimizer).
    """
    A = np.asarray(src, dtype=float)
    B = np.asarray(dst, dtype=float)
    if A.ndim != 2 or A.shape != B.shape or A.shape[0] == 0 or A.shape[1] not in (2, 3):
        raise ShapeError(
            f"src, dst: expected two (k, d) arrays of the same shape with k >= 1 and d in (2, 3), "
            f"got {A.shape} and {B.shape}",
            field="src",
        )
    if A.shape[0] == 1:
        return RigidTransform(np.eye(A.shape[1]), B[0] - A[0])
    R, t, s = _fit_batch(A[None], B[None], scale)
    return RigidTransform(R[0], t[0], float(s[0]))
