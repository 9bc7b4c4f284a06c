"""Theorem 1 (thm:fejer_monotonicity): the projection-consensus operator and its iteration.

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

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.core import Assumption, Quantity, Rigor, SolveRecord, decide
from certificates.errors import ClaimInputError
from certificates.claims import _onn_common as common

__all__ = ["ConsensusInput", "consensus_analysis"]

_ETA_FRACTIONS = (0.05, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999)  # of 2/(L + ||L1||), T1.step_range


@dataclass(frozen=True, eq=False)
class ConsensusInput:
    """Theorem 1's input: a scene, the step ``eta`` (default ``1/(L + ||L1||)``), and optionally
    the user's constants ``L`` (Lipschitz constant of grad L) and ``mu`` (strong convexity of E)."""

    scene: Any
    eta: float | None = None
    L: float | None = None
    mu: float | None = None

    def __post_init__(self) -> None:
        common.check_scene(self.scene)
        for name in ("eta", "L", "mu"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                    raise ClaimInputError(f"{name}={value!r}: expected a number or None", field=name)
                if not math.isfinite(float(value)):
                    raise ClaimInputError(f"{name}={value!r}: expected a finite number", field=name)
                object.__setattr__(self, name, float(value))


class _Analysis:
    """Every quantity of Theorem 1 on one input, computed once (dense, m <= DENSE_MAX)."""

    def __init__(self, inp: ConsensusInput) -> None:
        scene = inp.scene
        self.inp = inp
        m = scene.n_edges
        common.check_size(m, "scene.edges")
        self.m = m
        self.w = np.asarray(scene.edge_weights, dtype=float)
        self.W = np.diag(self.w)
        self.x_hat = np.asarray(scene.x_hat, dtype=float)
        self.L1 = common.dense(scene.L1)
        self.C = common.dense(scene.C).reshape(-1, m)
        self.tau = np.asarray(scene.tau, dtype=float)
        self.H = self.W + self.L1
        self.L_true = float(self.w.max())
        self.norm_L1 = float(scene.norm_L1.value)
        self.norm_L1_check = float(np.linalg.eigvalsh(self.L1)[-1]) if m else 0.0
        eigH = np.linalg.eigvalsh(self.H)
        self.mu_true = float(eigH[0])
        self.lambda_max_H = float(eigH[-1])
        self.L = self.L_true if inp.L is None else inp.L
        self.mu = self.mu_true if inp.mu is None else inp.mu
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
        y = x - eta * (self.H @ x - self.W @ self.x_hat)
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
        """The scene's consensus program (onnverify.build_consensus)."""
        from onnverify.programs.consensus import build_consensus

        return build_consensus(self.inp.scene)

    def iterate(self, x0: np.ndarray, *, eta: float | None = None, tolerance: float,
                steps: int | None = None, max_iter: int = 20000) -> Any:
        """The layer's iteration x_{k+1} = T(x_k) (onnverify.consensus_iteration) from ``x0``.

        With ``steps`` it runs exactly that many steps; otherwise it stops when
        ``||x_{k+1} - x_k|| <= t (1 + ||x||)`` with ``t = tol (1 - rho)/(20 rho)``, so that the
        a-posteriori bound ``rho/(1 - rho) ||x_{k+1} - x_k||`` on the distance to the fixed
        point is below ``tol/10 * max(1, ||x||)``; ``trace.converged`` says whether it did.
        """
        from onnverify.programs.consensus import consensus_iteration

        eta = self.eta if eta is None else eta
        if steps is not None:
            return consensus_iteration(self.program, eta=eta, x0=x0, max_iter=steps, tol=0.0, store_iterates=False)
        rho = self.rho_true(eta)
        t = tolerance * (1.0 - rho) / (20.0 * max(rho, 1e-16))
        return consensus_iteration(self.program, eta=eta, x0=x0, max_iter=max_iter, tol=t, store_iterates=False)

    def can_iterate(self, eta: float | None = None) -> bool:
        """Whether the layer accepts ``eta`` (it refuses steps outside (0, 2/(L + ||L1||)))."""
        eta = self.eta if eta is None else eta
        return 0 < eta < self.program.eta_max and self.rho_true(eta) < 1

    # ------------------------------------------------------------------ assumptions
    def assumptions(self, tolerance: float) -> list[Assumption]:
        out = []
        feasible = self.feasibility_gap <= 10 * tolerance * max(1.0, float(np.linalg.norm(self.tau)))
        out.append(Assumption(
            "constraint_set_nonempty", "C = {x : Cx = tau} is not empty (tau in range(C))",
            feasible, f"||C C^+ tau - tau|| = {self.feasibility_gap:.3g}", -self.feasibility_gap))
        out.append(Assumption(
            "energy_strongly_convex", "E = L + 1/2 <x, L1 x> is mu-strongly convex (mu > 0)",
            self.mu_true > 1e-12 * max(1.0, self.lambda_max_H),
            f"mu = lambda_min(W + L1) = {self.mu_true:.6g}", self.mu_true))
        if self.inp.L is not None:
            out.append(Assumption(
                "L_is_lipschitz_constant", "the supplied L is a Lipschitz constant of grad L (L >= lambda_max(W))",
                self.L >= self.L_true * (1 - 1e-12), f"L = {self.L:.6g}, lambda_max(W) = {self.L_true:.6g}",
                self.L - self.L_true))
        if self.inp.mu is not None:
            out.append(Assumption(
                "mu_is_strong_convexity", "the supplied mu is a strong-convexity modulus of E (0 < mu <= lambda_min(H))",
                0 < self.mu <= self.mu_true * (1 + 1e-12), f"mu = {self.mu:.6g}, lambda_min(H) = {self.mu_true:.6g}",
                self.mu_true - self.mu))
        return out

    def eta_assumption(self) -> Assumption:
        upper = 2.0 / self.L_total
        return Assumption(
            "eta_in_range", "eta in (0, 2/(L + ||L1||)) (def:energy_operator)",
            0 < self.eta < upper, f"eta = {self.eta:.6g}, 2/(L + ||L1||) = {upper:.6g}",
            min(self.eta, upper - self.eta))

    def constants(self) -> list[Quantity]:
        return [
            Quantity("L", self.L, "1", "Lipschitz constant of grad L used (lambda_max(W) unless supplied)"),
            Quantity("norm_L1", self.norm_L1, "1", "||L1||_2 (scene.norm_L1, computed)"),
            Quantity("norm_L1_dense_check", self.norm_L1_check, "1", "lambda_max(L1), dense eigensolver"),
            Quantity("mu", self.mu, "1", "strong-convexity modulus used (lambda_min(W + L1) unless supplied)"),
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

    def ball_L_total(self) -> Any:
        """An arb enclosure of L + ||L1|| (eigenvalues enclosed by certificates.exact.eigvalsh)."""
        from certificates.exact import ball

        _, l1_max = common.ball_eig_bounds(self.L1)
        L = ball(self.L) if self.inp.L is not None else ball(float(self.w.max()))
        return L + l1_max

    def ball_mu(self) -> Any:
        from certificates.exact import ball

        if self.inp.mu is not None:
            return ball(self.mu)
        lo, _ = common.ball_eig_bounds(self.H)
        return lo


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
    input_kind = "consensus"
    units = "1"
    source = "thm:fejer_monotonicity, def:energy_operator"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ConsensusInput):
            raise TypeError(f"expected a ConsensusInput, got {type(input).__name__}")
        return {"scene": common.encode_scene(input.scene), "eta": input.eta, "L": input.L, "mu": input.mu}

    def decode(self, data: Mapping[str, Any]) -> ConsensusInput:
        return ConsensusInput(common.decode_scene(data["scene"]), eta=data.get("eta"), L=data.get("L"),
                              mu=data.get("mu"))

    def from_user(self, scene: Any = None, design: Any = None) -> ConsensusInput | None:
        if scene is None or getattr(scene, "n_edges", 0) == 0:
            return None
        return ConsensusInput(scene)

    def canonical_input(self) -> ConsensusInput:
        return ConsensusInput(canonical_scene())

    def strategy(self) -> Any:
        return consensus_inputs()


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


def consensus_inputs(*, with_eta: bool = True, min_cycles: int = 0) -> Any:
    """Hypothesis strategy: small connected scenes (at least ``min_cycles`` independent cycles)
    with random weights and signals, and a step anywhere in (0, 2/(L + ||L1||))."""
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
        eta = None
        if with_eta:
            frac = draw(st.floats(0.01, 0.99))
            eta = frac * 2.0 / (float(np.max(weights)) + float(scene.norm_L1.value))
        return ConsensusInput(scene, eta=eta)

    return build()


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


# ---------------------------------------------------------------------------- T1.fixed_point


@certificates.register
class FixedPoint(_T1Base):
    id = "T1.fixed_point"
    statement = ("T = P_C o (I - eta(grad L + L1)) has a unique fixed point x* = argmin_{Cx=tau} "
                 "L(x) + 1/2 <x, L1 x>, the limit of x_{k+1} = T(x_k).")
    reading = ("The QP solution x_qp of min_{Cx=tau} E(x) (solved through solvers with the chosen backend) "
               "equals the limit x_K of x_{k+1} = T(x_k) from x_0 = x_hat: measured "
               "||x_K - x_qp|| / max(1, ||x_qp||) == 0 within the band. The iteration stops when its "
               "a-posteriori bound rho_true/(1 - rho_true) ||x_{k+1} - x_k|| is below tol/10 (else "
               "INCONCLUSIVE). Uniqueness: the fixed points of the affine T are unique iff "
               "lambda_min(Z'HZ) > 0, reported.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol) + [an.eta_assumption()]
        if (unmet := _unmet(assumptions, an, 0.0)) is not None:
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record]
        quantities = an.constants()
        rho = an.rho_true()
        quantities.append(Quantity("rho_true", rho, "1", "contraction factor of T on C"))
        measured = None
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate():
            run = an.iterate(an.x_hat, tolerance=tol)
            solutions.append(_iteration_record(run, rho, "iteration x_{k+1} = T(x_k) from x_hat"))
            scale = max(1.0, float(np.linalg.norm(x_qp)))
            x_lim = np.asarray(run.x)
            measured = float(np.linalg.norm(x_lim - x_qp)) / scale
            fp_res = float(np.linalg.norm(an.apply_T(x_qp) - x_qp)) / scale
            quantities += [
                Quantity("distance_limit_to_qp", measured, "1", "||x_K - x_qp|| / max(1, ||x_qp||)"),
                Quantity("fixed_point_residual_of_qp", fp_res, "1", "||T(x_qp) - x_qp|| / max(1, ||x_qp||)"),
                Quantity("iterations", float(run.iterations), "1", "iterations to the stopping rule"),
            ]
            errors = list(run.errors)
            artifacts["plots"] = [_convergence_plot(errors, math.sqrt(max(an.rho_claimed_sq(), 0.0)), rho,
                                                    "T1: ||x_k - x_qp|| from x_0 = x_hat")]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, solve, to_fractions

            def compute() -> tuple[Any, Any]:
                q, m = an.C.shape[0], an.m
                K = np.zeros((m + q, m + q))
                K[:m, :m], K[:m, m:], K[m:, :m] = an.H, an.C.T, an.C
                Kf = to_fractions(K)
                rhs = np.concatenate([to_fractions(an.W) @ to_fractions(an.x_hat), to_fractions(an.tau)])
                x_star = solve(Kf, rhs)[:m]
                diff = to_fractions(x_lim) - x_star
                scale_f = max(1.0, float(np.linalg.norm(x_qp)))
                return common.frac_dot(diff, diff), to_fractions(band * scale_f) ** 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts)


# ---------------------------------------------------------------------------- T1.averaged


@certificates.register
class Averaged(_T1Base):
    id = "T1.averaged"
    for_all = True
    statement = "T is alpha-averaged with alpha = (2 - eta(L + ||L1||))/2."
    reading = ("T is alpha-averaged iff ||(I-T)x - (I-T)y||^2 <= 2 alpha <(I-T)x - (I-T)y, x - y> for all "
               "x, y in X. The tight constant of the affine T (linear part M = Pi(I - eta H), R = I - M) is "
               "alpha_tight = sup_v ||Rv||^2 / (2 <Rv, v>), a generalized eigenvalue on range((R+R')/2); "
               "averagedness is monotone in alpha, so the claim holds iff alpha_tight <= alpha_claimed = "
               "(2 - eta(L + ||L1||))/2. Also reported: the max over 64 sampled pairs, and the class bound "
               "2/(4 - eta(L + ||L1||)) from composing the 1/2-averaged P_C with the eta(L+||L1||)/2-averaged "
               "gradient step (Combettes-Yamada), valid for every input of the class.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def canonical_input(self) -> ConsensusInput:
        # At the default eta = 1/(L + ||L1||) the claimed alpha is 1/2, which P_C alone attains;
        # audit checks a larger step, where the claimed alpha shrinks below the true one.
        scene = canonical_scene()
        return ConsensusInput(scene, eta=1.5 / (float(np.max(scene.edge_weights)) + scene.norm_L1.value))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol) + [an.eta_assumption()]
        alpha_tight, witness = an.alpha_tight
        alpha_claimed = an.alpha_claimed()
        sampled = an.sampled_alpha()
        eL = an.eta * an.L_total
        quantities = an.constants() + [
            Quantity("alpha_claimed", alpha_claimed, "1", "(2 - eta(L + ||L1||))/2"),
            Quantity("alpha_tight", alpha_tight, "1", "smallest alpha for which T is alpha-averaged"),
            Quantity("alpha_sampled_max", sampled, "1", "max of the averagedness ratio over 64 sampled pairs"),
            Quantity("alpha_class_bound", 2.0 / (4.0 - eL) if eL < 4 else None, "1",
                     "2/(4 - eta(L+||L1||)): averagedness of P_C o (I - eta G) for every G in the class"),
        ]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation, to_fractions

            if witness is None or not math.isfinite(alpha_tight):
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                return _exact_alpha_at(an, witness), 1 - ball(an.eta) * an.ball_L_total() / 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=alpha_tight, bound=alpha_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck)
        return Evidence(decision, alpha_claimed, alpha_tight, tuple(quantities), tuple(assumptions))


# ---------------------------------------------------------------------------- T1.rate


@certificates.register
class Rate(_T1Base):
    id = "T1.rate"
    source = "thm:fejer_monotonicity, eq:onn_convergence_rate, eq:perf_convergence"
    for_all = True
    statement = ("||x_k - x*|| <= rho^k ||x_0 - x*|| with rho = sqrt(1 - 2 alpha mu/(L + ||L1||)), "
                 "alpha = (2 - eta(L + ||L1||))/2 (eq:onn_convergence_rate and eq:perf_convergence drop alpha).")
    reading = ("For every x_0 in C, ||x_k - x*|| <= rho^k ||x_0 - x*||. On C the affine T contracts by exactly "
               "rho_true = ||Z'(I - eta H)Z||_2 = max_i |1 - eta lambda_i(Z'HZ)| (attained from x_0 = x* + Z v_max), "
               "so the claim holds iff rho_true <= rho_claimed = sqrt(1 - 2 alpha mu/(L + ||L1||)), with "
               "mu = lambda_min(W + L1) and L = lambda_max(W) (tight valid constants) unless supplied. Reported "
               "too: the variant without alpha (eq:onn_convergence_rate), and the tight rate of projected "
               "gradient over the class of mu-strongly convex, (L+||L1||)-smooth energies, "
               "max(|1 - eta mu|, |1 - eta(L + ||L1||)|). The claimed rate tends to sqrt(1 - 2mu/(L+||L1||)) "
               "as eta -> 0 while the true one tends to 1: the claim fails for small steps.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))",
                             "the claimed rate is real: 1 - 2 alpha mu/(L + ||L1||) >= 0")

    def canonical_input(self) -> ConsensusInput:
        # The claim is over every eta in the range; at eta = 0.1/(L + ||L1||) the true rate is
        # close to 1 while the claimed one stays near sqrt(1 - 2 mu/(L + ||L1||)).
        scene = canonical_scene()
        return ConsensusInput(scene, eta=0.1 / (float(np.max(scene.edge_weights)) + scene.norm_L1.value))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        radicand = an.rho_claimed_sq()
        assumptions = an.assumptions(tol) + [an.eta_assumption(), Assumption(
            "claimed_rate_defined", "1 - 2 alpha mu/(L + ||L1||) >= 0 (else the claimed rho is not real)",
            radicand >= 0, f"1 - 2 alpha mu/(L + ||L1||) = {radicand:.6g}", radicand)]
        rho_true = an.rho_true()
        rho_claimed = math.sqrt(radicand) if radicand >= 0 else None
        onn_rad = 1.0 - 2.0 * an.mu / an.L_total
        if (unmet := _unmet(assumptions, an, rho_claimed)) is not None:
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record]
        quantities = an.constants() + [
            Quantity("rho_true", rho_true, "1", "exact contraction factor of T on C"),
            Quantity("rho_claimed", rho_claimed, "1", "sqrt(1 - 2 alpha mu/(L + ||L1||))"),
            Quantity("rho_claimed_without_alpha", math.sqrt(onn_rad) if onn_rad >= 0 else None, "1",
                     "sqrt(1 - 2 mu/(L + ||L1||)) (eq:onn_convergence_rate, eq:perf_convergence)"),
            Quantity("rho_class_tight", max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total)), "1",
                     "max(|1 - eta mu|, |1 - eta(L+||L1||)|): tight worst case over the class"),
            Quantity("alpha_claimed", an.alpha_claimed(), "1", "(2 - eta(L + ||L1||))/2"),
            Quantity("rho_claimed_with_task_mu", math.sqrt(max(0.0, 1 - 2 * an.alpha_claimed() * float(an.w.min())
                                                               / an.L_total)), "1",
                     "the claimed rho with mu = lambda_min(W), the modulus of the task energy L alone"),
        ]
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate() and an.Z.shape[1]:
            v = an.worst_direction()
            start = max(1.0, float(np.linalg.norm(an.x_hat - x_qp)))
            steps = int(min(300, max(20, math.ceil(math.log(1e-10) / math.log(max(rho_true, 1e-3))))))
            run = an.iterate(x_qp + start * v, steps=steps, tolerance=tol)
            errs = [float(e) for e in run.errors if e > 1e-12 * start]
            empirical = (errs[-1] / errs[0]) ** (1.0 / (len(errs) - 1)) if len(errs) > 1 else 0.0
            run_hat = an.iterate(an.x_hat, steps=steps, tolerance=tol)
            e = np.asarray(run_hat.errors)
            # Ratios only where the error is well above rounding (k >= 1: x_k is feasible).
            ok = e[1:-1] > 1e-9 * start if e.size > 2 else np.zeros(0, bool)
            ratios = np.zeros(ok.size)
            ratios[ok] = e[2:][ok] / e[1:-1][ok]
            quantities += [
                Quantity("rho_empirical_worst_start", empirical, "1",
                         "geometric-mean contraction from x_0 = x* + ||x_hat - x*|| z_worst"),
                Quantity("rho_empirical_from_x_hat", float(ratios[ok].max()) if ok.any() else None, "1",
                         "largest per-step ratio ||x_{k+1}-x*||/||x_k-x*|| (k >= 1) from x_0 = x_hat"),
            ]
            artifacts["plots"] = [_convergence_plot(list(run.errors), rho_claimed, rho_true,
                                                    "T1.rate: worst-case start vs the claimed rate")]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation, to_fractions

            if an.Z.shape[1] == 0:
                return None, Rigor.EXACT
            direction = an.worst_direction()

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(an.eta)
                Pi = common.exact_projector(an.C)
                x = Pi @ common.frac_vec(direction)  # exactly in ker C
                Mx = M @ x
                ratio_sq = common.frac_dot(Mx, Mx) / common.frac_dot(x, x)
                eta_b, Lt = ball(an.eta), an.ball_L_total()
                rho_sq = 1 - (2 - eta_b * Lt) * an.ball_mu() / Lt
                return ratio_sq, rho_sq

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=rho_true, bound=rho_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, rho_claimed, rho_true, tuple(quantities), tuple(assumptions), tuple(solutions),
                        artifacts)


# ---------------------------------------------------------------------------- T1.step_range


@certificates.register
class StepRange(_T1Base):
    id = "T1.step_range"
    source = "def:energy_operator, thm:fejer_monotonicity"
    for_all = True
    statement = "The iteration converges for every eta in (0, 2/(L + ||L1||))."
    reading = ("For each sampled eta_j = f_j 2/(L + ||L1||), f_j in (0.05, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999), "
               "the exact contraction factor rho_true(eta_j) = max_i |1 - eta_j lambda_i(Z'HZ)| of T on C is "
               "< 1 (measured: its max over the samples, bound 1). The whole open range converges iff "
               "lambda_max(Z'HZ) <= L + ||L1|| and lambda_min(Z'HZ) > 0; both are reported, with the "
               "iteration run for 100 steps at each eta_j from x_hat. Sampled, hence empirical rigor.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex")

    def canonical_input(self) -> ConsensusInput:
        return ConsensusInput(canonical_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol)
        upper = 2.0 / an.L_total
        etas = [f * upper for f in _ETA_FRACTIONS]
        rhos = [an.rho_true(e) for e in etas]
        measured = max(rhos)
        if (unmet := _unmet(assumptions, an, 1.0)) is not None:
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record]
        quantities = an.constants() + [
            Quantity("eta_upper", upper, "1", "2/(L + ||L1||)"),
            Quantity("eta_critical", 2.0 / float(an.reduced_eigs[-1]) if an.reduced_eigs.size else None, "1",
                     "2/lambda_max(Z'HZ): the iteration diverges beyond it"),
        ]
        for f, e, r in zip(_ETA_FRACTIONS, etas, rhos):
            quantities.append(Quantity(f"rho_true_at_{f:g}", r, "1", f"rho_true at eta = {e:.6g}"))
        if x_qp is not None:
            for f, e in zip(_ETA_FRACTIONS, etas):
                if not an.can_iterate(e):
                    continue
                errs = an.iterate(an.x_hat, eta=e, steps=100, tolerance=tol).errors
                quantities.append(Quantity(
                    f"error_ratio_100_steps_at_{f:g}", errs[-1] / errs[0] if errs[0] > 0 else 0.0, "1",
                    "||x_100 - x*|| / ||x_0 - x*|| from x_hat"))
        grid = np.linspace(upper / 60, upper * (1 - 1e-9), 60)
        artifacts = {"plots": [{
            "type": "series", "title": "T1.step_range: contraction factor of T on C vs eta",
            "x": [float(g) for g in grid],
            "ys": {"rho_true(eta)": [an.rho_true(float(g)) for g in grid],
                   "rho_claimed(eta)": [math.sqrt(max(an.rho_claimed_sq(float(g)), 0.0)) for g in grid],
                   "1": [1.0] * grid.size},
            "xlabel": "eta", "ylabel": "contraction factor"}]}
        band = band_for(tolerance, 1.0)
        worst = etas[int(np.argmax(rhos))]

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation

            if an.Z.shape[1] == 0:
                return None, Rigor.EXACT
            direction = an.worst_direction(worst)

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(worst)
                Pi = common.exact_projector(an.C)
                x = Pi @ common.frac_vec(direction)
                Mx = M @ x
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), 1

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=1.0, sense="<=", band=band, rigor=Rigor.EMPIRICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, 1.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts)


# ---------------------------------------------------------------------------- corrected forms


@certificates.register
class RateCorrected(Rate):
    id = "T1.rate.corrected"
    statement = ("Corrected T1.rate: ||x_k - x*|| <= rho^k ||x_0 - x*|| for x_0 in C with "
                 "rho = max(|1 - eta mu|, |1 - eta(L + ||L1||)|), the tight rate of projected gradient over the "
                 "class of mu-strongly convex, (L + ||L1||)-smooth energies.")
    reading = ("rho_true = max_i |1 - eta lambda_i(Z'HZ)| <= max(|1 - eta mu|, |1 - eta(L + ||L1||)|), since every "
               "lambda_i(Z'HZ) lies in [lambda_min(H), lambda_max(H)] (Cauchy interlacing) and "
               "mu <= lambda_min(H), lambda_max(H) <= L + ||L1||. Equality (within the band) is INCONCLUSIVE.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        bound = max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total))
        assumptions = [a for a in evidence.assumptions if a.name != "claimed_rate_defined"]

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation

            if an.Z.shape[1] == 0:
                return None, Rigor.EXACT
            direction = an.worst_direction()

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(an.eta)
                x = common.exact_projector(an.C) @ common.frac_vec(direction)
                Mx = M @ x
                eta_b = ball(an.eta)
                a, b = abs(1 - eta_b * an.ball_mu()), abs(1 - eta_b * an.ball_L_total())
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), a.max(b) ** 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=an.rho_true(), bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                          rigor=Rigor.NUMERICAL, assumptions=assumptions, solutions=evidence.solutions,
                          recheck=recheck)
        return dataclasses.replace(evidence, decision=decision, bound=bound, assumptions=tuple(assumptions))


@certificates.register
class AveragedCorrected(Averaged):
    id = "T1.averaged.corrected"
    statement = ("Corrected T1.averaged: T = P_C o (I - eta G) is alpha-averaged with alpha = 2/(4 - eta(L + ||L1||)) "
                 "(P_C is 1/2-averaged, I - eta G is eta(L + ||L1||)/2-averaged, and averaged maps compose: "
                 "Combettes-Yamada 2015).")
    reading = "alpha_tight <= 2/(4 - eta(L + ||L1||)), alpha_tight as in T1.averaged."

    def canonical_input(self) -> ConsensusInput:
        return Averaged.canonical_input(self)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        eL = an.eta * an.L_total
        bound = 2.0 / (4.0 - eL)
        alpha_tight, witness = an.alpha_tight

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation

            if witness is None or not math.isfinite(alpha_tight):
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                return _exact_alpha_at(an, witness), 2 / (4 - ball(an.eta) * an.ball_L_total())

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=alpha_tight, bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                          rigor=Rigor.NUMERICAL, assumptions=evidence.assumptions, recheck=recheck)
        return dataclasses.replace(evidence, decision=decision, bound=bound)
