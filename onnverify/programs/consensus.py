"""The consensus energy of Theorem 1 and the projection-consensus iteration.

Program (eq:consensus_energy): ``min E(x) = L(x) + 1/2 <x, L1 x>  s.t.  C x = tau`` with a
quadratic task energy ``L`` (default ``1/2 ||x - x_hat||_W^2``).

Iteration (eq:projection_consensus_op): ``x_{k+1} = P_C(x_k - eta (grad L(x_k) + L1 x_k))``,
``P_C`` the Euclidean projection onto ``{Cx = tau}``, ``eta`` in ``(0, 2/(L + ||L1||))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify._internal.program_affine import AffineSet
from onnverify._internal.program_constraints import ConstraintAnalysis, analyze_constraints
from onnverify.errors import InvalidValueError, StepSizeError
from onnverify.programs._base import EqualityProgramMixin, QuadraticTask, task_for

__all__ = ["ConsensusProgram", "IterationTrace", "build_consensus", "consensus_iteration"]


@dataclass(frozen=True, eq=False)
class ConsensusProgram(EqualityProgramMixin):
    """``min 1/2 x'(Q + L1)x + c'x  s.t.  Cx = tau`` as a :class:`solvers.QP`.

    Attributes:
        scene: the scene it came from.
        task: the task energy ``L`` (:class:`QuadraticTask`).
        qp: ``P = Q + L1``, ``q = c``, ``A = C``, ``b = tau``.
        L: smoothness constant of ``L`` (``lambda_max(Q)``).
        mu: strong-convexity constant of ``L`` (``lambda_min(Q)``).
        norm_L1: ``||L1||_2`` (a :class:`onnverify.cochains.NormEstimate`), the scene's, computed on
            first use: solving needs no eigenvalue, and Lanczos on a 3e4-edge scene's Laplacian is
            most of a consensus build that pays for it (4.6 of 5.7 s, ``benchmarks/bench_scaling.py``).
    """

    scene: Any
    task: QuadraticTask
    qp: Any
    analysis: ConstraintAnalysis
    affine: AffineSet
    L: float
    mu: float
    kind: str = "consensus"

    @property
    def norm_L1(self) -> Any:
        """``||L1||_2`` of the scene (cached by the scene)."""
        return self.scene.norm_L1

    def energy(self, x: np.ndarray) -> float:
        """``E(x) = L(x) + 1/2 <x, L1 x>`` (eq:consensus_energy), constants of ``L`` included."""
        x = np.asarray(x, dtype=float)
        Bx = self.scene.B1.T @ x
        return self.task.value(x) + 0.5 * float(Bx @ Bx)

    objective = energy

    def _hessian_factors(self):
        """``(Q, B1)``: ``qp.P = Q + B1 B1'`` (``L1 = B1 B1'``), for the structured solver."""
        return self.task.Q, self.scene.B1

    @property
    def eta_max(self) -> float:
        """``2 / (L + ||L1||)``: the supremum of admissible steps (def:energy_operator)."""
        return 2.0 / (self.L + self.norm_L1.value)


def build_consensus(scene, *, task: QuadraticTask | None = None) -> ConsensusProgram:
    """Build Theorem 1's program ``min L(x) + 1/2 x'L1 x  s.t.  Cx = tau``.

    Args:
        scene: the scene.
        task: the task energy; default ``1/2 ||x - x_hat||_W^2`` (``W = diag(edge_weights)``).

    Raises:
        ConnectivityError, ConstraintError: as :func:`build_projection`.
    """
    from solvers import QP

    scene.require_connected(program="build_consensus")
    task = task_for(scene, task)
    analysis = analyze_constraints(scene, program="build_consensus")
    P = sp.csc_array(task.Q + scene.L1)
    # L1 = B1 B1': P is PSD from Q's certificate and the recomputed difference, without the
    # general check's factorization or Lanczos (5 s of a 5.4 s build at 1e5 edges)
    qp = QP(P=P, q=task.c, A=scene.C, b=scene.tau, psd_factors=(task.Q, scene.B1))
    L, mu, _ = task.curvature()
    return ConsensusProgram(
        scene=scene, task=task, qp=qp, analysis=analysis, affine=AffineSet(scene, analysis),
        L=L, mu=mu,
    )


@dataclass(frozen=True, eq=False)
class IterationTrace:
    """The whole run of the projection-consensus iteration (eq:projection_consensus_op).

    Attributes:
        program: the :class:`ConsensusProgram` iterated.
        eta: the step used.
        L, mu: the task's smoothness and strong-convexity constants.
        norm_L1: ``||L1||_2`` (value, and whether computed exactly).
        iterates: ``(K+1, m)`` array ``x_0..x_K`` (``None`` if ``store_iterates=False``).
        energies: ``E(x_k)``; violations: ``||C x_k - tau||_2`` (``x_0`` need not be feasible).
        steps: ``||x_{k+1} - x_k||``; step_ratios: ``steps[k+1] / steps[k]``.
        errors: ``||x_k - x*||``; error_ratios: ``errors[k+1] / errors[k]`` (per-step contraction).
        fixed_point: ``x*``, the exact minimizer of the program (structured solve).
        exact_rate: the spectral radius of the iteration on ``ker C``, ``max |1 - eta lambda|``
            over the eigenvalues of ``N'(Q + L1)N`` (``N`` orthonormal basis of ``ker C``),
            computed densely for ``m <= 1500``, else ``None``.
        converged: ``steps[-1] <= rtol * (1 + ||x||)`` before ``max_iter``.
    """

    program: ConsensusProgram
    eta: float
    L: float
    mu: float
    norm_L1: Any
    x0: np.ndarray
    iterates: np.ndarray | None
    energies: np.ndarray
    violations: np.ndarray
    steps: np.ndarray
    step_ratios: np.ndarray
    errors: np.ndarray
    error_ratios: np.ndarray
    fixed_point: np.ndarray
    exact_rate: float | None
    converged: bool
    iterations: int
    details: dict = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        """The last iterate."""
        return self.details["last"]


def _exact_rate(program: ConsensusProgram, eta: float) -> float | None:
    m = program.scene.n_edges
    if m > 1500:
        return None
    import scipy.linalg as la

    C = program.scene.C.toarray()
    N = la.null_space(C) if C.shape[0] else np.eye(m)
    if N.shape[1] == 0:
        return 0.0
    H = N.T @ program.qp.P.toarray() @ N
    ev = np.linalg.eigvalsh((H + H.T) / 2)
    return float(np.max(np.abs(1.0 - eta * ev)))


def consensus_iteration(
    program_or_scene,
    *,
    eta: float | None = None,
    x0: np.ndarray | None = None,
    max_iter: int = 1000,
    rtol: float = 1e-10,
    store_iterates: bool | None = None,
    tol: float | None = None,
) -> IterationTrace:
    """Run ``x_{k+1} = P_C(x_k - eta(grad L(x_k) + L1 x_k))`` and return its whole trace.

    Args:
        program_or_scene: a :class:`ConsensusProgram` or a scene (default task).
        eta: the step; default ``1/(L + ||L1||)``; must lie in ``(0, 2/(L + ||L1||))``.
        x0: the start; default ``x_hat`` (alg:onn initializes from the observations).
        max_iter: iteration budget.
        rtol: stop when ``||x_{k+1} - x_k|| <= rtol (1 + ||x_{k+1}||)`` (a relative step; 0
            runs all ``max_iter`` steps).
        store_iterates: keep every iterate (``(K+1) x m`` floats); default: only when
            ``m (max_iter + 1) <= 10^7`` (80 MB).
        tol: deprecated name of ``rtol`` (0.1.x; warns).

    Raises:
        StepSizeError: ``eta`` outside ``(0, 2/(L + ||L1||))``.
    """
    from onnverify._internal.deprecation import renamed_keyword

    tol = renamed_keyword("consensus_iteration", "tol", tol, "rtol", rtol, 1e-10)
    program = program_or_scene if isinstance(program_or_scene, ConsensusProgram) else build_consensus(program_or_scene)
    scene = program.scene
    bound = program.eta_max
    if eta is None:
        eta = 1.0 / (program.L + program.norm_L1.value)
    if not (isinstance(eta, (int, float)) and math.isfinite(eta) and 0 < eta < bound):
        raise StepSizeError(
            f"eta: expected a step in (0, 2/(L + ||L1||)) = (0, {bound:.6g}) with L = "
            f"{program.L:.6g} and ||L1|| = {program.norm_L1.value:.6g}, got {eta!r}",
            field="eta", bound=bound,
        )
    if not isinstance(max_iter, int) or max_iter < 1:
        raise InvalidValueError(f"max_iter: expected an integer >= 1, got {max_iter!r}", field="max_iter")
    if not (isinstance(tol, (int, float)) and tol >= 0 and math.isfinite(tol)):
        raise InvalidValueError(f"rtol: expected a finite number >= 0, got {tol!r}", field="rtol")
    m = scene.n_edges
    x = np.array(scene.x_hat if x0 is None else x0, dtype=float)
    if x.shape != (m,) or not np.all(np.isfinite(x)):
        raise InvalidValueError(f"x0: expected {m} finite numbers, got shape {x.shape}", field="x0")
    if store_iterates is None:
        store_iterates = m * (max_iter + 1) <= 10_000_000
    project = program.affine.projector(None)
    solve = program.affine.minimizer(program.qp.P, program.qp.q)
    x_star, _ = solve(np.asarray(program.qp.q))
    B1, B1T = scene.B1, sp.csr_array(scene.B1.T)
    Q, c = program.task.Q, program.task.c
    C, tau = scene.C, scene.tau
    xs = [x.copy()] if store_iterates else None
    energies = [program.energy(x)]
    viol = [float(np.linalg.norm(C @ x - tau))]
    errors = [float(np.linalg.norm(x - x_star))]
    steps: list[float] = []
    converged = False
    for _ in range(max_iter):
        grad = Q @ x + c + B1 @ (B1T @ x)
        x_new, _ = project(x - eta * grad)
        step = float(np.linalg.norm(x_new - x))
        x = x_new
        steps.append(step)
        if store_iterates:
            xs.append(x.copy())
        energies.append(program.energy(x))
        viol.append(float(np.linalg.norm(C @ x - tau)))
        errors.append(float(np.linalg.norm(x - x_star)))
        if step <= tol * (1.0 + float(np.linalg.norm(x))):
            converged = True
            break
    steps_a = np.array(steps)
    errors_a = np.array(errors)
    with np.errstate(divide="ignore", invalid="ignore"):
        step_ratios = steps_a[1:] / steps_a[:-1]
        error_ratios = errors_a[1:] / errors_a[:-1]
    return IterationTrace(
        program=program, eta=float(eta), L=program.L, mu=program.mu, norm_L1=program.norm_L1,
        x0=np.array(scene.x_hat if x0 is None else x0, dtype=float),
        iterates=None if xs is None else np.array(xs), energies=np.array(energies),
        violations=np.array(viol), steps=steps_a, step_ratios=step_ratios, errors=errors_a,
        error_ratios=error_ratios, fixed_point=x_star, exact_rate=_exact_rate(program, float(eta)),
        converged=converged, iterations=len(steps), details={"last": x},
    )
