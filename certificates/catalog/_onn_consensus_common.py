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
from collections.abc import Mapping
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
    """Every quantity of Theorem 1 on one input, computed once (dense, m <= DENSE_MAX)."""

    def __init__(self, inp: ConsensusInput) -> None:
        self.inp = inp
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
            rho = self.rho_true(eta)
            t = tolerance * (1.0 - rho) / (20.0 * max(rho, 1e-16))
        if self.inp.scene is None:
            return self.program.iterate(x0, eta=eta, max_iter=max_iter, tol=t)
        from onnverify.programs.consensus import consensus_iteration

        return consensus_iteration(self.program, eta=eta, x0=x0, max_iter=max_iter, rtol=t, store_iterates=False)

    def can_iterate(self, eta: float | None = None) -> bool:
        """Whether the layer accepts ``eta`` (it refuses steps outside (0, 2/(L + ||L1||)))."""
        eta = self.eta if eta is None else eta
        return 0 < eta < self.program.eta_max and self.rho_true(eta) < 1

    # ------------------------------------------------------------------ assumptions
    def assumptions(self, tolerance: float) -> list[Assumption]:
        """The literal assumptions of thm:fejer_monotonicity and def:energy_operator but the step's."""
        out = []
        feasible = self.feasibility_gap <= 10 * tolerance * max(1.0, float(np.linalg.norm(self.tau)))
        out.append(Assumption(
            "constraint_set_nonempty", T1_LITERAL[0].statement, feasible,
            f"||C C^+ tau - tau|| = {self.feasibility_gap:.3g}", -self.feasibility_gap, source=T1_LITERAL[0].source))
        scale = max(1.0, self.lambda_max_H)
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
        ]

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


def consensus_analysis(inp: ConsensusInput) -> _Analysis:
    """All of Theorem 1's quantities for ``inp`` (used by the four T1 claims)."""
    if not isinstance(inp, ConsensusInput):
        raise ClaimInputError(f"input: expected a ConsensusInput, got {type(inp).__name__}", field="input")
    return _Analysis(inp)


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
