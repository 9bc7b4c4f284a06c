"""Helpers shared by the ONN-layer claims (Theorems 1, 2, 5, 6): scene encoding, dense views
of a scene's cochain data, numerical rank with a stated gap, and exact (FLINT) rechecks.

Private to :mod:`certificates.catalog` (the registry skips modules starting with ``_``).
"""

from __future__ import annotations

import math
from fractions import Fraction
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from certificates.registry import tolerance_value
from certificates.core import SolveRecord
from certificates.errors import ClaimInputError

__all__ = [
    "DENSE_MAX",
    "EXACT_MAX",
    "ProgramInput",
    "as_matrix",
    "as_vector",
    "check_scene",
    "decode_scene",
    "encode_scene",
    "numerical_rank",
    "orthonormal_null_basis",
    "own_record",
    "rank_record",
    "solver_tolerance",
]

#: The ONN certificates use dense linear algebra (eigen/singular value decompositions are
#: what makes their constants tight); above this size they refuse rather than hang.
DENSE_MAX = 1500


#: Exact rechecks (rational arithmetic) are attempted up to this many unknowns; above it the
#: recheck reports "not possible" and a violation stays at float rigor.
EXACT_MAX = 120


def exact_allowed(n: int) -> bool:
    """Whether an exact recheck on ``n`` unknowns is affordable."""
    return n <= EXACT_MAX


def carried_out(result: tuple[bool | None, Any]) -> tuple[bool, Any]:
    """The ``(confirmed, rigor)`` of a recheck that was carried out (its budget already passed).

    Its ``None`` (from :func:`certificates.exact.recheck_violation`: a straddling ball, or an exact
    step that failed, e.g. an exactly singular system) says the recheck decided nothing, so it does
    not confirm the float violation: ``False`` (INCONCLUSIVE in :func:`certificates.decide`). Only a
    recheck that does not exist on the input (over the exact budget) may answer ``None``, which
    ``decide`` reads as "not possible" and reports REFUTED at the float rigor.
    """
    confirmed, rigor = result
    return confirmed is True, rigor


def _to_fmpq_mat(M: Any) -> Any:
    from flint import fmpq, fmpq_mat

    from certificates.exact import to_fraction

    arr = np.asarray(M, dtype=object)
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    rows, cols = arr.shape
    out = fmpq_mat(rows, cols)
    for (i, j), v in np.ndenumerate(arr):
        f = to_fraction(v)
        if f:
            out[i, j] = fmpq(f.numerator, f.denominator)
    return out


def _from_fmpq_mat(M: Any) -> np.ndarray:
    out = np.empty((M.nrows(), M.ncols()), dtype=object)
    for i in range(M.nrows()):
        for j in range(M.ncols()):
            e = M[i, j]
            out[i, j] = Fraction(int(e.p), int(e.q))
    return out


def fmat_mul(A: Any, B: Any) -> np.ndarray:
    """The exact product ``A @ B`` of rational (or float) matrices, computed by FLINT."""
    vector = np.asarray(B, dtype=object).ndim == 1
    out = _from_fmpq_mat(_to_fmpq_mat(A) * _to_fmpq_mat(B))
    return out[:, 0] if vector else out


def is_pd_exact(S: Any) -> bool:
    """Whether the exactly symmetric rational matrix ``S`` is positive definite: every leading
    principal minor is > 0 (Sylvester), each determinant computed by FLINT."""
    from flint import fmpq_mat

    F = _to_fmpq_mat(S)
    n = F.nrows()
    for k in range(1, n + 1):
        sub = fmpq_mat(k, k)
        for i in range(k):
            for j in range(k):
                sub[i, j] = F[i, j]
        if sub.det() <= 0:
            return False
    return True


def is_psd_exact(S: Any) -> bool:
    """Whether the exactly symmetric rational matrix ``S`` is positive semidefinite, by an exact
    LDL' elimination without pivoting: a negative pivot means not PSD; a zero pivot is allowed only
    with a zero remaining row (for a PSD matrix a zero diagonal entry forces it)."""
    from fractions import Fraction

    from certificates.exact import to_fractions

    A = np.array(to_fractions(np.asarray(S, dtype=object) if np.asarray(S).dtype == object
                              else np.asarray(S, dtype=float)), dtype=object)
    n = A.shape[0]
    for k in range(n):
        d = A[k, k]
        if d < 0:
            return False
        if d == 0:
            if any(A[k, j] != 0 for j in range(k + 1, n)):
                return False
            continue
        for i in range(k + 1, n):
            f = Fraction(A[i, k]) / d
            if f:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return True


def check_scene(scene: Any, field: str = "scene") -> Any:
    """``scene`` if it is an :class:`onnverify.Scene`, else :class:`ClaimInputError`."""
    from onnverify.scene import Scene

    if not isinstance(scene, Scene):
        raise ClaimInputError(f"{field}: expected an onnverify.Scene, got {type(scene).__name__}", field=field)
    return scene


def encode_scene(scene: Any) -> dict[str, Any]:
    """The JSON form of a scene (``Scene.to_dict``, which round-trips exactly)."""
    return check_scene(scene).to_dict()


def decode_scene(data: Mapping[str, Any]) -> Any:
    """The inverse of :func:`encode_scene`."""
    from onnverify.scene import Scene

    return Scene.from_dict(dict(data))


def dense(M: Any) -> np.ndarray:
    """A dense float copy of a (sparse or dense) matrix."""
    if hasattr(M, "toarray"):
        M = M.toarray()
    return np.array(M, dtype=float)


def check_size(n: int, what: str) -> None:
    """Raise :class:`onnverify.errors.OverBudgetError` above :data:`DENSE_MAX` unknowns."""
    if n > DENSE_MAX:
        from onnverify.errors import OverBudgetError

        raise OverBudgetError(
            f"{what}: {n} unknowns; the ONN certificates use dense decompositions up to {DENSE_MAX}",
            field=what,
        )


def as_matrix(value: Any, field: str, *, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """A finite 2-D float array, or :class:`ClaimInputError` naming ``field``."""
    try:
        arr = dense(value)
    except (TypeError, ValueError) as err:
        raise ClaimInputError(f"{field}: expected a numeric matrix ({err})", field=field) from err
    if arr.ndim == 1 and shape is not None and shape[0] == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ClaimInputError(f"{field}: expected a 2-D matrix, got shape {arr.shape}", field=field)
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and arr.shape[axis] != want:
                raise ClaimInputError(f"{field}: expected shape {shape}, got {arr.shape}", field=field)
    if not np.all(np.isfinite(arr)):
        raise ClaimInputError(f"{field}: expected finite entries, found NaN or inf", field=field)
    return arr


def as_vector(value: Any, field: str, length: int | None = None) -> np.ndarray:
    """A finite 1-D float array, or :class:`ClaimInputError` naming ``field``."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ClaimInputError(f"{field}: expected a numeric vector ({err})", field=field) from err
    if length is not None and arr.size != length:
        raise ClaimInputError(f"{field}: expected length {length}, got {arr.size}", field=field)
    if not np.all(np.isfinite(arr)):
        raise ClaimInputError(f"{field}: expected finite entries, found NaN or inf", field=field)
    return arr


def solver_tolerance(tolerance: Any) -> Any:
    """The ``tolerance=`` to pass to :func:`solvers.solve` for a claim's tolerance argument."""
    from solvers.tolerance import Tolerance

    if isinstance(tolerance, str) or isinstance(tolerance, Tolerance):
        return tolerance
    t = tolerance_value(tolerance)
    return Tolerance(t, t, t)


#: Relative rank cut: singular values below ``RANK_RTOL * max(1, sigma_max)`` count as zero.
RANK_RTOL = 1e-9


def rank_tolerance(s: np.ndarray, shape: tuple[int, int]) -> float:
    """The rank cut ``RANK_RTOL * max(1, sigma_max)`` (stated in reports)."""
    top = float(s[0]) if s.size else 0.0
    return RANK_RTOL * max(top, 1.0)


def numerical_rank(M: np.ndarray, *, gap: float = 1e3) -> dict[str, Any]:
    """Numerical rank of ``M`` from its singular values, with a check that the decision is clear.

    The rank counts singular values above ``tol = 1e-9 max(1, sigma_max)``. The decision is
    *clear* when the nearest singular values on either side of the cut are at least a factor
    ``gap`` from it (kept ones above ``gap tol``, dropped ones below ``tol / gap``, which a
    computed zero, of order ``eps sigma_max``, always is). An unclear decision makes the dependent verdict
    INCONCLUSIVE (through :func:`rank_record`).
    """
    M = np.asarray(M, dtype=float)
    if M.size == 0:
        return {"rank": 0, "tol": 0.0, "sigma": np.zeros(0), "clear": True, "sigma_above": math.inf,
                "sigma_below": 0.0}
    s = np.linalg.svd(M, compute_uv=False)
    tol = rank_tolerance(s, M.shape)
    r = int(np.sum(s > tol))
    above = float(s[r - 1]) if r > 0 else math.inf
    below = float(s[r]) if r < s.size else 0.0
    clear = (above > gap * tol) and (below < tol / gap)
    return {"rank": r, "tol": tol, "sigma": s, "clear": bool(clear), "sigma_above": above, "sigma_below": below}


def rank_record(label: str, info: Mapping[str, Any]) -> SolveRecord:
    """A :class:`SolveRecord` for a rank decision of our own: accurate iff the gap is clear."""
    return SolveRecord(
        label=label,
        backend="numpy.linalg.svd",
        status="OPTIMAL" if info["clear"] else "AMBIGUOUS_RANK",
        native_status=f"rank {info['rank']} at tol {info['tol']:.3g}",
        accurate=bool(info["clear"]),
        residuals={
            "rank_tol": float(info["tol"]),
            "sigma_last_kept": float(info["sigma_above"]) if math.isfinite(info["sigma_above"]) else 0.0,
            "sigma_first_dropped": float(info["sigma_below"]),
        },
    )


def own_record(label: str, method: str, *, accurate: bool, residuals: Mapping[str, float],
               iterations: int | None = None, status: str | None = None) -> SolveRecord:
    """A :class:`SolveRecord` for a structured method of ours judged by its own residual check."""
    return SolveRecord(
        label=label,
        backend=method,
        status=status or ("OPTIMAL" if accurate else "INACCURATE"),
        native_status="own residual check",
        accurate=bool(accurate),
        residuals={k: float(v) for k, v in residuals.items()},
        iterations=iterations,
    )


def orthonormal_null_basis(C: np.ndarray, n: int) -> tuple[np.ndarray, dict[str, Any]]:
    """An orthonormal basis ``Z`` (``n x (n - rank C)``) of ``ker C`` and the rank decision."""
    if C.shape[0] == 0:
        return np.eye(n), {"rank": 0, "tol": 0.0, "sigma": np.zeros(0), "clear": True,
                           "sigma_above": math.inf, "sigma_below": 0.0}
    info = numerical_rank(C)
    _, _, Vt = np.linalg.svd(C, full_matrices=True)
    return Vt[info["rank"]:].T.copy(), info


def frac_vec(values: Sequence[Any]) -> np.ndarray:
    """Exact Fractions of a vector (floats converted exactly)."""
    from certificates.exact import to_fractions

    return to_fractions(np.asarray(values, dtype=float).reshape(-1))


def frac_dot(u: np.ndarray, v: np.ndarray) -> Any:
    """Exact inner product of two Fraction vectors."""
    from fractions import Fraction

    total = Fraction(0)
    for a, b in zip(u, v):
        total += a * b
    return total


def exact_projector(C: np.ndarray) -> np.ndarray:
    """The exact orthogonal projector ``I - C'(CC')^{-1}C`` onto ``ker C`` for full-row-rank ``C``."""
    from flint import fmpq_mat

    n = C.shape[1]
    eye = fmpq_mat(n, n)
    for i in range(n):
        eye[i, i] = 1
    if C.shape[0] == 0:
        return _from_fmpq_mat(eye)
    Cq = _to_fmpq_mat(C)
    try:
        X = (Cq * Cq.transpose()).solve(Cq)  # (CC')^{-1} C, exactly
    except ZeroDivisionError as err:
        from certificates.errors import ExactArithmeticError

        raise ExactArithmeticError("C: exactly rank deficient, no orthogonal projector formula", field="C") from err
    return _from_fmpq_mat(eye - Cq.transpose() * X)


def _frac_shift(S: np.ndarray, c: Fraction, sign: int) -> np.ndarray:
    """``sign * (S - c I)`` as an exact Fraction matrix."""
    out = to_fractions_matrix(S)
    for i in range(out.shape[0]):
        out[i, i] = out[i, i] - c
    return out if sign > 0 else -out


def to_fractions_matrix(S: np.ndarray) -> np.ndarray:
    from certificates.exact import to_fractions

    return to_fractions(np.asarray(S, dtype=object) if np.asarray(S).dtype == object else np.asarray(S, dtype=float))


def exact_extreme_eigs(S: np.ndarray) -> tuple[tuple[Fraction, Fraction], tuple[Fraction, Fraction]]:
    """Rigorous rational enclosures ``(lo, hi)`` of ``lambda_min`` and ``lambda_max`` of the
    symmetric ``S`` (exactly symmetric floats, or Fractions).

    The inner ends are Rayleigh quotients of the float eigenvectors, computed exactly; the outer
    ends are the float eigenvalue moved out by a small margin and certified by an exact LDL'
    positive-definiteness test of ``S - c I`` (or ``c I - S``). Works for repeated eigenvalues,
    where ball eigensolvers give up.
    """
    from certificates.errors import ExactArithmeticError

    Sf = np.asarray(S, dtype=float)
    lam, V = np.linalg.eigh(Sf)
    Sx = to_fractions_matrix(S)
    out = []
    for idx, sign in ((0, 1), (-1, -1)):
        v = frac_vec(V[:, idx])
        inner = frac_dot(v, Sx @ v) / frac_dot(v, v)
        scale = max(1.0, abs(float(lam[idx])))
        for k in range(8):
            c = Fraction(float(lam[idx]) - sign * 10.0 ** (-10 + k) * scale)
            if is_pd_exact(_frac_shift(S, c, sign)):
                break
        else:
            raise ExactArithmeticError("matrix: could not certify an eigenvalue bound", field="matrix")
        out.append((c, inner) if sign > 0 else (inner, c))
    return out[0], out[1]


def interval_ball(lo: Fraction, hi: Fraction) -> Any:
    """An arb ball containing the rational interval ``[lo, hi]``."""
    from flint import arb, fmpq

    mid, rad = (lo + hi) / 2, (hi - lo) / 2
    return arb(fmpq(mid.numerator, mid.denominator), fmpq(rad.numerator, rad.denominator))


def ball_eig_bounds(M: np.ndarray) -> tuple[Any, Any]:
    """Certified enclosures (arb balls) of the smallest and largest eigenvalue of symmetric ``M``."""
    S = np.asarray(M, dtype=float)
    S = np.triu(S) + np.triu(S, 1).T  # exactly symmetric copy (upper triangle mirrored)
    (lo0, hi0), (lo1, hi1) = exact_extreme_eigs(S)
    return interval_ball(lo0, hi0), interval_ball(lo1, hi1)


# ---------------------------------------------------------------------------- users' own programs


@dataclass(frozen=True, eq=False)
class ProgramInput:
    """A user's own quadratic program for Theorems 1 and 5 (no scene needed).

    Task energy ``L(x) = 1/2 x'Px + c'x`` (def:energy_operator), constraints ``Cx = tau``
    (def:constraint_violation; ``C`` may have zero rows), and for Theorem 1 the consensus matrix
    ``L1`` of eq:consensus_energy (symmetric positive semidefinite; default 0). Build it directly or
    through a claim: ``certificates.claim("T5.exact_penalty").from_program(P=..., c=..., C=..., tau=...)``.

    Validation raises :class:`ClaimInputError` naming the field (shapes, NaN/inf, a non-symmetric
    ``P`` or ``L1``, an indefinite ``L1``). Properties of the program that a theorem assumes (``P``
    positive definite, ``rank(C) = q``, ``tau in range(C)``) are not validated here: the
    certificates check and report them as assumptions.

    Attributes:
        P: ``n x n`` symmetric; c: ``n``; C: ``q x n``; tau: ``q``; L1: ``n x n`` or ``None``;
        name: a label for reports.
    """

    P: Any
    c: Any
    C: Any
    tau: Any
    L1: Any = None
    name: str = "user program"

    def __post_init__(self) -> None:
        P = as_matrix(self.P, "P")
        n = P.shape[0]
        if P.shape != (n, n):
            raise ClaimInputError(f"P: expected a square matrix, got shape {P.shape}", field="P")
        _check_symmetric(P, "P")
        c = as_vector(self.c, "c", n)
        C = np.zeros((0, n)) if self.C is None or np.size(self.C) == 0 else as_matrix(self.C, "C", shape=(None, n))
        tau = as_vector(np.zeros(0) if self.tau is None else self.tau, "tau", C.shape[0])
        L1 = np.zeros((n, n)) if self.L1 is None else as_matrix(self.L1, "L1", shape=(n, n))
        _check_symmetric(L1, "L1")
        if n and self.L1 is not None:
            low = float(np.linalg.eigvalsh(L1)[0])
            if low < -1e-10 * max(1.0, float(np.abs(L1).max())):
                raise ClaimInputError(f"L1: expected a positive semidefinite matrix (eq:consensus_energy), "
                                      f"lambda_min(L1) = {low:.3g}", field="L1")
        if not isinstance(self.name, str):
            raise ClaimInputError(f"name={self.name!r}: expected a string", field="name")
        for key, value in (("P", P), ("c", c), ("C", C), ("tau", tau), ("L1", L1)):
            object.__setattr__(self, key, value)

    @property
    def n(self) -> int:
        return int(self.P.shape[0])

    @property
    def q(self) -> int:
        return int(self.C.shape[0])

    def to_dict(self) -> dict[str, Any]:
        """JSON form (exact: floats round-trip through repr)."""
        return {"P": self.P.tolist(), "c": self.c.tolist(), "C": self.C.tolist(), "tau": self.tau.tolist(),
                "L1": self.L1.tolist(), "name": self.name, "n": self.n}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ProgramInput:
        n = int(data.get("n", len(data["c"])))
        C = data.get("C") or np.zeros((0, n))
        return cls(P=data["P"], c=data["c"], C=np.asarray(C, dtype=float).reshape(-1, n), tau=data.get("tau") or [],
                   L1=data.get("L1"), name=data.get("name", "user program"))

    @classmethod
    def from_scene(cls, scene: Any) -> ProgramInput:
        """The program a scene defines: ``P = W``, ``c = -W x_hat``, its ``C``, ``tau`` and ``L1``."""
        check_scene(scene)
        w = np.asarray(scene.edge_weights, dtype=float)
        C = dense(scene.C).reshape(-1, scene.n_edges)
        return cls(P=np.diag(w), c=-w * np.asarray(scene.x_hat, dtype=float), C=C, tau=np.asarray(scene.tau, float),
                   L1=dense(scene.L1), name=f"program of {scene.name}")


def _check_symmetric(M: np.ndarray, field: str) -> None:
    asym = float(np.abs(M - M.T).max(initial=0.0))
    if asym > 1e-12 * max(1.0, float(np.abs(M).max(initial=0.0))):
        raise ClaimInputError(f"{field}: expected a symmetric matrix, max |{field} - {field}'| = {asym:.3g}", field=field)


def check_scene_or_program(scene: Any, program: Any) -> None:
    """Exactly one of a scene or a :class:`ProgramInput`, validated (the input of T1, T5, T6)."""
    if (scene is None) == (program is None):
        raise ClaimInputError("scene, program: expected exactly one of a scene or a ProgramInput",
                              field="scene" if scene is None else "program")
    if scene is not None:
        check_scene(scene)
    else:
        check_program(program)


def check_program(value: Any, field: str = "program") -> ProgramInput:
    """``value`` if it is a :class:`ProgramInput`, else :class:`ClaimInputError`."""
    if not isinstance(value, ProgramInput):
        raise ClaimInputError(f"{field}: expected a ProgramInput, got {type(value).__name__}", field=field)
    return value


def program_strategy(*, n_range: tuple[int, int] = (2, 5), rows: str = "full", consensus: bool = False) -> Any:
    """Hypothesis strategy of user programs: ``P = B'B + d I`` (SPD), ``C`` with ``q < n`` random rows
    (``rows="full"``: full row rank almost surely; ``"duplicate"``: the first row repeated with
    another right-hand side, so ``tau`` is not in ``range(C)``), ``L1 = G'G`` when ``consensus``."""
    from hypothesis import strategies as st

    num = st.floats(-2, 2, allow_nan=False, width=32)

    @st.composite
    def build(draw: Any) -> ProgramInput:
        n = draw(st.integers(*n_range))
        q = draw(st.integers(1, n - 1))
        B = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=n, max_size=n)))
        d = draw(st.floats(0.1, 2.0))
        P = B.T @ B + d * np.eye(n)
        c = np.array(draw(st.lists(num, min_size=n, max_size=n)))
        C = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=q, max_size=q)))
        # Plus 3 on q distinct coordinates, so that C keeps full row rank as hypothesis shrinks it.
        cols = draw(st.permutations(range(n)))[:q]
        C[np.arange(q), cols] += 3.0
        tau = np.array(draw(st.lists(num, min_size=q, max_size=q)))
        if rows == "duplicate":
            offset = draw(st.floats(0.1, 3.0) | st.floats(-3.0, -0.1))
            C, tau = np.vstack([C, C[:1]]), np.concatenate([tau, tau[:1] + offset])
        L1 = None
        if consensus:
            G = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=1, max_size=n)))
            L1 = G.T @ G
        return ProgramInput(P=P, c=c, C=C, tau=tau, L1=L1, name="drawn program")

    return build()
