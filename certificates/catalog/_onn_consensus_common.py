"""Theorem 1's shared analysis (thm:fejer_monotonicity): its input, every quantity of the
projection-consensus operator computed once on it, the canonical scene and the hypothesis
strategy, and the pieces the T1 claims (:mod:`certificates.catalog.onn_consensus`) share.

On a scene, the task energy is ``L(x) = 1/2 ||x - x_hat||_W^2`` (``W = diag(edge_weights)``),
the consensus energy (eq:consensus_energy) ``E(x) = L(x) + 1/2 <x, L1 x>`` has Hessian
``H = W + L1``, and the operator of eq:projection_consensus_op is the affine map

    T(x) = P_C(x - eta (H x - W x_hat)),   P_C(y) = y - C^+ (C y - tau).

Its linear part is ``M = Pi (I - eta H)`` with ``Pi = Z Z'`` the orthogonal projector onto
``ker C`` (``Z`` an orthonormal basis). Every constant is computed on the input, not bounded:
``L = lambda_max(W)`` (the Lipschitz constant of grad L), ``||L1||_2`` (scene.norm_L1),
``mu = lambda_min(H)`` (the strong-convexity modulus of E), the tight averagedness constant of
``T``, and its exact contraction factor on the feasible set,
``rho_true = ||Z'(I - eta H) Z||_2 = max_i |1 - eta lambda_i(Z'HZ)|``.
A user may supply ``L`` and ``mu`` (then they are checked to be valid constants).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from certificates.registry import Claim, Evidence
from certificates.core import Assumption, FreeConstant, LiteralAssumption, Quantity, Rigor, SolveRecord, decide
from certificates.errors import ClaimInputError
from certificates.catalog import _onn_common as common
from certificates.catalog._onn_common import ProgramInput

__all__ = ["ConsensusInput", "ProgramInput", "T1_LITERAL", "canonical_scene", "consensus_analysis", "consensus_inputs"]

_ETA_FRACTIONS = (0.05, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999)  # of 2/(L + ||L1||), T1.step_range

#: Scenes with more edges than this are analysed by the sparse path (:class:`_Analysis` with
#: ``sparse=True``): certified Lanczos/Cholesky enclosures (:mod:`certificates._internal.spectral_bounds`)
#: of the extreme eigenvalues instead of dense ``eigvalsh`` of ``m x m`` matrices. At or below it
#: the dense path (and so every audit number) is unchanged. Tests monkeypatch it to force the
#: sparse path on medium scenes.
SPARSE_ABOVE = common.DENSE_MAX
#: Lanczos relative tolerance of the sparse path (also the first relative gap its certification tries).
SPARSE_RTOL = 1e-10
#: What the sparse path's certificates say they used.
SPARSE_METHOD = "sparse Lanczos + certified Cholesky bounds"
_U = 2.0**-53


@dataclass(frozen=True, eq=False)
class ConsensusInput:
    """Theorem 1's input: a scene or a user's own ``program`` (:class:`ProgramInput`: task
    ``L(x) = 1/2 x'Px + c'x``, constraints ``Cx = tau``, consensus matrix ``L1``), the step ``eta``,
    and optionally the constants ``L`` (a Lipschitz constant of grad L) and ``mu`` (a strong-convexity
    modulus of L and of E). The statement is for every admissible ``(eta, L, mu)``: an input that
    states them is a complete witness; one that does not is judged over their whole admissible range
    (see each claim's ``constants``)."""

    scene: Any = None
    eta: float | None = None
    L: float | None = None
    mu: float | None = None
    program: ProgramInput | None = None

    def __post_init__(self) -> None:
        common.check_scene_or_program(self.scene, self.program)
        for name in ("eta", "L", "mu"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                    raise ClaimInputError(f"{name}={value!r}: expected a number or None", field=name)
                if not math.isfinite(float(value)):
                    raise ClaimInputError(f"{name}={value!r}: expected a finite number", field=name)
                object.__setattr__(self, name, float(value))


#: thm:fejer_monotonicity and def:energy_operator, as stated.
T1_LITERAL = (
    LiteralAssumption("constraint_set_nonempty", "C = {x : Cx = tau} is not empty (C != emptyset)",
                      "thm:fejer_monotonicity"),
    LiteralAssumption("energy_strongly_convex", "E = L + 1/2 <x, L1 x> is mu-strongly convex", "thm:fejer_monotonicity"),
    LiteralAssumption("task_smooth_strongly_convex", "the task energy L is L-Lipschitz differentiable and "
                      "mu-strongly convex", "def:energy_operator"),
    LiteralAssumption("eta_in_range", "eta in (0, 2/(L + ||L1||))", "def:energy_operator"),
)


class _Analysis:
    """Every quantity of Theorem 1 on one input, computed once: dense for a user's program and
    for scenes of at most :data:`SPARSE_ABOVE` edges; sparse above (``sparse=True``, see
    :meth:`_init_sparse`)."""

    sparse = False
    #: Why the reduced-Hessian quantities are unavailable on the sparse path (``None``: available).
    sparse_reason: str | None = None

    def __init__(self, inp: ConsensusInput) -> None:
        self.inp = inp
        if inp.scene is not None and inp.scene.n_edges > SPARSE_ABOVE:
            self._init_sparse(inp)
            return
        if inp.scene is not None:
            scene = inp.scene
            m = scene.n_edges
            common.check_size(m, "scene.edges")
            self.w = np.asarray(scene.edge_weights, dtype=float)
            self.P = np.diag(self.w)
            self.x_hat = np.asarray(scene.x_hat, dtype=float)
            self.c = -self.w * self.x_hat
            self.L1 = common.dense(scene.L1)
            self.C = common.dense(scene.C).reshape(-1, m)
            self.tau = np.asarray(scene.tau, dtype=float)
            self.norm_L1 = float(scene.norm_L1.value)
            eigP = np.array([self.w.min(), self.w.max()]) if m else np.zeros(2)
        else:
            prog = inp.program
            m = prog.n
            common.check_size(m, "program.P")
            self.w = None
            self.P, self.c, self.L1, self.C, self.tau = prog.P, prog.c, prog.L1, prog.C, prog.tau
            # The iteration starts where the task alone is minimized (x_hat for a scene).
            self.x_hat = np.linalg.lstsq(self.P, -self.c, rcond=None)[0]
            self.norm_L1 = float(np.linalg.eigvalsh(self.L1)[-1]) if m else 0.0
            ev = np.linalg.eigvalsh(self.P)
            eigP = np.array([ev[0], ev[-1]])
        self.m = m
        self.W = self.P  # the task Hessian (diag(w) on a scene)
        self.norm_L1_check = float(np.linalg.eigvalsh(self.L1)[-1]) if m else 0.0
        self.H = self.P + self.L1
        self.L_true = float(eigP[1])
        self.mu_task = float(eigP[0])
        eigH = np.linalg.eigvalsh(self.H)
        self.mu_true = float(eigH[0])
        self.lambda_max_H = float(eigH[-1])
        self.L = self.L_true if inp.L is None else inp.L
        # mu must be a modulus of the task L (def:energy_operator) and of E (thm:fejer_monotonicity):
        # the largest is lambda_min(P) <= lambda_min(P + L1).
        self.mu = self.mu_task if inp.mu is None else inp.mu
        self.L_total = self.L + self.norm_L1
        self.eta = 1.0 / self.L_total if inp.eta is None else inp.eta
        self.Z, self.C_rank = common.orthonormal_null_basis(self.C, m)
        self.Pi = self.Z @ self.Z.T
        Hr = self.Z.T @ self.H @ self.Z
        self.reduced_eigs = np.linalg.eigvalsh(Hr) if Hr.size else np.zeros(0)
        self.C_pinv = np.linalg.pinv(self.C) if self.C.shape[0] else np.zeros((m, 0))
        self.x_feasible = self.C_pinv @ self.tau if self.C.shape[0] else np.zeros(m)
        self.feasibility_gap = float(np.linalg.norm(self.C @ self.x_feasible - self.tau)) if self.C.shape[0] else 0.0


    # ------------------------------------------------------------------ the sparse path
    def _init_sparse(self, inp: ConsensusInput) -> None:
        """The quantities of a large scene without one dense ``m x m`` matrix.

        ``L = max(w)``, ``mu = min(w)`` exactly. ``||L1||_2 = lambda_max(B1'B1)`` (the node
        Laplacian has the nonzero spectrum of ``L1``), ``lambda_min/max(H)`` with
        ``H = W + B1 B1'`` and the extreme eigenvalues of the reduced Hessian ``Z'HZ`` are
        certified enclosures (:func:`certificates._internal.spectral_bounds.eigenvalue_bounds`).
        The reduced Hessian needs no orthonormal ``Z``: ``ker C`` is the cut space
        ``range(Y)``, ``Y = B1`` without one root column per component (verified on the input:
        ``C Y = 0`` in exact integer arithmetic, ``C`` has full row rank through a signed
        permutation of chord columns, and ``m - q = n - c``), and ``Y = Z K`` with ``K``
        invertible, so ``Z'HZ - sigma I = K^-T (Y'HY - sigma Y'Y) K^-1``: the eigenvalues of
        ``Z'HZ`` are those of the pencil ``(Y'WY + N'N, Y'Y)``, ``N = B1'Y`` (Sylvester's law of
        inertia), sparse ``(n - c) x (n - c)`` matrices. ``P_C`` is applied through one sparse
        factorization of the grounded Laplacian ``Y'Y``.
        """
        import scipy.sparse as sp

        from certificates._internal import spectral_bounds as sb

        scene = inp.scene
        self.sparse = True
        m = scene.n_edges
        self.m = m
        self.w = np.asarray(scene.edge_weights, dtype=float)
        self.P = sp.diags_array(self.w, format="csr")
        self.W = self.P
        self.x_hat = np.asarray(scene.x_hat, dtype=float)
        self.c = -self.w * self.x_hat
        B1 = sp.csr_array(scene.B1, dtype=float)
        self.B1 = B1
        self.L1 = sp.csr_array(scene.L1, dtype=float)
        self.C = sp.csr_array(scene.C, dtype=float)
        self.tau = np.asarray(scene.tau, dtype=float)
        self.norm_L1 = float(scene.norm_L1.value)
        self.L_true = float(self.w.max())
        self.mu_task = float(self.w.min())
        rtol = SPARSE_RTOL
        self.bound_norm_L1 = sb.eigenvalue_bounds(sp.csr_array(B1.T @ B1), which="max", rtol=rtol)
        self.norm_L1_check = self.bound_norm_L1.ritz
        H = sb.SparseOperator(((self.P,), (B1, sp.csr_array(B1.T))))
        self.H = H.formed
        self._H_error = H.formation_error
        self.bound_H_min = sb.eigenvalue_bounds(H, which="min", rtol=rtol)
        self.bound_H_max = sb.eigenvalue_bounds(H, which="max", rtol=rtol)
        self.mu_true = self.bound_H_min.ritz
        self.lambda_max_H = self.bound_H_max.ritz
        self.L = self.L_true if inp.L is None else inp.L
        self.mu = self.mu_task if inp.mu is None else inp.mu
        self.L_total = self.L + self.norm_L1
        self.eta = 1.0 / self.L_total if inp.eta is None else inp.eta
        self.C_rank = {}
        self.Y, self.sparse_reason, x_part = _cut_space_basis(scene, self.C, B1)
        self.bound_Hr_min = self.bound_Hr_max = None
        if self.Y is None:
            self.reduced_eigs = np.full(2, np.nan)
            self.x_feasible = np.zeros(m)
            self.feasibility_gap = math.inf
            return
        import qdldl

        Y = self.Y
        M = sp.csc_array(Y.T @ Y)  # the grounded node Laplacian: integer entries, exact
        self._M_solve = qdldl.Solver(M).solve if M.shape[0] else (lambda b: b)
        if Y.shape[1]:
            N = sp.csr_array(B1.T @ Y)  # exact (integer sums)
            G = sb.SparseOperator(((sp.csr_array(Y.T), self.P, Y), (sp.csr_array(N.T), N)))
            self.bound_Hr_min = sb.eigenvalue_bounds(G, B=M, which="min", rtol=rtol)
            self.bound_Hr_max = sb.eigenvalue_bounds(G, B=M, which="max", rtol=rtol)
            self.reduced_eigs = np.array([self.bound_Hr_min.ritz, self.bound_Hr_max.ritz])
        else:
            self.reduced_eigs = np.zeros(0)
        self.x_feasible = x_part - self._project_ker(x_part)
        self.feasibility_gap = float(np.linalg.norm(self.C @ self.x_feasible - self.tau))

    def _project_ker(self, y: np.ndarray) -> np.ndarray:
        """``Pi y = Y (Y'Y)^-1 Y' y``, the orthogonal projection onto ``ker C`` (sparse path)."""
        if self.Y.shape[1] == 0:
            return np.zeros_like(y)
        return self.Y @ self._M_solve(np.asarray(self.Y.T @ y, dtype=float))

    @property
    def ker_dim(self) -> int:
        """``dim ker C`` (columns of ``Z``, or of the cut-space basis ``Y`` on the sparse path)."""
        if self.sparse:
            return 0 if self.Y is None else int(self.Y.shape[1])
        return int(self.Z.shape[1])

    def spectral_bounds(self) -> list[Any]:
        """The certified enclosures of the sparse path, by name (empty on the dense path)."""
        if not self.sparse:
            return []
        out = [("norm_L1", self.bound_norm_L1), ("lambda_min_energy", self.bound_H_min),
               ("lambda_max_energy", self.bound_H_max)]
        if self.bound_Hr_min is not None:
            out += [("reduced_hessian_min_eig", self.bound_Hr_min), ("reduced_hessian_max_eig", self.bound_Hr_max)]
        return out

    def spectral_record(self) -> SolveRecord:
        """The sparse path's eigenvalue enclosures as one solve record: ``accurate`` only when every
        enclosure is certified (so an uncertified one makes a verdict resting on it INCONCLUSIVE)."""
        bounds = self.spectral_bounds()
        ok = all(b.certified for _, b in bounds) and self.sparse_reason is None
        residuals = {f"{name}_width": (b.hi - b.lo) for name, b in bounds}
        backend = next((b.pd_test.backend for _, b in bounds if b.pd_test is not None), "none")
        return common.own_record(
            "certified eigenvalue enclosures (||L1||, lambda(W + L1), lambda(Z'HZ))",
            f"{SPARSE_METHOD} (scipy eigsh, {backend})", accurate=ok, residuals=residuals,
            iterations=sum(b.iterations for _, b in bounds), status="OPTIMAL" if ok else "NOT_CERTIFIED")

    def interval(self, name: str) -> tuple[float, float]:
        """The certified enclosure ``(lo, hi)`` of a sparse-path eigenvalue (``(-inf, inf)`` when not certified)."""
        for key, b in self.spectral_bounds():
            if key == name:
                return (b.lo, b.hi) if b.certified else (-math.inf, math.inf)
        return (-math.inf, math.inf)

    def norm_L1_interval(self) -> tuple[float, float]:
        """A certified enclosure of ``||L1||_2`` (dense path: the computed value twice)."""
        if not self.sparse:
            return self.norm_L1, self.norm_L1
        lo, hi = self.interval("norm_L1")
        return max(lo, 0.0), hi

    def L_total_interval(self) -> tuple[float, float]:
        """A certified enclosure of ``L + ||L1||`` (the true norm, not its float estimate)."""
        lo, hi = self.norm_L1_interval()
        return _down(self.L + lo), _upw(self.L + hi)

    def rho_true_interval(self, eta: float | None = None) -> tuple[float, float]:
        """A certified enclosure of ``rho_true(eta) = max(|1 - eta lambda_min(Z'HZ)|, |1 - eta lambda_max(Z'HZ)|)``
        (by convexity of ``|1 - eta lambda|`` the max over all eigenvalues is at the extremes)."""
        eta = self.eta if eta is None else eta
        if not self.sparse:
            r = self.rho_true(eta)
            return r, r
        if self.ker_dim == 0:
            return 0.0, 0.0
        a = _abs_one_minus(eta, *self.interval("reduced_hessian_min_eig"))
        b = _abs_one_minus(eta, *self.interval("reduced_hessian_max_eig"))
        return max(a[0], b[0]), max(a[1], b[1])

    def rho_claimed_sq_interval(self, eta: float | None = None) -> tuple[float, float]:
        """A certified enclosure of ``1 - 2 alpha mu/(L + ||L1||) = 1 - 2 mu/(L + ||L1||) + eta mu``
        (increasing in ``L + ||L1||``)."""
        eta = self.eta if eta is None else eta
        lo, hi = self.L_total_interval()

        def f(Lt: float) -> float:
            return 1.0 - 2.0 * self.mu / Lt + eta * self.mu

        if not (lo > 0 and math.isfinite(hi)):
            return -math.inf, math.inf
        slop = 8 * _U * (1.0 + abs(2.0 * self.mu / lo) + abs(eta * self.mu))
        ends = (f(lo), f(hi))  # monotone in L + ||L1|| (increasing for mu > 0)
        return min(ends) - slop, max(ends) + slop

    @cached_property
    def alpha_witness(self) -> dict[str, Any]:
        """A certified *lower* bound of alpha_tight on the sparse path, from a witness direction.

        alpha_tight = sup_v ||Rv||^2 / (2 <Rv, v>), ``R = I - Pi + eta Pi H``. Since
        ``(I - Pi) v`` is orthogonal to ``Pi H v``, with ``h = Y'v``, ``g = Y'Hv``, ``M = Y'Y``:

            ||Rv||^2 = ||v||^2 - h'M^-1 h + eta^2 g'M^-1 g,   <Rv, v> = ||v||^2 - h'M^-1 h + eta h'M^-1 g,

        so the ratio of any ``v`` needs only sparse products and two solves with ``M``; each
        ``u'M^-1 w`` is enclosed through the computed solve's residual and a certified lower
        bound of ``lambda_min(M)``, every product with its rounding bound. The witness is the
        LOBPCG minimizer of ``<2 S v, v> / ||Rv||^2`` (``S = sym(R)``); any ``v`` gives a valid
        lower bound, convergence only makes it tight. Returns ``{"lower": ..., "estimate": ...,
        "iterations": ...}`` (``lower = -inf`` when no bound could be certified)."""
        import scipy.sparse.linalg as spla

        from certificates._internal import spectral_bounds as sb

        out: dict[str, Any] = {"lower": -math.inf, "estimate": math.nan, "iterations": 0, "reason": ""}
        if self.Y is None or self.ker_dim == 0:
            out["reason"] = self.sparse_reason or "ker C = {0}"
            return out
        m, eta, Y, H = self.m, self.eta, self.Y, self.H
        YT = sp_csr(Y.T)
        solve = self._M_solve

        def Pi(v: np.ndarray) -> np.ndarray:
            return self._project_ker(v)

        def RtR(V: np.ndarray) -> np.ndarray:
            V = V.reshape(m, -1)
            cols = [v - Pi(v) + eta**2 * (H @ Pi(H @ v)) for v in V.T]
            return np.column_stack(cols)

        def S2(V: np.ndarray) -> np.ndarray:
            V = V.reshape(m, -1)
            cols = [2 * (v - Pi(v)) + eta * (Pi(H @ v) + H @ Pi(v)) for v in V.T]
            return np.column_stack(cols)

        A_op = spla.LinearOperator((m, m), matvec=S2, matmat=S2, dtype=float)
        B_op = spla.LinearOperator((m, m), matvec=RtR, matmat=RtR, dtype=float)
        rng = np.random.default_rng(20240901)
        X0 = rng.standard_normal((m, 3))
        X0[:, 0] = self.worst_direction() + 0.1 * X0[:, 0] / math.sqrt(m)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vals, vecs, hist = spla.lobpcg(A_op, X0, B=B_op, largest=False, tol=1e-9, maxiter=200,
                                           retLambdaHistory=True)
        out["iterations"] = len(hist)
        k = int(np.argmin(vals))
        mu = float(vals[k])
        out["estimate"] = 1.0 / mu if mu > 0 else math.inf
        v = np.asarray(vecs[:, k], dtype=float)
        v = v / np.linalg.norm(v)
        lam_M = sb.eigenvalue_bounds(sp_csr(YT @ Y), which="min", rtol=1e-6)
        if not (lam_M.certified and lam_M.lo > 0):
            out["reason"] = "lambda_min(Y'Y) not certified"
            return out
        lmin = lam_M.lo
        U = sb._U
        k_y = max(int(np.max(np.diff(sp_csr(YT).indptr))), 1)
        av = np.abs(v)
        h = YT @ v
        e_h = sb.gamma(k_y) * float(np.linalg.norm(abs(YT) @ av)) * (1 + 8 * U)
        Hv = H @ v
        g = YT @ Hv
        absH = abs(H)
        k_h = max(int(np.max(np.diff(sp_csr(H).indptr))), 1)
        # H = W + B1 B1' formed in floating point (SparseOperator bound) plus the products above
        nv = float(np.linalg.norm(v)) * (1 + 4 * U)
        e_Hv = (sb.gamma(k_h) * float(np.linalg.norm(absH @ av)) + self._H_error * nv) * (1 + 8 * U)
        absYT = abs(YT)
        norm_YT = math.sqrt(float(np.max(absYT.sum(axis=1))) * float(np.max(absYT.sum(axis=0)))) * (1 + 8 * U)
        e_g = (sb.gamma(k_y) * float(np.linalg.norm(absYT @ np.abs(Hv))) + norm_YT * e_Hv) * (1 + 8 * U)

        def form(u: np.ndarray, e_u: float, w: np.ndarray, e_w: float) -> tuple[float, float]:
            """Enclosure of u_exact' M^-1 w_exact with ||u - u_exact|| <= e_u, ||w - w_exact|| <= e_w."""
            xw = solve(w)
            Mx = (YT @ (Y @ xw))
            r = w - Mx
            k_m = 2 * k_y + 2
            e_r = sb.gamma(k_m) * float(np.linalg.norm(np.abs(w) + abs(YT) @ (abs(Y) @ np.abs(xw)))) * (1 + 8 * U)
            nr = float(np.linalg.norm(r)) * (1 + 4 * U) + e_r
            nu, nw = float(np.linalg.norm(u)) * (1 + 4 * U), float(np.linalg.norm(w)) * (1 + 4 * U)
            val = float(u @ xw)
            err = (sb.gamma(u.size) * float(np.abs(u) @ np.abs(xw)) + nu * nr / lmin
                   + (e_u * (nw + e_w) + e_w * nu) / lmin) * (1 + 8 * U) + 4 * U * abs(val)
            return val - err, val + err

        a_lo, a_hi = form(h, e_h, h, e_h)
        b_lo, b_hi = form(g, e_g, g, e_g)
        c_lo, c_hi = form(h, e_h, g, e_g)
        N = float(v @ v)
        N_lo, N_hi = N * (1 - sb.gamma(m + 2)), N * (1 + sb.gamma(m + 2))
        e2 = eta * eta
        num_lo = (N_lo - a_hi + e2 * b_lo) - 8 * U * (N + abs(a_hi) + e2 * abs(b_lo))
        den_hi = 2.0 * ((N_hi - a_lo + eta * c_hi) + 8 * U * (N + abs(a_lo) + eta * abs(c_hi)))
        den_lo = 2.0 * ((N_lo - a_hi + eta * c_lo) - 8 * U * (N + abs(a_hi) + eta * abs(c_lo)))
        if den_lo <= 0 or num_lo <= 0:
            out["reason"] = "the witness's <Rv, v> is not certified positive"
            return out
        out["lower"] = float(np.nextafter(num_lo / den_hi, -math.inf)) * (1 - 4 * U)
        out["lambda_min_M"] = lmin
        return out

    def rho_upper(self, eta: float | None = None) -> float:
        """An upper bound on ``rho_true(eta)`` (the value itself on the dense path)."""
        return self.rho_true_interval(eta)[1] if self.sparse else self.rho_true(eta)

    # ------------------------------------------------------------------ the paper's constants
    def alpha_claimed(self, eta: float | None = None) -> float:
        """alpha = (2 - eta (L + ||L1||)) / 2 (thm:fejer_monotonicity)."""
        eta = self.eta if eta is None else eta
        return (2.0 - eta * self.L_total) / 2.0

    def rho_claimed_sq(self, eta: float | None = None) -> float:
        """rho^2 = 1 - 2 alpha mu / (L + ||L1||) (thm:fejer_monotonicity)."""
        return 1.0 - 2.0 * self.alpha_claimed(eta) * self.mu / self.L_total

    # ------------------------------------------------------------------ the true quantities
    def rho_true(self, eta: float | None = None) -> float:
        """The exact contraction factor of T on the feasible set: max_i |1 - eta lambda_i(Z'HZ)|."""
        eta = self.eta if eta is None else eta
        if self.reduced_eigs.size == 0:
            return 0.0
        return float(np.max(np.abs(1.0 - eta * self.reduced_eigs)))

    def worst_direction(self, eta: float | None = None) -> np.ndarray:
        """A unit vector of ker C along which T contracts by exactly rho_true."""
        eta = self.eta if eta is None else eta
        if self.sparse:
            ends = [self.bound_Hr_min, self.bound_Hr_max]
            k = int(np.argmax([abs(1.0 - eta * b.ritz) for b in ends]))
            z = self.Y @ ends[k].vector
            return z / np.linalg.norm(z)
        Hr = self.Z.T @ self.H @ self.Z
        vals, vecs = np.linalg.eigh(Hr)
        k = int(np.argmax(np.abs(1.0 - eta * vals)))
        return self.Z @ vecs[:, k]

    def linear_part(self, eta: float | None = None) -> np.ndarray:
        """M = Pi (I - eta H), the linear part of T on the whole space."""
        eta = self.eta if eta is None else eta
        return self.Pi @ (np.eye(self.m) - eta * self.H)

    def apply_T(self, x: np.ndarray, eta: float | None = None) -> np.ndarray:
        """T(x) = P_C(x - eta (H x - W x_hat)) (eq:projection_consensus_op)."""
        eta = self.eta if eta is None else eta
        y = x - eta * (self.H @ x + self.c)
        if self.sparse:
            return self._project_ker(y) + self.x_feasible
        return self.Pi @ y + self.x_feasible

    @cached_property
    def alpha_tight(self) -> tuple[float, np.ndarray | None]:
        """The smallest alpha for which T is alpha-averaged, and the direction that attains it.

        T is alpha-averaged iff ||R v||^2 <= 2 alpha <R v, v> for all v, R = I - M
        (Bauschke-Combettes, Prop. 4.35), so alpha_tight = sup ||Rv||^2 / (2 <Rv, v>): a
        generalized eigenvalue on the range of the symmetric part S = (R + R')/2. A direction
        with <Rv, v> = 0 but Rv != 0 means T is not averaged at all (alpha_tight = inf).
        """
        R = np.eye(self.m) - self.linear_part()
        S = 0.5 * (R + R.T)
        lam, U = np.linalg.eigh(S)
        scale = max(1.0, float(np.abs(lam).max(initial=0.0)))
        if lam.size and lam[0] < -1e-10 * scale:
            return math.inf, U[:, 0]
        keep = lam > 1e-10 * scale
        U0 = U[:, ~keep]
        if U0.size and np.linalg.norm(R @ U0, 2) > 1e-8 * max(1.0, np.linalg.norm(R, 2)):
            return math.inf, U0[:, int(np.argmax(np.linalg.norm(R @ U0, axis=0)))]
        if not keep.any():
            return 0.0, None
        Up = U[:, keep]
        scaling = 1.0 / np.sqrt(2.0 * lam[keep])
        K = (R @ Up * scaling).T @ (R @ Up * scaling)
        kv, kvec = np.linalg.eigh(K)
        return float(kv[-1]), Up @ (scaling * kvec[:, -1])

    def sampled_alpha(self, n_pairs: int = 64) -> float:
        """max over sampled pairs (x, y) of ||(I-T)x-(I-T)y||^2 / (2 <(I-T)x-(I-T)y, x-y>)."""
        rng = np.random.default_rng(20240901)
        best = 0.0
        for _ in range(n_pairs):
            x, y = rng.standard_normal(self.m), rng.standard_normal(self.m)
            r = (x - self.apply_T(x)) - (y - self.apply_T(y))
            den = 2.0 * float(r @ (x - y))
            num = float(r @ r)
            if den > 0:
                best = max(best, num / den)
            elif num > 1e-14:
                return math.inf
        return best

    # ------------------------------------------------------------------ the layer
    @cached_property
    def program(self) -> Any:
        """The scene's consensus program (onnverify.build_consensus); on a user's program, the QP."""
        if self.inp.scene is None:
            return _DenseConsensus(self)
        from onnverify.programs.consensus import build_consensus

        return build_consensus(self.inp.scene)

    def iterate(self, x0: np.ndarray, *, eta: float | None = None, tolerance: float,
                steps: int | None = None, max_iter: int = 20000) -> Any:
        """The layer's iteration x_{k+1} = T(x_k) (onnverify.consensus_iteration) from ``x0``
        (on a user's program, the same map applied densely).

        With ``steps`` it runs exactly that many steps; otherwise it stops when
        ``||x_{k+1} - x_k|| <= t (1 + ||x||)`` with ``t = tol (1 - rho)/(20 rho)``, so that the
        a-posteriori bound ``rho/(1 - rho) ||x_{k+1} - x_k||`` on the distance to the fixed
        point is below ``tol/10 * max(1, ||x||)``; ``trace.converged`` says whether it did.
        """
        eta = self.eta if eta is None else eta
        if steps is not None:
            max_iter, t = steps, 0.0
        else:
            rho = self.rho_upper(eta)
            t = tolerance * (1.0 - rho) / (20.0 * max(rho, 1e-16)) if rho < 1 else 0.0
        if self.inp.scene is None:
            return self.program.iterate(x0, eta=eta, max_iter=max_iter, tol=t)
        from onnverify.programs.consensus import consensus_iteration

        return consensus_iteration(self.program, eta=eta, x0=x0, max_iter=max_iter, rtol=t, store_iterates=False)

    def can_iterate(self, eta: float | None = None) -> bool:
        """Whether the layer accepts ``eta`` (it refuses steps outside (0, 2/(L + ||L1||)))."""
        eta = self.eta if eta is None else eta
        return 0 < eta < self.program.eta_max and self.rho_upper(eta) < 1

    # ------------------------------------------------------------------ assumptions
    def assumptions(self, tolerance: float) -> list[Assumption]:
        """The literal assumptions of thm:fejer_monotonicity and def:energy_operator but the step's."""
        out = []
        feasible = self.feasibility_gap <= 10 * tolerance * max(1.0, float(np.linalg.norm(self.tau)))
        out.append(Assumption(
            "constraint_set_nonempty", T1_LITERAL[0].statement, feasible,
            f"||C C^+ tau - tau|| = {self.feasibility_gap:.3g}", -self.feasibility_gap, source=T1_LITERAL[0].source))
        scale = max(1.0, self.lambda_max_H)
        if self.sparse:
            lo, hi = self.interval("lambda_min_energy")
            # lambda_min(W + B1 B1') >= min(w) exactly: B1 B1' is positive semidefinite by construction
            lo = max(lo, self.mu_task)
            if self.mu > 0 and lo > 1e-12 * scale and self.mu <= lo * (1 + 1e-12):
                e_ok: bool | None = True
            elif self.mu <= 0 or hi <= 1e-12 * scale or self.mu > hi * (1 + 1e-12):
                e_ok = False
            else:
                e_ok = None
            out.append(Assumption(
                "energy_strongly_convex", T1_LITERAL[1].statement, e_ok,
                f"mu = {self.mu:.6g}, lambda_min(P + L1) in [{lo:.9g}, {hi:.9g}] ({SPARSE_METHOD})",
                lo - self.mu, source=T1_LITERAL[1].source))
        else:
            e_ok = self.mu_true > 1e-12 * scale and self.mu <= self.mu_true * (1 + 1e-12)
            out.append(Assumption(
                "energy_strongly_convex", T1_LITERAL[1].statement, e_ok and self.mu > 0,
                f"mu = {self.mu:.6g}, lambda_min(P + L1) = {self.mu_true:.6g}", self.mu_true - self.mu,
                source=T1_LITERAL[1].source))
        t_ok = (self.mu_task > 1e-12 * scale and 0 < self.mu <= self.mu_task * (1 + 1e-12)
                and self.L >= self.L_true * (1 - 1e-12))
        out.append(Assumption(
            "task_smooth_strongly_convex", T1_LITERAL[2].statement, t_ok,
            f"L = {self.L:.6g} (lambda_max(P) = {self.L_true:.6g}), mu = {self.mu:.6g} (lambda_min(P) = "
            f"{self.mu_task:.6g})", min(self.L - self.L_true, self.mu_task - self.mu), source=T1_LITERAL[2].source))
        return out

    def eta_assumption(self) -> Assumption:
        upper = 2.0 / self.L_total
        if self.sparse:
            lt_lo, lt_hi = self.L_total_interval()
            up_lo, up_hi = _down(2.0 / lt_hi), _upw(2.0 / lt_lo) if lt_lo > 0 else math.inf
            holds = (True if 0 < self.eta < up_lo else False if (self.eta <= 0 or self.eta >= up_hi) else None)
            return Assumption(
                "eta_in_range", T1_LITERAL[3].statement, holds,
                f"eta = {self.eta:.6g}, 2/(L + ||L1||) in [{up_lo:.9g}, {up_hi:.9g}] ({SPARSE_METHOD})",
                min(self.eta, up_lo - self.eta), source=T1_LITERAL[3].source)
        return Assumption(
            "eta_in_range", T1_LITERAL[3].statement,
            0 < self.eta < upper, f"eta = {self.eta:.6g}, 2/(L + ||L1||) = {upper:.6g}",
            min(self.eta, upper - self.eta), source=T1_LITERAL[3].source)

    def constants(self) -> list[Quantity]:
        return [
            Quantity("L", self.L, "1", "Lipschitz constant of grad L used (lambda_max(P) unless supplied)"),
            Quantity("norm_L1", self.norm_L1, "1", "||L1||_2 (scene.norm_L1, computed)"),
            Quantity("norm_L1_dense_check", self.norm_L1_check, "1", "lambda_max(L1), dense eigensolver"),
            Quantity("mu", self.mu, "1", "strong-convexity modulus used (lambda_min(P), the largest modulus of both L "
                     "and E, unless supplied)"),
            Quantity("lambda_min_energy", self.mu_true, "1", "lambda_min(P + L1): the modulus of E"),
            Quantity("L_total", self.L_total, "1", "L + ||L1||"),
            Quantity("eta", self.eta, "1", "step size"),
            Quantity("reduced_hessian_min_eig", float(self.reduced_eigs[0]) if self.reduced_eigs.size else None, "1",
                     "lambda_min(Z'HZ): the curvature of E on ker C"),
            Quantity("reduced_hessian_max_eig", float(self.reduced_eigs[-1]) if self.reduced_eigs.size else None, "1",
                     "lambda_max(Z'HZ)"),
        ] + self._sparse_quantities()

    def _sparse_quantities(self) -> list[Quantity]:
        """The certified ends of every sparse-path enclosure (``<name>_certified_lo/hi``)."""
        out = []
        for name, b in self.spectral_bounds():
            what = f"{'upper' if b.which == 'max' else 'lower'} eigenvalue, {b.method}"
            out += [Quantity(f"{name}_certified_lo", b.lo if math.isfinite(b.lo) else None, "1",
                             f"certified lower end: {what}"),
                    Quantity(f"{name}_certified_hi", b.hi if math.isfinite(b.hi) else None, "1",
                             f"certified upper end: {what}")]
        return out

    # ------------------------------------------------------------------ exact rechecks
    def exact_linear_part(self, eta: float) -> np.ndarray:
        """M = Pi (I - eta H) in exact rationals (Pi exactly, from (CC')^{-1})."""
        from certificates.exact import to_fractions

        if not common.exact_allowed(self.m):
            from certificates.errors import ExactArithmeticError

            raise ExactArithmeticError(f"scene: {self.m} edges exceed the exact-recheck budget", field="scene")
        Pi = common.exact_projector(self.C)
        A = to_fractions(np.eye(self.m)) - to_fractions(eta) * to_fractions(self.H)
        return common.fmat_mul(Pi, A)

    def exact_minus_c(self) -> np.ndarray:
        """``-c`` over Q (on a scene ``W x_hat`` exactly, not its float product)."""
        from certificates.exact import to_fractions

        if self.w is not None:
            return to_fractions(self.w) * to_fractions(self.x_hat)
        return -to_fractions(self.c)

    def ball_L_total(self) -> Any:
        """An arb enclosure of L + ||L1|| (eigenvalues enclosed by certificates.exact.eigvalsh)."""
        from certificates.exact import ball

        _, l1_max = common.ball_eig_bounds(self.L1)
        if self.inp.L is not None:
            L = ball(self.L)
        elif self.w is not None:
            L = ball(float(self.w.max()))
        else:
            L = common.ball_eig_bounds(self.P)[1]
        return L + l1_max

    def ball_mu(self) -> Any:
        """An arb enclosure of the mu used (lambda_min(P) unless supplied)."""
        from certificates.exact import ball

        if self.inp.mu is not None:
            return ball(self.mu)
        if self.w is not None:
            return ball(float(self.w.min()))
        lo, _ = common.ball_eig_bounds(self.P)
        return lo

    def ball_mu_energy(self) -> Any:
        """An arb enclosure of lambda_min(P + L1) (or the supplied mu)."""
        from certificates.exact import ball

        if self.inp.mu is not None:
            return ball(self.mu)
        lo, _ = common.ball_eig_bounds(self.H)
        return lo

    # ------------------------------------------------------------------ verified-float rechecks
    @cached_property
    def verified_L_total(self) -> tuple[float, float, str]:
        """A certified enclosure ``(lo, hi, how)`` of ``L + ||L1||`` without exact arithmetic (dense path
        above the exact budget): the same constants as :meth:`ball_L_total` (``||L1|| = lambda_max`` of
        ``L1`` with its upper triangle mirrored; ``L`` as supplied, ``max(w)`` on a scene, else
        ``lambda_max(P)``), each eigenvalue enclosed by :func:`certificates._internal.spectral_bounds.eigenvalue_bounds`
        (Lanczos + a-posteriori Cholesky residual bounds). ``(-inf, inf, reason)`` when one is not certified."""
        from certificates._internal import spectral_bounds as sb

        def lam_max(M: np.ndarray, name: str) -> tuple[float, float] | str:
            S = np.triu(np.asarray(M, dtype=float))
            S = sp_csr(S + np.triu(S, 1).T)  # exactly symmetric, as ball_eig_bounds reads it
            if S.nnz == 0:
                return 0.0, 0.0
            b = sb.eigenvalue_bounds(S, which="max", rtol=SPARSE_RTOL)
            return (b.lo, b.hi) if b.certified else f"lambda_max({name}) not certified ({b.method})"

        n1 = lam_max(self.L1, "L1")
        if self.inp.L is not None or self.w is not None:
            L: tuple[float, float] | str = (self.L, self.L) if self.inp.L is not None else (float(self.w.max()),) * 2
        else:
            L = lam_max(self.P, "P")
        for part in (n1, L):
            if isinstance(part, str):
                return -math.inf, math.inf, part
        return _down(L[0] + n1[0]), _upw(L[1] + n1[1]), f"||L1|| in [{n1[0]:.17g}, {n1[1]:.17g}]"

    def verified_alpha_at(self, witness: np.ndarray) -> dict[str, Any]:
        """The averagedness test of ``T`` at the witness ``v`` in verified floating point (dense path),
        on the exact operator: ``R = I - Pi(I - eta H)`` with ``Pi`` the exact orthogonal projector
        onto ``ker C`` and ``H = P + L1`` (the exact sum of the input's floats).

        With ``Q = I - Pi = C'G^-1 C``, ``G = CC'`` (``C`` of full row rank), ``Rv = Qv + eta Pi H v``
        and ``Qv`` is orthogonal to ``Pi H v``, so

            ``||Rv||^2 = ||Qv||^2 + eta^2 ||Pi H v||^2``,   ``2 <Rv, v> = 2 (||Qv||^2 + eta <Pi H v, v>)``.

        ``Qv`` and ``Q Hv`` are computed as ``C'x`` with ``G x = Cv`` (resp. ``C Hv``) solved by one
        sparse factorization of ``fl(CC')`` and one refinement step; nothing of the solve is
        trusted but its residual ``r = b - C(C'x)``, enclosed with its rounding: since
        ``||C'G^-1 y|| = (y'G^-1 y)^(1/2) <= ||y|| / lambda_min(G)^(1/2)``, every vector is
        within a proved distance of the exact one, given a certified lower bound of
        ``lambda_min(CC')`` (:func:`certificates._internal.spectral_bounds.eigenvalue_bounds` on the
        product ``C C'``, formation error included). Products carry Higham's a-priori bounds
        (``|fl(Ax) - Ax| <= gamma_k |A||x|``, ``k`` the largest row count), ``fl(P + L1)`` its
        rounding; the final scalars are combined in ball arithmetic (python-flint ``arb``).

        Returns ``{"ran", "num", "den", "lower", "upper", "lambda_min_CCt", "reason"}``: ``num`` and
        ``den`` enclose ``||Rv||^2`` and ``2 <Rv, v>`` as ``(lo, hi)`` float pairs (``None`` when not
        certified), ``lower``/``upper`` the ratio ``||Rv||^2 / (2 <Rv, v>)`` (``-inf``/``inf``
        unless ``den`` is proved positive); ``ran`` is ``False`` only where the recheck cannot run
        (sparse path, or ``C`` numerically rank deficient: no projector formula and no certified
        rank in floating point). Cost: two sparse solves with ``CC'``, products with ``C`` and ``H``,
        one certified ``lambda_min(CC')``.
        """
        v = np.asarray(witness, dtype=float).reshape(-1)
        cache = self.__dict__.setdefault("_verified_alpha", {})
        if v.tobytes() not in cache:
            cache[v.tobytes()] = self._verified_alpha_at(v)
        return cache[v.tobytes()]

    def verified_alpha_computed(self, witness: np.ndarray) -> dict[str, Any] | None:
        """What :meth:`verified_alpha_at` returned for ``witness`` if a recheck already asked for it,
        else ``None`` (nothing is computed here)."""
        key = np.asarray(witness, dtype=float).reshape(-1).tobytes()
        return self.__dict__.get("_verified_alpha", {}).get(key)

    def _verified_alpha_at(self, v: np.ndarray) -> dict[str, Any]:
        import qdldl
        import scipy.sparse as sp

        from certificates._internal import spectral_bounds as sb

        out: dict[str, Any] = {"ran": False, "num": None, "den": None, "lower": -math.inf, "upper": math.inf,
                               "lambda_min_CCt": None, "reason": ""}
        m, q = self.m, int(self.C.shape[0])
        if self.sparse:
            out["reason"] = "the sparse path certifies its own witness (alpha_witness)"
            return out
        if v.shape != (m,) or not np.all(np.isfinite(v)):
            out["reason"] = f"witness: expected {m} finite numbers"
            return out
        if q and int(self.C_rank["rank"]) < q:
            out["reason"] = (f"C has numerical rank {self.C_rank['rank']} < {q} rows: no projector formula "
                             "C'(CC')^-1 C, and a rank is not certified in floating point")
            return out
        out["ran"] = True
        g_ = sb.gamma
        eta = float(self.eta)
        Hs = sp_csr(self.H)
        absH = abs(Hs)
        k_h = max(_row_count(Hs), 1)
        av = np.abs(v)
        Hv = Hs @ v
        # fl(P + L1) errs by u|.| entrywise, then the product by gamma_k |H||v|
        e_Hv = g_(k_h + 3) * _norm_hi(absH @ av) * (1 + g_(k_h + 2))
        if q:
            Cs = sp_csr(self.C)
            CT = sp_csr(Cs.T)
            absC, absCT = abs(Cs), abs(CT)
            k_c, k_ct = max(_row_count(Cs), 1), max(_row_count(CT), 1)
            norm_C = math.sqrt(float(absC.sum(axis=1).max()) * float(absC.sum(axis=0).max())) * (1 + g_(m + q + 4))
            lam = sb.eigenvalue_bounds(sb.SparseOperator(((Cs, CT),)), which="min", rtol=1e-6)
            if not (lam.certified and lam.lo > 0):
                out["reason"] = f"lambda_min(CC') not certified positive ({lam.method})"
                return out
            out["lambda_min_CCt"] = lam.lo
            root_lmin = math.sqrt(lam.lo) * (1 - 4 * _U)
            G = sp.csc_array(Cs @ CT)
            try:
                fac = qdldl.Solver(G)
            except (RuntimeError, ValueError) as err:
                out["reason"] = f"CC' could not be factored ({err})"
                return out

            def q_part(b: np.ndarray, e_b: float) -> tuple[np.ndarray, float]:
                """``C'x ~ C'G^-1 b_exact`` (``||b - b_exact|| <= e_b``) and a bound on its distance."""
                x = fac.solve(b)
                x = x + fac.solve(b - Cs @ (CT @ x))  # one refinement step (only the residual below is trusted)
                y = CT @ x
                e_d = g_(k_ct + 2) * _norm_hi(absCT @ np.abs(x)) * (1 + g_(k_ct + 2))  # ||C'x - y||
                r = b - Cs @ y
                res = (_norm_hi(r) * (1 + 2 * _U) + g_(k_c + 3) * _norm_hi(np.abs(b) + absC @ np.abs(y))
                       * (1 + g_(k_c + 2)) + norm_C * e_d) * (1 + 8 * _U)
                return y, ((e_b + res) / root_lmin + e_d) * (1 + 8 * _U)

            h = Cs @ v
            e_h = g_(k_c + 2) * _norm_hi(absC @ av) * (1 + g_(k_c + 2))
            qv, e_qv = q_part(h, e_h)
            gH = Cs @ Hv
            e_gH = (g_(k_c + 2) * _norm_hi(absC @ np.abs(Hv)) * (1 + g_(k_c + 2)) + norm_C * e_Hv) * (1 + 8 * _U)
            qh, e_qh = q_part(gH, e_gH)
        else:
            qv, e_qv, qh, e_qh = np.zeros(m), 0.0, np.zeros(m), 0.0
        ph = Hv - qh  # ~ Pi H v
        e_ph = (e_Hv + e_qh + g_(2) * _norm_hi(ph)) * (1 + 8 * _U)
        dot = float(ph @ v)
        e_dot = (g_(m + 2) * float(np.abs(ph) @ av) * (1 + g_(m + 2)) + e_ph * _norm_hi(v)) * (1 + 8 * _U)
        scalars = (e_qv, e_qh, e_ph, dot, e_dot, _norm_hi(qv), _norm_hi(ph))
        if not all(math.isfinite(t) for t in scalars):
            out["reason"] = "a solve with CC' or a product overflowed (non-finite values)"
            return out

        from fractions import Fraction

        from certificates.exact import ball

        def iv(lo: float, hi: float) -> Any:
            return common.interval_ball(Fraction(lo), Fraction(hi))

        def sq(x: np.ndarray, e: float) -> Any:  # ||x_exact||^2 with ||x - x_exact|| <= e
            lo = max(_norm_lo(x) - e, 0.0) * (1 - 4 * _U)
            return iv(lo, (_norm_hi(x) + e) * (1 + 4 * _U)) ** 2

        eta_b = ball(eta)
        num = sq(qv, e_qv) + eta_b * eta_b * sq(ph, e_ph)
        dot_q, e_dot_q = Fraction(dot), Fraction(e_dot)  # exact ends: no rounding of dot +- e_dot
        den = 2 * (sq(qv, e_qv) + eta_b * common.interval_ball(dot_q - e_dot_q, dot_q + e_dot_q))
        out["num"] = (_ball_lo(num), _ball_hi(num))
        out["den"] = (_ball_lo(den), _ball_hi(den))
        if den > 0:  # arb: True only when the whole ball is positive
            ratio = num / den
            out["lower"], out["upper"] = _ball_lo(ratio), _ball_hi(ratio)
        else:
            out["reason"] = "<Rv, v> is not certified positive at the witness"
        return out


class _DenseConsensus:
    """Theorem 1's QP and iteration for a user's program (no scene): what onnverify.build_consensus
    and consensus_iteration give for a scene, computed densely from ``P, c, L1, C, tau``."""

    def __init__(self, an: _Analysis) -> None:
        import scipy.sparse as sp
        from solvers import QP

        self.an = an
        # A rank-deficient C (consistent, else the assumptions stop earlier) is replaced by the
        # equivalent independent rows Sigma_r V_r' x = U_r' tau, which a KKT solve accepts.
        A, b = an.C, an.tau
        if A.shape[0]:
            U, sv, Vt = np.linalg.svd(A, full_matrices=False)
            r = int(np.sum(sv > common.rank_tolerance(sv, A.shape)))
            if r < A.shape[0]:
                A, b = sv[:r, None] * Vt[:r], U[:, :r].T @ an.tau
        self.qp = QP(P=sp.csc_array(an.H), q=an.c, A=sp.csc_array(A), b=b)
        self.eta_max = 2.0 / an.L_total

    @cached_property
    def x_star(self) -> np.ndarray:
        an = self.an
        q = an.C.shape[0]
        if q == 0:
            return np.linalg.solve(an.H, -an.c)
        Zt = an.Z
        x = an.x_feasible + Zt @ np.linalg.solve(Zt.T @ an.H @ Zt, -Zt.T @ (an.H @ an.x_feasible + an.c))
        return x

    def iterate(self, x0: np.ndarray, *, eta: float, max_iter: int, tol: float) -> Any:
        an = self.an
        x = np.asarray(x0, dtype=float)
        xs = self.x_star
        errors, steps = [float(np.linalg.norm(x - xs))], []
        converged = False
        for _ in range(max_iter):
            nxt = an.apply_T(x, eta)
            steps.append(float(np.linalg.norm(nxt - x)))
            x = nxt
            errors.append(float(np.linalg.norm(x - xs)))
            if tol > 0 and steps[-1] <= tol * (1 + float(np.linalg.norm(x))):
                converged = True
                break
        return _Run(x=x, errors=np.asarray(errors), steps=np.asarray(steps), iterations=len(steps),
                    converged=converged or tol == 0)


@dataclass(frozen=True, eq=False)
class _Run:
    x: np.ndarray
    errors: np.ndarray
    steps: np.ndarray
    iterations: int
    converged: bool


def sp_csr(M: Any) -> Any:
    """``scipy.sparse.csr_array(M, dtype=float)``."""
    import scipy.sparse as sp

    return sp.csr_array(M, dtype=float)


def _down(x: float) -> float:
    """``x`` (computed with a few roundings) moved down to a lower bound of the exact value."""
    return float(x) - 8 * _U * abs(float(x)) - 1e-300


def _upw(x: float) -> float:
    """``x`` moved up to an upper bound of the exact value (see :func:`_down`)."""
    return float(x) + 8 * _U * abs(float(x)) + 1e-300


def _norm_hi(x: np.ndarray) -> float:
    """An upper bound of the exact 2-norm of the float vector ``x`` (its computed sum of squares inflated)."""
    from certificates._internal.spectral_bounds import gamma

    return math.sqrt(float(x @ x) * (1 + 2 * gamma(x.size + 2))) * (1 + 2 * _U)


def _norm_lo(x: np.ndarray) -> float:
    """A lower bound of the exact 2-norm of the float vector ``x``."""
    from certificates._internal.spectral_bounds import gamma

    return math.sqrt(max(float(x @ x) * (1 - 2 * gamma(x.size + 2)), 0.0)) * (1 - 2 * _U)


def _row_count(M: Any) -> int:
    """The largest number of stored entries in a row of the CSR matrix ``M`` (0 when empty)."""
    return int(np.max(np.diff(M.indptr))) if M.shape[0] else 0


def _ball_lo(x: Any) -> float:
    """A float lower bound of the arb ball ``x``."""
    mid, rad = float(x.mid()), float(x.rad())
    lo = mid - rad
    return float(np.nextafter(lo - 2 * _U * abs(lo), -math.inf))


def _ball_hi(x: Any) -> float:
    """A float upper bound of the arb ball ``x``."""
    mid, rad = float(x.mid()), float(x.rad())
    hi = mid + rad
    return float(np.nextafter(hi + 2 * _U * abs(hi), math.inf))


def _abs_one_minus(eta: float, lo: float, hi: float) -> tuple[float, float]:
    """Rigorous ``(min, max)`` of ``|1 - eta lambda|`` over ``lambda in [lo, hi]`` (``eta > 0``)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0.0, math.inf
    a, b = 1.0 - eta * hi, 1.0 - eta * lo  # a <= b
    slop = 4 * _U * (1.0 + eta * max(abs(lo), abs(hi)))
    top = max(abs(a), abs(b)) + slop
    bottom = 0.0 if a <= 0 <= b else max(min(abs(a), abs(b)) - slop, 0.0)
    return bottom, top


def _cut_space_basis(scene: Any, C: Any, B1: Any) -> tuple[Any, str | None, np.ndarray]:
    """``(Y, None, x_p)`` with ``range(Y) = ker C`` proved on the input and ``C x_p = tau``, or
    ``(None, reason, 0)``.

    ``Y`` is ``B1`` without one root column per component (full column rank ``n - c``, a
    property of incidence matrices). ``range(Y) = ker C`` is proved by: ``C`` integer with
    ``C Y = 0`` computed exactly (integer sums far below 2^53), every row of ``C`` owning a
    chord column ``e_r``-signed (so ``C`` has full row rank ``q``), and ``m - q = n - c``. The
    particular solution puts ``+-tau_r`` on row ``r``'s chord.
    """
    import scipy.sparse as sp

    m = scene.n_edges
    C = sp.csc_array(C)
    q = C.shape[0]
    if C.nnz and not np.all(C.data == np.round(C.data)):
        return None, "C is not an integer cycle matrix: ker C is not the cut space", np.zeros(m)
    n, c = scene.n_nodes, scene.n_components
    roots = np.asarray(scene.forest.roots, dtype=np.int64)
    keep = np.setdiff1d(np.arange(n), roots)
    Y = sp.csr_array(B1[:, keep])
    if m - q != n - c or keep.size != n - c:
        return None, f"dim ker C = {m} - {q} differs from the cut space dimension n - c = {n - c}", np.zeros(m)
    if q and sp.csr_array(C @ Y).count_nonzero():
        return None, "C Y != 0: the rows of C are not cycles of the scene's graph", np.zeros(m)
    counts = np.diff(C.indptr)
    single = np.flatnonzero(counts == 1)
    rows = C.indices[C.indptr[single]]
    vals = C.data[C.indptr[single]]
    ok = np.abs(vals) == 1
    own_rows, first = np.unique(rows[ok], return_index=True)
    chord = np.full(q, -1, dtype=np.int64)
    signs = np.zeros(q)
    chord[own_rows] = single[ok][first]
    signs[own_rows] = vals[ok][first]
    if q and np.any(chord < 0):
        return None, "C has a row without a chord column of its own: full row rank not certified", np.zeros(m)
    x_p = np.zeros(m)
    if q:
        x_p[chord] = signs * np.asarray(scene.tau, dtype=float)  # C x_p = tau exactly (signs are +-1)
    return Y, None, x_p


def consensus_analysis(inp: ConsensusInput) -> _Analysis:
    """All of Theorem 1's quantities for ``inp`` (used by the four T1 claims)."""
    if not isinstance(inp, ConsensusInput):
        raise ClaimInputError(f"input: expected a ConsensusInput, got {type(inp).__name__}", field="input")
    key = (SPARSE_ABOVE, SPARSE_RTOL)
    if _SHARED[0] and _SHARED[1] is inp and _SHARED[2] == key:
        return _SHARED[3]
    an = _Analysis(inp)
    if _SHARED[0]:
        _SHARED[1:] = [inp, key, an]
    return an


#: ``[depth, input, key, analysis]`` of :func:`shared_analysis`.
_SHARED: list[Any] = [0, None, None, None]


@contextmanager
def shared_analysis() -> Iterator[None]:
    """Within the block, :func:`consensus_analysis` of the same input object is computed once
    (a corrected form re-derives its parent's analysis); released on exit."""
    _SHARED[0] += 1
    try:
        yield
    finally:
        _SHARED[0] -= 1
        if not _SHARED[0]:
            _SHARED[1:] = [None, None, None]


def _solve_qp(an: _Analysis, *, backend: str, tolerance: Any) -> tuple[np.ndarray | None, SolveRecord]:
    """x* = argmin_{Cx = tau} E(x) through solvers: P = W + L1, q = -W x_hat, A = C, b = tau."""
    import solvers

    sol = solvers.solve(an.program.qp, backend=backend, tolerance=common.solver_tolerance(tolerance))
    return (None if sol.x is None else np.asarray(sol.x)), SolveRecord.from_solution(
        "consensus QP min_{Cx=tau} E", sol, tolerance=common.solver_tolerance(tolerance))


def _unmet(assumptions: list[Assumption], an: _Analysis, bound: float | None) -> Evidence | None:
    """Evidence for ASSUMPTIONS_UNMET when an assumption is false (before any solve: the layer
    refuses such inputs), else ``None``."""
    if not any(a.holds is False for a in assumptions):
        return None
    decision = decide(measured=None, bound=bound, sense="<=", band=0.0, rigor=Rigor.NUMERICAL,
                      assumptions=assumptions)
    return Evidence(decision, bound, None, tuple(an.constants()), tuple(assumptions))


def _iteration_record(trace: Any, rho: float, label: str) -> SolveRecord:
    last_step = float(trace.steps[-1]) if trace.steps.size else 0.0
    bound = rho / (1.0 - rho) * last_step if rho < 1 else math.inf
    return common.own_record(label, "onnverify.consensus_iteration", accurate=bool(trace.converged),
                             residuals={"a_posteriori_error_bound": bound, "last_step": last_step},
                             iterations=int(trace.iterations),
                             status="OPTIMAL" if trace.converged else "MAX_ITER")


# ---------------------------------------------------------------------------- shared bits


class _T1Base(Claim):
    """Theorem 1's claims take a :class:`ConsensusInput`: a scene (``from_user(scene=...)``) or a
    user's own program (``certificates.claim("T1.rate").from_program(P=..., c=..., C=..., tau=...,
    L1=..., eta=..., L=..., mu=...)``)."""

    input_kind = "consensus"
    units = "1"
    source = "thm:fejer_monotonicity, def:energy_operator"
    literal_assumptions = T1_LITERAL
    search_space = ("small connected scenes (3-6 nodes, weights in [0.25, 4], signals in [-3, 3]) and user programs "
                    "(2-5 unknowns, P = B'B + dI, L1 = G'G, random C), a step anywhere in (0, 2/(L + ||L1||))")
    #: Whether ``from_user`` states the scene's own constants (L = lambda_max(W), mu = lambda_min(W))
    #: and the layer's default step: the claims whose verdict depends on them (T1.averaged, T1.rate).
    _states_constants: bool = False

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ConsensusInput):
            raise TypeError(f"expected a ConsensusInput, got {type(input).__name__}")
        return {"scene": None if input.scene is None else common.encode_scene(input.scene),
                "program": None if input.program is None else input.program.to_dict(),
                "eta": input.eta, "L": input.L, "mu": input.mu}

    def decode(self, data: Mapping[str, Any]) -> ConsensusInput:
        scene, program = data.get("scene"), data.get("program")
        return ConsensusInput(None if scene is None else common.decode_scene(scene), eta=data.get("eta"),
                              L=data.get("L"), mu=data.get("mu"),
                              program=None if program is None else ProgramInput.from_dict(program))

    def from_user(self, scene: Any = None, design: Any = None) -> ConsensusInput | None:
        """The user's scene; for T1.averaged and T1.rate with its own constants stated
        (L = lambda_max(W), mu = lambda_min(W): the Lipschitz constant and modulus of its task
        energy) and the layer's default step eta = 1/(L + ||L1||)."""
        if scene is None or getattr(scene, "n_edges", 0) == 0:
            return None
        if not self._states_constants:
            return ConsensusInput(scene)
        w = np.asarray(scene.edge_weights, dtype=float)
        L, mu = float(w.max()), float(w.min())
        return ConsensusInput(scene, eta=1.0 / (L + float(scene.norm_L1.value)), L=L, mu=mu)

    def from_program(self, *, P: Any, c: Any, C: Any = None, tau: Any = None, L1: Any = None,
                     eta: float | None = None, L: float | None = None, mu: float | None = None,
                     name: str = "user program") -> ConsensusInput:
        """A user's own energy ``E(x) = 1/2 x'Px + c'x + 1/2 x'L1 x`` on ``Cx = tau`` with the step
        ``eta`` and the constants ``L``, ``mu`` (each optional; every field validated, named in
        :class:`ClaimInputError`). The iteration starts at the task's minimizer ``-P^+ c``."""
        return ConsensusInput(program=ProgramInput(P=P, c=c, C=C, tau=tau, L1=L1, name=name), eta=eta, L=L, mu=mu)

    def canonical_input(self) -> ConsensusInput:
        return ConsensusInput(canonical_scene())

    def strategy(self) -> Any:
        return consensus_inputs(programs=True)


def t1_constants(an: _Analysis, *, need: tuple[str, ...], tightest: tuple[str, ...] = (),
                 functions: dict[str, str] | None = None, thresholds: dict[str, float] | None = None) -> list[FreeConstant]:
    """The FreeConstants of Theorem 1's ``need`` ("eta", "L", "mu"): ``user`` where the input states
    them; otherwise ``tightest`` for those in ``tightest`` (the certificate explains why), else
    ``quantified`` (the verdict over the admissible range is in ``functions``)."""
    functions, thresholds = functions or {}, thresholds or {}
    admissible = {
        "eta": f"(0, 2/(L + ||L1||)) = (0, {2.0 / an.L_total:.6g}); the statement is for every eta in it",
        "L": f"L >= lambda_max(P) = {an.L_true:.6g} (any Lipschitz constant of grad L), with eta < 2/(L + ||L1||)",
        "mu": f"0 < mu <= lambda_min(P) = {an.mu_task:.6g} (a modulus of L, def:energy_operator, and so of E)",
    }
    values = {"eta": (an.inp.eta, an.eta), "L": (an.inp.L, an.L), "mu": (an.inp.mu, an.mu)}
    out = []
    for name in need:
        given, used = values[name]
        source = "user" if given is not None else ("tightest" if name in tightest else "quantified")
        out.append(FreeConstant(name, source, used, "1", admissible[name], functions.get(name, ""),
                                thresholds.get(name)))
    return out


def canonical_scene() -> Any:
    """A square with one diagonal (4 nodes, 5 edges, two independent cycles), unit weights,
    an observed signal that violates both cycle constraints."""
    from onnverify.scene import Scene

    return Scene(
        node_ids=("table", "book", "cup", "shelf"),
        edges=[("table", "book"), ("book", "cup"), ("cup", "shelf"), ("shelf", "table"), ("table", "cup")],
        x_hat=[1.0, 0.5, -0.25, 0.75, 2.0],
        tau=[0.5, -1.0],
        name="T1 canonical square",
    )


def consensus_inputs(*, with_eta: bool = True, min_cycles: int = 0, state_constants: bool = False,
                     programs: bool = False) -> Any:
    """Hypothesis strategy: small connected scenes (at least ``min_cycles`` independent cycles)
    with random weights and signals, and a step anywhere in (0, 2/(L + ||L1||)). With
    ``state_constants`` each input states its own constants L = lambda_max(P), mu = lambda_min(P)
    (a complete witness of Theorem 1's hypotheses); with ``programs`` user programs are drawn too."""
    from hypothesis import strategies as st

    @st.composite
    def build(draw: Any) -> ConsensusInput:
        from onnverify.scene import Scene

        n = draw(st.integers(3, 6))
        ids = [f"v{i}" for i in range(n)]
        edges = [(ids[i], ids[i + 1]) for i in range(n - 1)]
        pairs = [(i, j) for i in range(n) for j in range(i + 2, n)]
        extra = draw(st.lists(st.sampled_from(pairs), unique=True, min_size=min(min_cycles, len(pairs)),
                              max_size=3)) if pairs else []
        edges += [(ids[i], ids[j]) for i, j in extra]
        m = len(edges)
        num = st.floats(-3, 3, allow_nan=False, width=32)
        weights = draw(st.lists(st.floats(0.25, 4, width=32), min_size=m, max_size=m))
        x_hat = draw(st.lists(num, min_size=m, max_size=m))
        q = m - n + 1
        tau = draw(st.lists(num, min_size=q, max_size=q))
        scene = Scene(node_ids=ids, edges=edges, edge_weights=weights, x_hat=x_hat, tau=tau or None)
        L, mu = float(np.max(weights)), float(np.min(weights))
        eta = None
        if with_eta:
            frac = draw(_step_fraction(state_constants))
            eta = frac * 2.0 / (L + float(scene.norm_L1.value))
        if state_constants:
            return ConsensusInput(scene, eta=eta, L=L, mu=mu)
        return ConsensusInput(scene, eta=eta)

    @st.composite
    def build_program(draw: Any) -> ConsensusInput:
        prog = draw(common.program_strategy(consensus=True))
        ev = np.linalg.eigvalsh(prog.P)
        L, mu = float(ev[-1]), float(ev[0])
        eta = None
        if with_eta:
            eta = draw(_step_fraction(state_constants)) * 2.0 / (L + float(np.linalg.eigvalsh(prog.L1)[-1]))
        if state_constants:
            return ConsensusInput(program=prog, eta=eta, L=L, mu=mu)
        return ConsensusInput(program=prog, eta=eta)

    return st.one_of(build(), build_program()) if programs else build()


def _step_fraction(state_constants: bool) -> Any:
    """eta as a fraction of 2/(L + ||L1||); a witness that states its constants takes the layer's
    default step (fraction 1/2, where both averagedness conventions read alpha = 1/2) a third of
    the time, and a small step (fraction below 0.1, where the claimed rate is weakest) a third."""
    from hypothesis import strategies as st

    anywhere = st.floats(0.01, 0.99)
    return st.one_of(st.just(0.5), st.floats(0.001, 0.1), anywhere) if state_constants else anywhere


def _exact_alpha_at(an: _Analysis, witness: Any) -> Any:
    """``||Rv||^2 / (2 <Rv, v>)`` in exact rationals at the witness ``v``, ``R = I - T``'s linear part.

    This is the averagedness constant that the witness certifies: T is alpha-averaged only if
    ``||Rv||^2 <= 2 alpha <Rv, v>`` for every ``v``.
    """
    M = an.exact_linear_part(an.eta)
    v = common.frac_vec(witness)
    Rv = v - M @ v
    den = 2 * common.frac_dot(Rv, v)
    if den <= 0:
        from certificates.errors import ExactArithmeticError

        raise ExactArithmeticError("witness: <Rv, v> <= 0 exactly", field="witness")
    return common.frac_dot(Rv, Rv) / den


def _convergence_plot(errors: list[float], claimed: float | None, measured: float, title: str) -> dict[str, Any]:
    return {"type": "convergence", "title": title, "errors": [float(e) for e in errors[:2000]],
            "claimed_rate": None if claimed is None or not math.isfinite(claimed) else float(claimed),
            "measured_rate": float(measured)}
