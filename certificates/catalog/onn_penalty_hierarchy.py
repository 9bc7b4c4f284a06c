"""Theorem 5 (thm:exact_penalty, def:constraint_violation, eq:penalty_function) and Theorem 6
(thm:hierarchical_optimization, def:pareto_hierarchy, eq:hierarchical_continuity,
eq:onn_hierarchical).

Theorem 5 on a scene: ``L(x) = 1/2 ||x - x_hat||_W^2`` (strongly convex), ``v(x) = ||Cx - tau||_2``,
``E_rho = L + rho v``. For linear constraints with full row rank (LICQ) the tight threshold is
``rho* = ||lambda*||_2`` (the dual norm of the multiplier of ``min_{Cx=tau} L``): for
``rho > rho*`` the unique minimizer of ``E_rho`` is the constrained one, for ``rho < rho*`` it is
infeasible. Penalty problems are solved by onnverify.build_penalty (exact dual root, or cvxpy).

Theorem 6 on least-squares levels ``L_k = 1/2 ||A_k x - b_k||^2`` over ``S_0 = {E x = e}``: the
directions left after level ``k`` are ``ker E ∩ ker A_1 ∩ ... ∩ ker A_k`` (each level's optimal
residual ``A_k x`` is unique), so the lexicographic solution is unique iff that intersection is
``{0}``. Levels are solved by onnverify.build_hierarchy.

The code lives in one module per theorem: :mod:`certificates.catalog.onn_penalty` (T5.exact_penalty,
T5.infeasible) and :mod:`certificates.catalog.onn_hierarchy` (T6.hierarchy, T6.continuity). This
module keeps the import path ``certificates.catalog.onn_penalty_hierarchy`` of their inputs
working; it registers no claim.
"""

from __future__ import annotations

from certificates.catalog.onn_hierarchy import HierarchyInput, exact_lexicographic, rank_change_hierarchy
from certificates.catalog.onn_penalty import PenaltyInput, inconsistent_scene

__all__ = ["HierarchyInput", "PenaltyInput", "exact_lexicographic", "inconsistent_scene", "rank_change_hierarchy"]
