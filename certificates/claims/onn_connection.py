"""Theorem 2 (thm:gauge_uniqueness, eq:augmented_system, eq:perf_consistency) and the gauge
invariance of the connection energy (thm:gauge_invariance).

The connection program of a scene (onnverify.build_connection) has residual operator ``D``
(``(m d) x (n d)``: block row ``e = (i, j)`` is ``T_ij`` at node ``j`` and ``-I`` at node ``i``),
``L_conn = D' W D``, ``b = D' W r``, anchors ``A f = a``, and the KKT matrix
``K = [[L_conn, A'], [A, 0]]`` of eq:augmented_system. ``ker L_conn = ker D``, so
``dim ker L_conn = n d - rank D``; the layer computes it from the cycle holonomies and this
module re-checks it from the singular values of ``D`` (and exactly, for a refutation).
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

__all__ = ["ConnectionInput", "canonical_connection_scene"]


@dataclass(frozen=True, eq=False)
class ConnectionInput:
    """Theorem 2's input: a scene with transforms ``T_ij`` (identities when absent) and anchors,
    and optionally a gauge ``g`` (``(n, d, d)``), node variables ``f`` (``(n, d)``) and a
    perturbation ``delta_b`` (``(n d,)``) of the right-hand side ``b``."""

    scene: Any
    gauge: Any = None
    f: Any = None
    delta_b: Any = None

    def __post_init__(self) -> None:
        scene = common.check_scene(self.scene)
        n, d = scene.n_nodes, scene.state_dim
        if self.gauge is not None:
            g = np.array(self.gauge, dtype=float)
            if g.shape != (n, d, d) or not np.all(np.isfinite(g)):
                raise ClaimInputError(f"gauge: expected finite shape ({n}, {d}, {d}), got {g.shape}", field="gauge")
            object.__setattr__(self, "gauge", g)
        if self.f is not None:
            f = np.array(self.f, dtype=float)
            if f.size != n * d or not np.all(np.isfinite(f)):
                raise ClaimInputError(f"f: expected {n * d} finite numbers, got shape {f.shape}", field="f")
            object.__setattr__(self, "f", f.reshape(n, d))
        if self.delta_b is not None:
            object.__setattr__(self, "delta_b", common.as_vector(self.delta_b, "delta_b", n * d))


class _Analysis:
    def __init__(self, inp: ConnectionInput) -> None:
        self.inp = inp
        scene = inp.scene
        self.n, self.d = scene.n_nodes, scene.state_dim
        self.N = self.n * self.d
        common.check_size(self.N + scene.anchors[0].shape[0], "scene (n d + anchor rows)")
        self.connected = bool(scene.is_connected)
        self.A = common.dense(scene.anchors[0]).reshape(-1, self.N)
        self.a = np.asarray(scene.anchors[1], dtype=float)

    @cached_property
    def program(self) -> Any:
        from onnverify.programs.connection import build_connection

        return build_connection(self.inp.scene, check_anchors=False)

    @cached_property
    def diagnostics(self) -> Any:
        return self.program.diagnostics()

    @cached_property
    def D(self) -> np.ndarray:
        return common.dense(self.program.D)

    @cached_property
    def L_conn(self) -> np.ndarray:
        return common.dense(self.program.L_conn)

    @cached_property
    def K(self) -> np.ndarray:
        K = common.dense(self.program.kkt_matrix())
        return np.triu(K) + np.triu(K, 1).T  # exactly symmetric

    @cached_property
    def D_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.D)

    @cached_property
    def K_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.K)

    @cached_property
    def A_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.A)

    def connected_assumption(self) -> Assumption:
        scene = self.inp.scene
        return Assumption("graph_connected", "the graph G is connected", self.connected,
                          f"{scene.n_components} component(s)", None)

    def anchor_assumption(self) -> Assumption:
        r = self.A.shape[0]
        rank = self.A_rank["rank"]
        ok = rank == r and r >= self.d and self.A_rank["clear"]
        return Assumption("anchors_full_row_rank", "A in R^{r x dn} has full row rank r >= d",
                          ok if self.A_rank["clear"] else None, f"rank(A) = {rank}, r = {r}, d = {self.d}",
                          float(min(rank - r, r - self.d)))

    def kernel_quantities(self) -> list[Quantity]:
        diag = self.diagnostics
        return [
            Quantity("d", float(self.d), "1", "state dimension"),
            Quantity("kernel_dim_holonomy", float(diag.kernel_dim), "1",
                     "dim ker L_conn from the cycle holonomies (onnverify connection diagnostics)"),
            Quantity("kernel_dim_svd", float(self.N - self.D_rank["rank"]), "1", "n d - rank(D), singular values"),
            Quantity("max_holonomy_defect", float(np.max(diag.holonomy_defects)) if diag.holonomy_defects.size
                     else 0.0, "1", "max over fundamental cycles of ||H_c - I||_F"),
            Quantity("n_cycles", float(diag.holonomies.shape[0]), "1", "fundamental cycles"),
        ]


def _analysis(inp: Any) -> _Analysis:
    if not isinstance(inp, ConnectionInput):
        raise ClaimInputError(f"input: expected a ConnectionInput, got {type(inp).__name__}", field="input")
    return _Analysis(inp)


def canonical_connection_scene(*, angle_deg: float = 90.0) -> Any:
    """Three sensors in a triangle with planar rotations (d = 2): edges a->b and b->c rotate by
    0, edge a->c by ``angle_deg``, so the cycle's holonomy is a rotation by ``angle_deg``
    (trivial only for multiples of 360). Node a is anchored; offsets make Phi > 0."""
    from onnverify.scene import Scene

    t = math.radians(angle_deg)
    rot = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
    eye = [[1.0, 0.0], [0.0, 1.0]]
    return Scene(
        node_ids=("s1", "s2", "s3"),
        edges=[("s1", "s2"), ("s2", "s3"), ("s1", "s3")],
        states=[[0.0, 0.0], [1.0, 0.5], [0.5, 1.0]],
        transforms=[eye, eye, rot],
        offsets=[[1.0, 0.0], [0.0, 1.0], [0.5, -0.5]],
        name="T2 canonical triangle",
    )


def sp_csr(A: np.ndarray) -> Any:
    import scipy.sparse as sp

    return sp.csr_array(A)


def connection_inputs() -> Any:
    """Hypothesis strategy: small connected scenes with d = 2 rotation transforms, random offsets,
    weights 1 or 0.05, anchors pinning node 0 or tying node 0 to node 1 (full row rank, but
    blind to a trivial-holonomy kernel), and a random gauge and f."""
    from hypothesis import strategies as st

    @st.composite
    def build(draw: Any) -> ConnectionInput:
        from onnverify.scene import Scene

        n = draw(st.integers(3, 5))
        ids = [f"v{i}" for i in range(n)]
        edges = [(ids[i], ids[i + 1]) for i in range(n - 1)]
        pairs = [(i, j) for i in range(n) for j in range(i + 2, n)]
        extra = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=2)) if pairs else []
        edges += [(ids[i], ids[j]) for i, j in extra]
        m = len(edges)
        angles = draw(st.lists(st.sampled_from([0.0, 0.0, 0.0, 30.0, 90.0, 180.0]), min_size=m, max_size=m))
        # Rounded so that multiples of 90 degrees are exact (a trivial holonomy is then exactly I).
        c_s = [(round(math.cos(math.radians(a)), 12), round(math.sin(math.radians(a)), 12)) for a in angles]
        T = [[[c, -s], [s, c]] for c, s in c_s]
        num = st.floats(-2, 2, allow_nan=False, width=32)
        offsets = draw(st.lists(st.lists(num, min_size=2, max_size=2), min_size=m, max_size=m))
        weight = draw(st.sampled_from([1.0, 1.0, 0.05]))
        anchors = None
        if draw(st.booleans()):
            # f_0 - f_1 = 0: full row rank d, and it annihilates ker L_conn when the holonomy is trivial.
            A = np.zeros((2, 2 * n))
            A[:, :2], A[:, 2:4] = weight * np.eye(2), -weight * np.eye(2)
            anchors = (sp_csr(A), np.zeros(2))
        else:
            A = np.zeros((2, 2 * n))
            A[:, :2] = weight * np.eye(2)
            anchors = (sp_csr(A), np.zeros(2))
        scene = Scene(node_ids=ids, edges=edges, transforms=T, offsets=offsets, edge_weights=[weight] * m,
                      anchors=anchors)
        g = draw(st.lists(st.lists(st.lists(st.floats(-2, 2, width=32), min_size=2, max_size=2),
                                   min_size=2, max_size=2), min_size=n, max_size=n))
        g = [np.array(gi) + 3 * np.eye(2) for gi in g]  # diagonally dominant: invertible
        f = draw(st.lists(st.lists(num, min_size=2, max_size=2), min_size=n, max_size=n))
        return ConnectionInput(scene, gauge=np.array(g), f=np.array(f))

    return build()


class _T2Base(Claim):
    input_kind = "connection"
    units = "1"
    source = "thm:gauge_uniqueness"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ConnectionInput):
            raise TypeError(f"expected a ConnectionInput, got {type(input).__name__}")
        as_list = lambda v: None if v is None else np.asarray(v, dtype=float).tolist()  # noqa: E731
        return {"scene": common.encode_scene(input.scene), "gauge": as_list(input.gauge), "f": as_list(input.f),
                "delta_b": as_list(input.delta_b)}

    def decode(self, data: Mapping[str, Any]) -> ConnectionInput:
        return ConnectionInput(common.decode_scene(data["scene"]), gauge=data.get("gauge"), f=data.get("f"),
                               delta_b=data.get("delta_b"))

    def from_user(self, scene: Any = None, design: Any = None) -> ConnectionInput | None:
        if scene is None or getattr(scene, "n_edges", 0) == 0:
            return None
        return ConnectionInput(scene)

    def canonical_input(self) -> ConnectionInput:
        return ConnectionInput(canonical_connection_scene())

    def strategy(self) -> Any:
        return connection_inputs()


# ---------------------------------------------------------------------------- T2.kernel_dim


@certificates.register
class KernelDim(_T2Base):
    id = "T2.kernel_dim"
    statement = "For a connected graph, dim ker L_conn = d (each component contributes d gauge degrees of freedom)."
    reading = ("dim ker L_conn = n d - rank(D) == d, computed for the given transforms: from the cycle holonomies "
               "(the layer: on a connected graph with invertible T_ij, ker L_conn = {f_root in the common fixed space "
               "of every holonomy H_c}, so the dimension is d exactly when every holonomy is the identity) and "
               "re-checked from the singular values of D (they must agree, with a clear rank gap). A refutation is "
               "confirmed by the exact rank of D over the rationals.")
    assumption_statements = ("G is connected",)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = _analysis(input)
        assumptions = [an.connected_assumption()]
        if not an.connected:
            return Evidence(decide(measured=None, bound=float(an.d), sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), float(an.d), None, (), tuple(assumptions))
        diag = an.diagnostics
        k_svd = an.N - an.D_rank["rank"]
        agree = k_svd == diag.kernel_dim
        record = common.rank_record("rank of D (dim ker L_conn = n d - rank D)", an.D_rank)
        check = common.own_record("holonomy kernel vs singular values of D", "onnverify connection diagnostics",
                                  accurate=agree, residuals={"holonomy": float(diag.kernel_dim), "svd": float(k_svd)})
        measured = float(diag.kernel_dim)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import rank, recheck_violation

            return recheck_violation(lambda: (an.N - rank(an.D), an.d), sense="==")()

        decision = decide(measured=measured, bound=float(an.d), sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record, check], recheck=recheck)
        return Evidence(decision, float(an.d), measured, tuple(an.kernel_quantities()), tuple(assumptions),
                        (record, check))


# ---------------------------------------------------------------------------- T2.unique


@certificates.register
class Unique(_T2Base):
    id = "T2.unique"
    source = "thm:gauge_uniqueness, eq:augmented_system"
    statement = ("If G is connected and A (r x dn) has full row rank r >= d, the KKT matrix "
                 "[[L_conn, A'], [A, 0]] is invertible (unique f* for every b).")
    reading = ("Under the stated assumptions, nullity(K) == 0 for K = [[L_conn, A'], [A, 0]] (numerical rank from "
               "the singular values with a clear gap; exact rank over the rationals for a refutation). The true "
               "condition is ker L_conn ∩ ker A = {0} with A of full row rank; full row rank with r >= d does not "
               "imply it (A may anchor directions outside ker L_conn).")
    assumption_statements = ("G is connected", "A has full row rank r >= d")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = _analysis(input)
        assumptions = [an.connected_assumption(), an.anchor_assumption()]
        if not an.connected:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        diag = an.diagnostics
        info = an.K_rank
        nullity = float(an.K.shape[0] - info["rank"])
        s = info["sigma"]
        quantities = an.kernel_quantities() + [
            Quantity("kkt_nullity", nullity, "1", "dim ker K (numerical)"),
            Quantity("kkt_sigma_min", float(s[-1]) if s.size else None, "1", "smallest singular value of K"),
            Quantity("kkt_condition", float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf, "1",
                     "sigma_max(K)/sigma_min(K)"),
            Quantity("kkt_condition_layer", float(diag.kkt_condition), "1", "the layer's KKT condition number"),
            Quantity("gauge_fixed_layer", 1.0 if diag.gauge_fixed else 0.0, "1",
                     "1 iff ker L_conn ∩ ker A = {0} (layer diagnostics)"),
            Quantity("lambda_min_Lconn_plus_AtA", float(diag.lambda_min), "1", "lambda_min(L_conn + A'A)"),
            Quantity("anchor_rank", float(an.A_rank["rank"]), "1", "rank(A)"),
        ]
        record = common.rank_record("rank of the KKT matrix", info)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import rank, recheck_violation

            return recheck_violation(lambda: (an.K.shape[0] - rank(an.K), 0), sense="==")()

        decision = decide(measured=nullity, bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck)
        return Evidence(decision, 0.0, nullity, tuple(quantities), tuple(assumptions), (record,))


# ---------------------------------------------------------------------------- T2.sensitivity


@certificates.register
class Sensitivity(_T2Base):
    id = "T2.sensitivity"
    source = "eq:perf_consistency, eq:augmented_system"
    for_all = True
    statement = "||f - f*|| <= kappa ||b - b*||, kappa the condition number of the augmented system."
    reading = ("With the anchors a fixed and f(b) the CCL solution for right-hand side b, "
               "sup_{db} ||f(b* + db) - f(b*)|| / ||db|| = ||(K^-1)_ff||_2 (the top-left block of K^-1). The "
               "certificate solves the program at b* (the scene's b = D'Wr) and at b* + db through solvers with the "
               "chosen backend, db along the worst direction (top singular vector of (K^-1)_ff, size 1e-3 max(1, "
               "||b*||)) unless the input gives one, and compares the ratio with kappa = sigma_max(K)/sigma_min(K). "
               "The bound is not scale invariant: scaling weights and anchors by s leaves kappa unchanged and "
               "multiplies the ratio by 1/s, so it fails once sigma_max(K) < 1. The scale-free form is the "
               "relative bound ||df||/||f|| <= kappa ||db||/||b||.")
    assumption_statements = ("G is connected", "A has full row rank r >= d", "K is invertible")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import solvers

        an = _analysis(input)
        assumptions = [an.connected_assumption(), an.anchor_assumption()]
        if not an.connected:
            return Evidence(decide(measured=None, bound=None, sense="<=", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), None, None, (), tuple(assumptions))
        info = an.K_rank
        invertible = info["rank"] == an.K.shape[0]
        assumptions.append(Assumption("kkt_invertible", "K = [[L_conn, A'], [A, 0]] is invertible",
                                      invertible if info["clear"] else None,
                                      f"rank(K) = {info['rank']} of {an.K.shape[0]}", None))
        s = info["sigma"]
        kappa = float(s[0] / s[-1]) if invertible else math.inf
        record_rank = common.rank_record("rank of the KKT matrix", info)
        if not invertible:
            decision = decide(measured=None, bound=kappa, sense="<=", band=0.0, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record_rank])
            return Evidence(decision, None, None, (), tuple(assumptions), (record_rank,))
        Kinv = np.linalg.inv(an.K)
        block = Kinv[: an.N, : an.N]
        U, sv, Vt = np.linalg.svd(block)
        gain = float(sv[0])
        b0 = np.asarray(an.program.b, dtype=float)
        if input.delta_b is not None:
            db = np.asarray(input.delta_b, dtype=float)
        else:
            db = 1e-3 * max(1.0, float(np.linalg.norm(b0))) * Vt[0]
        qp0 = an.program.qp
        stol = common.solver_tolerance(tolerance)
        sol0 = solvers.solve(qp0, backend=backend, tolerance=stol)
        sol1 = solvers.solve(qp0.with_vectors(q=-(b0 + db)), backend=backend, tolerance=stol)
        records = [record_rank, SolveRecord.from_solution("CCL at b*", sol0, tolerance=stol),
                   SolveRecord.from_solution("CCL at b* + db", sol1, tolerance=stol)]
        measured = None
        if sol0.x is not None and sol1.x is not None and np.linalg.norm(db) > 0:
            measured = float(np.linalg.norm(np.asarray(sol1.x) - np.asarray(sol0.x)) / np.linalg.norm(db))
        f0 = None if sol0.x is None else np.asarray(sol0.x)
        quantities = [
            Quantity("kappa", kappa, "1", "sigma_max(K)/sigma_min(K), 2-norm"),
            Quantity("sigma_max_K", float(s[0]), "1", ""),
            Quantity("sigma_min_K", float(s[-1]), "1", ""),
            Quantity("worst_gain", gain, "1", "||(K^-1)_ff||_2 = sup ||df||/||db||"),
            Quantity("measured_gain", measured, "1", "||f(b*+db) - f(b*)|| / ||db|| from the two solves"),
            Quantity("norm_db", float(np.linalg.norm(db)), "1", "||db||"),
        ]
        z0 = None if sol0.x is None or sol0.y is None else np.concatenate([np.asarray(sol0.x), np.asarray(sol0.y)])
        z1 = None if sol1.x is None or sol1.y is None else np.concatenate([np.asarray(sol1.x), np.asarray(sol1.y)])
        rel_lhs = None if z0 is None or z1 is None or not np.linalg.norm(z0) else float(
            np.linalg.norm(z1 - z0) / np.linalg.norm(z0))
        rel_rhs = kappa * float(np.linalg.norm(db)) / max(float(np.linalg.norm(np.concatenate([b0, an.a]))), 1e-300)
        quantities += [
            Quantity("relative_change", rel_lhs, "1", "||dz|| / ||z*||, z = (f, lambda) (the scale-free form)"),
            Quantity("relative_bound", rel_rhs, "1", "kappa ||db|| / ||(b*, a)||"),
        ]
        # Each solve's f is accurate to about tol * kappa * max(1, ||f*||); the measured gain divides the
        # difference of two such solves by ||db||.
        norm_db = max(float(np.linalg.norm(db)), 1e-300)
        solve_error = 2 * tolerance_value(tolerance) * kappa * max(1.0, 0.0 if f0 is None else float(np.linalg.norm(f0)))
        band = band_for(tolerance, kappa, gain) * 10 + 10 * solve_error / norm_db

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, solve, to_fractions

            def compute() -> tuple[Any, Any]:
                if not common.exact_allowed(an.K.shape[0]):
                    from certificates.errors import ExactArithmeticError

                    raise ExactArithmeticError("K: too large for an exact recheck", field="K")
                rhs = np.concatenate([db, np.zeros(an.K.shape[0] - an.N)])
                dx = solve(to_fractions(an.K), to_fractions(rhs))[: an.N]
                dbf = common.frac_vec(db)
                ratio_sq = common.frac_dot(dx, dx) / common.frac_dot(dbf, dbf)
                # sigma(K)^2 are the eigenvalues of K'K: certified outer bounds give kappa^2 <= hi/lo.
                (lo_min, _), (_, hi_max) = common.exact_extreme_eigs(common.fmat_mul(an.K.T, an.K))
                if lo_min <= 0:
                    from certificates.errors import ExactArithmeticError

                    raise ExactArithmeticError("K: smallest singular value not certified > 0", field="K")
                return ratio_sq, hi_max / lo_min

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=kappa, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck)
        return Evidence(decision, kappa, measured, tuple(quantities), tuple(assumptions), tuple(records))


# ---------------------------------------------------------------------------- T2.gauge_invariance


def _default_f(n: int, d: int) -> np.ndarray:
    return np.random.default_rng(0).standard_normal((n, d))


def _default_gauge(n: int, d: int) -> np.ndarray:
    """A fixed general invertible gauge: g_i = I + 0.5 (upper-triangular ones), scaled by 1 + i/4."""
    base = np.eye(d) + 0.5 * np.triu(np.ones((d, d)), 1)
    return np.array([(1.0 + 0.25 * i) * base for i in range(n)])


@certificates.register
class GaugeInvariance(_T2Base):
    id = "T2.gauge_invariance"
    source = "thm:gauge_invariance, def:gauge_group"
    for_all = True
    statement = "Phi(g.f) = Phi(f) for every gauge g: V -> GL(d), acting by f_i -> g_i f_i, T_ij -> g_i T_ij g_j^-1."
    reading = ("measured |Phi_g(g.f) - Phi(f)| / max(1, Phi(f)) == 0, where Phi_g is the connection energy of the "
               "gauged scene (T_ij -> g_i T_ij g_j^-1, r_ij -> g_i r_ij, onnverify apply_gauge). Phi_g(g.f) = 1/2 sum "
               "w_ij ||g_i (T_ij f_j - f_i - r_ij)||^2, so equality holds for orthogonal g_i (the proof's "
               "||g_i|| = 1) and fails in general for g in GL(d); then sigma_min(g)^2 Phi <= Phi_g <= "
               "sigma_max(g)^2 Phi. Default g: a fixed non-orthogonal gauge; default f: a fixed pseudo-random f "
               "(seed 0). A refutation is confirmed in exact rational arithmetic.")
    assumption_statements = ("every g_i is invertible",)

    def canonical_input(self) -> ConnectionInput:
        scene = canonical_connection_scene()
        return ConnectionInput(scene, gauge=_default_gauge(scene.n_nodes, scene.state_dim))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.programs.connection import apply_gauge, build_connection

        an = _analysis(input)
        n, d = an.n, an.d
        g = input.gauge if input.gauge is not None else _default_gauge(n, d)
        f = input.f if input.f is not None else _default_f(n, d)
        sig = np.array([np.linalg.svd(gi, compute_uv=False) for gi in g])
        invertible = bool(np.all(sig[:, -1] > 1e-12 * np.maximum(1.0, sig[:, 0])))
        assumptions = [Assumption("gauge_invertible", "every g_i is in GL(d)", invertible,
                                  f"min_i sigma_min(g_i) = {float(sig[:, -1].min()):.3g}", float(sig[:, -1].min()))]
        if not invertible or not an.connected:
            assumptions.append(an.connected_assumption())
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        phi = an.program.objective(f)
        scene_g, f_g = apply_gauge(input.scene, g, f)
        phi_g = build_connection(scene_g, check_anchors=False).objective(f_g)
        scale = max(1.0, abs(phi))
        measured = abs(phi_g - phi) / scale
        defect = float(max(np.linalg.norm(gi.T @ gi - np.eye(d)) for gi in g))
        quantities = [
            Quantity("Phi_f", phi, "1", "Phi(f)"),
            Quantity("Phi_g_gf", phi_g, "1", "Phi_g(g.f)"),
            Quantity("orthogonality_defect", defect, "1", "max_i ||g_i'g_i - I||_F"),
            Quantity("lower_bound", float(sig[:, -1].min() ** 2 * phi), "1", "min_i sigma_min(g_i)^2 Phi(f)"),
            Quantity("upper_bound", float(sig[:, 0].max() ** 2 * phi), "1", "max_i sigma_max(g_i)^2 Phi(f)"),
        ]
        band = band_for(tolerance, 1.0)
        scene = input.scene

        def recheck() -> tuple[bool | None, Rigor]:
            from fractions import Fraction

            from certificates.exact import inverse, recheck_violation, to_fractions

            def compute() -> tuple[Any, Any]:
                T = to_fractions(scene.transforms_or_identity)
                r = to_fractions(scene.offsets_or_zero)
                w = to_fractions(scene.edge_weights)
                gf = to_fractions(g)
                ff = to_fractions(f)
                ginv = [inverse(gf[j]) for j in range(n)]
                total, total_g = Fraction(0), Fraction(0)
                for e, (i, j) in enumerate(np.asarray(scene.edges)):
                    res = T[e] @ ff[j] - ff[i] - r[e]
                    total += w[e] * common.frac_dot(res, res)
                    Tg = gf[i] @ T[e] @ ginv[j]
                    res_g = Tg @ (gf[j] @ ff[j]) - gf[i] @ ff[i] - gf[i] @ r[e]
                    total_g += w[e] * common.frac_dot(res_g, res_g)
                phi_e, phi_ge = total / 2, total_g / 2
                return abs(phi_ge - phi_e), to_fractions(band) * max(Fraction(1), abs(phi_e))

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions))


@certificates.register
class SensitivityCorrected(Sensitivity):
    id = "T2.sensitivity.corrected"
    statement = ("Corrected T2.sensitivity (scale-free): ||z - z*|| / ||z*|| <= kappa(K) ||b - b*|| / ||(b*, a)||, "
                 "z = (f, lambda) the KKT solution of eq:augmented_system.")
    reading = ("The standard relative perturbation bound for K z = (b, a) with only b perturbed, measured from the "
               "same two solves as T2.sensitivity (db along the worst direction of (K^-1)_ff).")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        values = {q.name: q.value for q in evidence.quantities}
        measured, bound = values.get("relative_change"), values.get("relative_bound")
        band = band_for(tolerance, bound if bound is not None and math.isfinite(bound) else 1.0) * 10
        decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=evidence.assumptions, solutions=evidence.solutions)
        return dataclasses.replace(evidence, decision=decision, bound=bound, measured=measured)
