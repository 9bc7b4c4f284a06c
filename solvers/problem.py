"""The quadratic program every backend solves.

.. math::

    \\min_x \\tfrac12 x^\\top P x + q^\\top x
    \\quad \\text{s.t.} \\quad A x = b,\\; G x \\le h,\\; lb \\le x \\le ub

Matrices are read as ``scipy.sparse.csc_matrix`` (``P`` in full symmetric form; a frozen
canonical CSR ``A`` or ``G`` is kept as given and converted on first access), vectors as
read-only 1-D float arrays. Missing constraints are stored as empty matrices (``A`` of
shape ``(0, n)``) and missing bounds as infinities, so a backend never tests for ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from solvers._internal.convexity import Convexity, NotPSD, check_convexity, gram_convexity
from solvers.errors import (
    BoundsError,
    MissingDataError,
    NonFiniteError,
    NotConvexError,
    NotSymmetricError,
    ProblemError,
    ShapeError,
)

__all__ = ["QP"]


_REAL_KINDS = frozenset("iuf")  # signed and unsigned integers, floats
_KIND_TEXT = {
    "b": "booleans (dtype bool; a bool is not a number: pass 0.0/1.0)",
    "c": "complex values (dtype {dtype}; the imaginary part would be discarded: pass {field}.real "
         "if that is intended)",
    "U": "strings (dtype {dtype})",
    "S": "bytes (dtype {dtype})",
    "O": "Python objects (dtype object, e.g. {example}); convert with np.asarray(..., dtype=float)",
    "M": "datetimes (dtype {dtype})",
    "m": "time deltas (dtype {dtype})",
    "V": "structured records (dtype {dtype})",
}


_NO_SAMPLE = object()


def _check_real_dtype(dtype: np.dtype, field: str, sample: Any = _NO_SAMPLE) -> None:
    """Refuse a dtype that ``astype(float)`` would cast with a loss or a guess.

    Complex values would lose their imaginary part (NumPy only warns), booleans and strings
    (``"1.5"``) would be read as numbers, and object arrays hide anything; only integer and
    floating dtypes are QP data.
    """
    if dtype.kind in _REAL_KINDS:
        return
    example = "unknown" if sample is _NO_SAMPLE else type(sample).__name__
    text = _KIND_TEXT.get(dtype.kind, "dtype {dtype}").format(dtype=dtype, field=field,
                                                               example=example)
    raise ProblemError(f"{field}: expected real numbers (an integer or float dtype), got {text}",
                       field=field, dtype=str(dtype))


def _first_non_number(arr: np.ndarray) -> Any:
    for item in arr.flat:
        if not isinstance(item, (int, float, np.integer, np.floating)) or isinstance(item, bool):
            return item
    return arr.flat[0] if arr.size else _NO_SAMPLE


def _as_real_array(value: Any, field: str, expected: str) -> np.ndarray:
    """``value`` as a float ndarray, after :func:`_check_real_dtype` on its own dtype."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as err:  # ragged nested lists
        raise ProblemError(
            f"{field}: expected {expected}, got a {type(value).__name__} whose rows have "
            "different lengths (not a rectangular array)",
            field=field,
        ) from err
    if raw.ndim == 0 and raw.dtype.kind not in _REAL_KINDS:  # "abc", True, None, 1j
        raise ProblemError(f"{field}: expected {expected}, got {type(value).__name__} "
                           f"{value!r:.40}", field=field, dtype=str(raw.dtype))
    _check_real_dtype(raw.dtype, field,
                      _first_non_number(raw) if raw.dtype.kind == "O" else _NO_SAMPLE)
    return np.array(raw, dtype=float)


def _frozen_canonical(value: Any, fmt: str) -> bool:
    """Whether the sparse ``value`` is a canonical (sorted, duplicate-free) float64 matrix of
    format ``fmt`` whose values its owner made read-only (``data.flags.writeable`` false)."""
    return (value.format == fmt and value.dtype == np.float64 and not value.data.flags.writeable
            and bool(value.has_canonical_format))


def _adopt(value: Any, cls: Any) -> Any:
    """A new ``cls`` (csc/csr_matrix) object on ``value``'s own arrays, all three made read-only."""
    for arr in (value.data, value.indices, value.indptr):
        arr.setflags(write=False)
    mat = cls((value.data, value.indices, value.indptr), shape=value.shape, copy=False)
    mat.has_sorted_indices = True
    mat.has_canonical_format = True
    return mat


def _as_csc(value: Any, field: str) -> sp.csc_matrix:
    csc, rows = _as_csc_rows(value, field)
    return csc if csc is not None else _frozen_csc(rows)


def _finite_nonzero(data: np.ndarray) -> bool:
    """Whether every entry of ``data`` is finite and nonzero, by three reductions (no temporary
    of the size of ``data``: ``min``/``max`` propagate NaN and show an infinity)."""
    if not data.size:
        return True
    return bool(np.isfinite(data.min()) and np.isfinite(data.max())
                and np.count_nonzero(data) == data.size)


def _frozen_csc(rows: sp.csr_matrix) -> sp.csc_matrix:
    """The CSC form of a frozen canonical CSR: new arrays, the QP's own (left writable, as
    native solvers such as PIQP take only writable buffers), canonical by construction."""
    mat = sp.csc_matrix(rows.tocsc(), copy=False)
    mat.has_sorted_indices = True
    mat.has_canonical_format = True
    return mat


def _as_csc_rows(value: Any, field: str) -> tuple[sp.csc_matrix | None, sp.csr_matrix | None]:
    """The validated CSC form of a matrix field, or (``None``, the matrix as CSR) for a frozen CSR.

    Adoption without a copy: a canonical float64 CSC or CSR whose ``data`` is already read-only
    (a frozen matrix, as :class:`onnverify.scene.Scene` keeps its ``C``), finite and without
    explicit zeros, is used as given; its ``indices`` and ``indptr`` are then made read-only
    too, so the QP cannot change behind its certificate (copy such a matrix before editing it in
    place). A frozen CSR is not converted at all: the QP builds its CSC form on first use (a
    backend that needs it), while the structured solvers and the residual check work on the
    CSR (at 1e5 edges the conversion of ``C`` was a third of a CPL solve). Every other sparse
    input is copied (a CSC) or converted (any other format, which makes new arrays), so the QP
    never shares memory that its caller can still write.
    """
    if sp.issparse(value):
        _check_real_dtype(np.dtype(value.dtype), field)
        if _frozen_canonical(value, "csc") and _finite_nonzero(value.data):
            return _adopt(value, sp.csc_matrix), None
        if _frozen_canonical(value, "csr") and _finite_nonzero(value.data):
            return None, _adopt(value, sp.csr_matrix)
        if (value.format == "csc" and value.dtype == np.float64 and value.has_canonical_format
                and _finite_nonzero(value.data)):  # writable, already clean: one plain copy
            mat = sp.csc_matrix((value.data.copy(), value.indices.copy(), value.indptr.copy()),
                                shape=value.shape)
            mat.has_canonical_format = True
            return mat, None
        if value.format == "csc" or value.dtype != np.float64:
            mat = sp.csc_matrix(value, dtype=float, copy=True)
        else:
            mat = value.tocsc()  # new arrays (a CSR's transpose-conversion); no second copy
            mat = sp.csc_matrix(mat, dtype=float, copy=bool(np.may_share_memory(mat.data, value.data)))
    else:
        arr = _as_real_array(value, field, "a 2-D numeric array or scipy.sparse matrix")
        if arr.ndim == 1 and field != "P":
            # A single constraint row given as a vector.
            arr = arr.reshape(1, -1)
        if arr.ndim != 2:
            raise ShapeError(
                f"{field}: expected a 2-D matrix, got an array of shape {arr.shape}", field=field
            )
        mat = sp.csc_matrix(arr)
    mat.sum_duplicates()
    if not np.all(np.isfinite(mat.data)):
        bad = int(np.count_nonzero(~np.isfinite(mat.data)))
        raise NonFiniteError(
            f"{field}: expected finite entries, found {bad} NaN or infinite entries", field=field
        )
    mat.eliminate_zeros()
    return mat, None


def _as_vector(value: Any, field: str, length: int) -> np.ndarray:
    if sp.issparse(value):
        value = value.toarray()
    arr = _as_real_array(value, field, "a numeric vector")
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim == 0 and length == 1:
        arr = arr.reshape(1)
    if arr.shape != (length,):
        raise ShapeError(
            f"{field}: expected a vector of length {length}, got shape {arr.shape}", field=field
        )
    if np.any(np.isnan(arr)):
        raise NonFiniteError(
            f"{field}: expected no NaN, found NaN at indices {np.flatnonzero(np.isnan(arr))[:10].tolist()}",
            field=field,
        )
    arr.setflags(write=False)
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _is_diagonal(P: sp.csc_matrix) -> bool:
    """Whether the canonical CSC ``P`` stores only diagonal entries (at most one per column)."""
    n = P.shape[1]
    if P.nnz > n:
        return False
    if P.nnz == n:  # the usual case (W): one entry per column, on the diagonal
        return bool(P.indptr[-1] == n and np.array_equal(P.indptr, np.arange(n + 1))
                    and np.array_equal(P.indices, np.arange(n)))
    cols = np.repeat(np.arange(n, dtype=P.indices.dtype), np.diff(P.indptr))
    return bool(np.array_equal(P.indices, cols))


def _symmetric(P: sp.csc_matrix) -> sp.csc_matrix:
    """``P`` checked symmetric (to ``1e-10 max|P_ij|``) and returned as ``(P + P')/2``.

    A diagonal ``P`` (the CPL's ``W``) and an exactly symmetric one are returned as they are: one
    transpose decides (three sparse sums and an ``abs`` were most of ``QP()`` at ``n = 200``).
    """
    if _is_diagonal(P):
        return P
    if P.shape[0] <= 300:  # small: the dense comparison is cheaper than a sparse transpose
        D = P.toarray()
        if np.array_equal(D, D.T):
            return P
    T = P.T.tocsc()  # canonical: CSR -> CSC conversion sorts
    if (np.array_equal(P.indptr, T.indptr) and np.array_equal(P.indices, T.indices)
            and np.array_equal(P.data, T.data)):
        return P
    asym = abs(P - T)
    scale = max(1.0, float(np.abs(P.data).max(initial=0.0)))
    if asym.nnz and asym.max() > 1e-10 * scale:
        raise NotSymmetricError(
            f"P: expected a symmetric matrix (full, not one triangle), found "
            f"max |P - P'| = {asym.max():.3g}; pass (P + P.T) / 2 or P + P.T - diag(P) "
            "for a triangle",
            field="P",
        )
    return ((P + T) * 0.5).tocsc()


def _gram_psd(P: sp.csc_matrix, factors: Any) -> Convexity | None:
    """:func:`solvers._internal.convexity.gram_convexity` for ``psd_factors = (Q, K)``."""
    if not isinstance(factors, (tuple, list)) or len(factors) != 2:
        raise ShapeError(f"psd_factors: expected a pair (Q, K) with P = Q + K K', got "
                         f"{type(factors).__name__}", field="psd_factors")
    n = P.shape[0]
    parts = []
    for name, given in zip("QK", factors):
        try:
            M = (sp.csc_matrix(given, dtype=float) if sp.issparse(given)
                 else sp.csc_matrix(np.asarray(given, dtype=float)))
        except (TypeError, ValueError) as err:
            raise ProblemError(f"psd_factors: {name}: expected a matrix of real numbers, got "
                               f"{type(given).__name__}", field="psd_factors") from err
        if not np.all(np.isfinite(M.data)):
            raise NonFiniteError(f"psd_factors: {name}: expected finite entries", field="psd_factors")
        parts.append(M)
    Q, K = parts
    if Q.shape != (n, n):
        raise ShapeError(f"psd_factors: Q is {Q.shape[0]} x {Q.shape[1]}, expected {n} x {n} (the size of P)",
                         field="psd_factors")
    if K.shape[0] != n:
        raise ShapeError(f"psd_factors: K has {K.shape[0]} rows, expected {n} (the size of P)",
                         field="psd_factors")
    return gram_convexity(P, Q, K)


def _check_psd(P: sp.csc_matrix) -> Convexity:
    """Certified decision that ``P`` is PSD (``solvers._internal.convexity``), for any ``n``."""
    try:
        return check_convexity(P)
    except NotPSD as witness:
        d = witness.direction
        top = np.argsort(-np.abs(d))[:3]
        support = ", ".join(f"d[{int(i)}] = {d[i]:.3g}" for i in top)
        raise NotConvexError(
            f"P: expected positive semidefinite, found {witness.how}; along the unit direction "
            f"d ({support}, ...) d'Pd <= {witness.rayleigh_upper:.6g}, so the smallest "
            f"eigenvalue of P is at most {witness.rayleigh_upper:.6g}: the cost is not convex "
            "along d (the exception's .direction holds d)",
            field="P", direction=d, rayleigh_quotient=witness.rayleigh_upper,
        ) from None


@dataclass(frozen=True, eq=False, init=False)
class QP:
    """``min 1/2 x'Px + q'x  s.t.  Ax = b, Gx <= h, lb <= x <= ub``, validated on construction.

    Args:
        P: ``(n, n)`` symmetric positive semidefinite matrix, dense or any scipy.sparse format.
        q: length-``n`` linear cost.
        A, b: equality constraints ``A x = b`` (``A`` of shape ``(m, n)``); both or neither.
        G, h: inequality constraints ``G x <= h`` (``G`` of shape ``(p, n)``); both or
            neither. ``h`` may hold ``+inf`` (that row is inactive), never ``-inf``.
        lb, ub: bounds; ``-inf``/``+inf`` (or ``None``) where a variable is unbounded.
        psd_factors: ``(Q, K)`` when the caller built ``P = Q + K K'`` (``Q`` PSD, e.g. a
            diagonal): ``P`` is then certified PSD from ``lambda_min(Q)`` and the recomputed
            ``||P - Q - K K'||`` without a factorization of ``P`` (``convexity.method ==
            "gram"``); a decomposition that does not certify decides nothing, and ``P`` is
            checked as without it.

    Every array must hold real numbers: integer or floating dtypes, dense or scipy.sparse.

    Raises:
        solvers.errors.ProblemError: naming the field: complex values (even with a zero
            imaginary part), booleans, strings or objects; or a subclass: ``ShapeError``,
            ``NonFiniteError``, ``NotSymmetricError``, ``NotConvexError``, ``BoundsError``,
            ``MissingDataError``.
    """

    P: sp.csc_matrix
    q: np.ndarray
    b: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def __init__(
        self,
        P: Any,
        q: Any,
        A: Any = None,
        b: Any = None,
        G: Any = None,
        h: Any = None,
        lb: Any = None,
        ub: Any = None,
        *,
        psd_factors: tuple[Any, Any] | None = None,
    ) -> None:
        if P is None:
            raise MissingDataError("P: expected an (n, n) matrix, got None", field="P")
        Pm = _as_csc(P, "P")
        if Pm.shape[0] != Pm.shape[1]:
            raise ShapeError(f"P: expected a square matrix, got shape {Pm.shape}", field="P")
        n = Pm.shape[0]
        if n == 0:
            raise ShapeError("P: expected at least one variable, got shape (0, 0)", field="P")
        Pm = _symmetric(Pm)
        convexity = _gram_psd(Pm, psd_factors) if psd_factors is not None else None
        if convexity is None:
            convexity = _check_psd(Pm)
        qv = _as_vector(q, "q", n)
        if not np.all(np.isfinite(qv)):
            raise NonFiniteError("q: expected finite entries, found inf", field="q")
        rows: dict[str, sp.csr_matrix] = {}
        Am, bv = self._pair(A, b, "A", "b", n, rows)
        if not np.all(np.isfinite(bv)):
            raise NonFiniteError("b: expected finite entries, found inf", field="b")
        Gm, hv = self._pair(G, h, "G", "h", n, rows)
        if np.any(hv == -np.inf):
            i = int(np.flatnonzero(hv == -np.inf)[0])
            raise NonFiniteError(
                f"h: expected finite entries or +inf, found h[{i}] = -inf (G x <= -inf is "
                "infeasible)",
                field="h",
            )
        lbv = _readonly(np.full(n, -np.inf)) if lb is None else _as_vector(lb, "lb", n)
        ubv = _readonly(np.full(n, np.inf)) if ub is None else _as_vector(ub, "ub", n)
        if lb is not None or ub is not None:  # without both, -inf <= x <= +inf holds
            if np.any(lbv == np.inf):
                i = int(np.flatnonzero(lbv == np.inf)[0])
                raise BoundsError(f"lb: expected finite or -inf, found lb[{i}] = +inf", field="lb")
            if np.any(ubv == -np.inf):
                i = int(np.flatnonzero(ubv == -np.inf)[0])
                raise BoundsError(f"ub: expected finite or +inf, found ub[{i}] = -inf", field="ub")
            if np.any(lbv > ubv):
                i = int(np.flatnonzero(lbv > ubv)[0])
                raise BoundsError(
                    f"lb, ub: expected lb <= ub, found lb[{i}] = {lbv[i]:.6g} > ub[{i}] = {ubv[i]:.6g}",
                    field="lb",
                )
        for name, value in (("P", Pm), ("q", qv), ("_A", Am), ("b", bv), ("_G", Gm), ("h", hv),
                            ("lb", lbv), ("ub", ubv), ("_A_rows", rows.get("A_rows")),
                            ("_G_rows", rows.get("G_rows"))):
            object.__setattr__(self, name, value)
        if rows:  # a frozen CSR given for A or G: kept for the residual check's products
            from solvers._internal.cache import derived

            for key, csr in rows.items():
                derived(self, key, lambda csr=csr: csr)
        # not a field: the matrices' certificate, carried over by with_vectors (vars copy)
        object.__setattr__(self, "_convexity", convexity)

    @staticmethod
    def _pair(M: Any, v: Any, mname: str, vname: str, n: int,
              rows: dict[str, sp.csr_matrix] | None = None) -> tuple[sp.csc_matrix | None, np.ndarray]:
        """``(M, v)`` validated; a frozen CSR ``M`` goes to ``rows[mname + "_rows"]`` unconverted
        (then ``None`` stands for its CSC form, built on first use)."""
        if M is None and v is None:
            return sp.csc_matrix((0, n)), _readonly(np.zeros(0))
        if M is None or v is None:
            given, missing = (mname, vname) if v is None else (vname, mname)
            raise MissingDataError(
                f"{missing}: expected it since {given} is given ({mname} and {vname} come in pairs)",
                field=missing,
            )
        Mm, csr = _as_csc_rows(M, mname)
        if csr is not None:
            if rows is None:
                Mm, csr = _frozen_csc(csr), None
            else:
                rows[f"{mname}_rows"] = csr
        shape = (Mm if Mm is not None else csr).shape
        if shape[1] != n:
            raise ShapeError(
                f"{mname}: expected {n} columns (the size of P), got shape {shape}",
                field=mname,
            )
        return Mm, _as_vector(v, vname, shape[0])

    # ------------------------------------------------------------------ views
    @property
    def A(self) -> sp.csc_matrix:
        """``A`` in CSC form, ``(n_eq, n)`` (``(0, n)`` without equalities), read-only arrays.

        Given as a frozen canonical CSR (a scene's ``C``), its CSC form is built on first use
        only (by a backend that needs it); :meth:`_rows` serves the residual check's products.
        """
        return self._csc("A")

    @property
    def G(self) -> sp.csc_matrix:
        """``G`` in CSC form, ``(n_ineq, n)`` (``(0, n)`` without inequalities); as :attr:`A`."""
        return self._csc("G")

    def _rows(self, name: str) -> sp.csc_matrix | sp.csr_matrix:
        """``A`` or ``G`` (``name``) as held: the frozen CSR it was given as, else the CSC form;
        either serves ``M @ x`` and ``M.T @ y`` in one pass over its entries, without a copy."""
        rows = self.__dict__["_" + name + "_rows"]
        return rows if rows is not None else self._csc(name)

    def _csc(self, name: str) -> sp.csc_matrix:
        mat = self.__dict__["_" + name]
        if mat is None:  # a frozen CSR was given: its CSC form, once (a benign race at worst)
            mat = _frozen_csc(self.__dict__["_" + name + "_rows"])
            object.__setattr__(self, "_" + name, mat)
        return mat

    @property
    def convexity(self) -> Convexity:
        """How ``P`` was found positive semidefinite (method, certified lower bound on its
        smallest eigenvalue, tolerance); see :mod:`solvers._internal.convexity`."""
        return self._convexity  # type: ignore[attr-defined]

    @property
    def is_strictly_convex(self) -> bool:
        """Whether ``P`` is certified positive definite (computed on first use, then cached).

        ``False`` means not certified: ``P`` is singular, or definite only at the level of
        rounding errors. A strictly convex QP is never unbounded below.
        """
        from solvers._internal.cache import derived
        from solvers._internal.convexity import positive_definiteness

        return derived(self, "positive_definite",
                       lambda: positive_definiteness(self.P, self.convexity)[0])

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.P.shape[0]

    @property
    def n_eq(self) -> int:
        """Number of equality rows of ``A``."""
        return self.b.shape[0]

    @property
    def n_ineq(self) -> int:
        """Number of inequality rows of ``G``."""
        return self.h.shape[0]

    @property
    def has_equalities(self) -> bool:
        """Whether ``A x = b`` has at least one row."""
        return self.n_eq > 0

    @property
    def has_inequalities(self) -> bool:
        """Whether ``G x <= h`` has at least one row."""
        return self.n_ineq > 0

    @property
    def has_bounds(self) -> bool:
        """Whether some bound ``lb_i`` or ``ub_i`` is finite."""
        return bool(np.isfinite(self.lb).any() or np.isfinite(self.ub).any())

    @property
    def is_equality_only(self) -> bool:
        """Whether the problem has no inequalities and no finite bounds."""
        return not (self.has_inequalities or self.has_bounds)

    def objective(self, x: np.ndarray) -> float:
        """The cost ``1/2 x'Px + q'x`` at ``x``.

        Raises:
            solvers.errors.ProblemError: ``x`` is not a real vector of length ``n`` (field
                ``"x"``), e.g. complex.
        """
        from solvers._internal.linalg import dot

        x = _as_vector(x, "x", self.n)
        return 0.5 * dot(x, self.P @ x) + dot(self.q, x)

    def with_vectors(
        self, *, q: Any = None, b: Any = None, h: Any = None, lb: Any = None, ub: Any = None
    ) -> QP:
        """A copy with some right-hand sides replaced; the matrices are shared, not re-checked.

        The vectors are validated exactly as in the constructor.
        """
        new = object.__new__(QP)
        for name, value in vars(self).items():
            object.__setattr__(new, name, value)
        n = self.n
        if q is not None:
            qv = _as_vector(q, "q", n)
            if not np.all(np.isfinite(qv)):
                raise NonFiniteError("q: expected finite entries, found inf", field="q")
            object.__setattr__(new, "q", qv)
        if b is not None:
            bv = _as_vector(b, "b", self.n_eq)
            if not np.all(np.isfinite(bv)):
                raise NonFiniteError("b: expected finite entries, found inf", field="b")
            object.__setattr__(new, "b", bv)
        if h is not None:
            hv = _as_vector(h, "h", self.n_ineq)
            if np.any(hv == -np.inf):
                raise NonFiniteError("h: expected finite entries or +inf, found -inf", field="h")
            object.__setattr__(new, "h", hv)
        if lb is not None:
            object.__setattr__(new, "lb", _as_vector(lb, "lb", n))
        if ub is not None:
            object.__setattr__(new, "ub", _as_vector(ub, "ub", n))
        if np.any(new.lb == np.inf) or np.any(new.ub == -np.inf) or np.any(new.lb > new.ub):
            raise BoundsError("lb, ub: expected -inf <= lb <= ub <= +inf", field="lb")
        return new

    def __repr__(self) -> str:
        return (
            f"QP(n={self.n}, n_eq={self.n_eq}, n_ineq={self.n_ineq}, "
            f"bounds={self.has_bounds}, nnz(P)={self.P.nnz})"
        )
