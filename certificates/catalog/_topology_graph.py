"""Neck surgery (thm:neck_surgery); the Forman-Ricci claims live in ``topology_forman``, spectral
stability in ``topology_spectral``.
Registered through certificates.catalog.topology."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence, band_for
from certificates.catalog import _topology_common as tc
from certificates.catalog._topology_inputs import SurgeryInput
from certificates.catalog.topology_spectral import exact_laplacian, fmpq_matrix
from certificates.core import Decision, FreeConstant, LiteralAssumption, Quantity, Rigor, Verdict, decide


# ------------------------------------------------------------------ NS.surgery


def _persistent_cycles(edges: np.ndarray, states: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int,
                       inp: SurgeryInput) -> tuple[int, np.ndarray, Any]:
    from onnverify.topology import diagrams, edge_filtration

    f = edge_filtration(edges, states, alpha=inp.alpha, beta=inp.beta, edge_weight=we, node_weight=wv, n_nodes=n)
    dg = diagrams(f, complex="clique", max_dim=1)
    pers = dg[1][:, 1] - dg[1][:, 0]
    return int(np.sum(pers >= inp.eps_neck)), pers, (f, dg)


_ORDER = {Verdict.REFUTED: 0, Verdict.INCONCLUSIVE: 1, Verdict.HOLDS: 2}

#: Above this many nodes the lambda_2 recheck of NS.surgery is the sparse one
#: (:func:`lambda2_above_sparse`, :func:`lambda2_at_most_sparse`): the dense rational test builds
#: ``n^2`` rationals and an ``n x n`` ball product (``O(n^3)``; 0.2 s at ``n = 100``, minutes at
#: ``n = 1,000``, 2 GB of rationals at ``n = 3,249``).
EXACT_LAMBDA_MAX = 400


def _incidence(edges: np.ndarray, n: int) -> Any:
    """The signed ``m x n`` incidence matrix ``B`` (``+1`` at the tail, ``-1`` at the head), so that
    the weighted Laplacian is ``L = B' diag(w) B``."""
    import scipy.sparse as sp

    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    m = e.shape[0]
    rows = np.repeat(np.arange(m), 2)
    vals = np.tile([1.0, -1.0], m)
    return sp.csr_array((vals, (rows, e.ravel())), shape=(m, n))


def lambda2_above_sparse(edges: np.ndarray, w: np.ndarray, n: int, t: float) -> bool:
    """Prove ``lambda_2(L) > t`` for the weighted Laplacian ``L = B' diag(w) B`` of a connected graph
    (``False``: not proved, never "proved false").

    With ``Q`` the ``n x (n-1)`` incidence of a spanning tree (columns ``e_i - e_parent(i)``),
    ``range(Q) = 1^perp`` when the graph is connected, so ``lambda_2 = min_{y != 0} y'Q'LQy / y'Q'Qy``
    and ``lambda_2 > t`` iff the sparse pencil ``Q'LQ - t Q'Q`` is positive definite, which
    :func:`certificates._internal.spectral_bounds.certify_positive_definite` proves (a certified
    sparse ``LDL'`` on the exact float entries of the factors ``Q, B, w``). ``O(nnz)`` memory."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order

    from certificates._internal.spectral_bounds import SparseOperator, certify_positive_definite

    if n < 2:
        return False
    B = _incidence(edges, n)
    adj = sp.csr_array(abs(B).T @ abs(B))
    order, pred = breadth_first_order(adj, 0, directed=False, return_predecessors=True)
    if order.size != n:
        return False  # disconnected: lambda_2 = 0
    child = np.array([i for i in range(n) if i != 0], dtype=np.int64)
    cols = np.arange(n - 1)
    Q = sp.csr_array((np.concatenate([np.ones(n - 1), -np.ones(n - 1)]),
                      (np.concatenate([child, pred[child]]), np.concatenate([cols, cols]))), shape=(n, n - 1))
    W = sp.diags_array(np.asarray(w, dtype=float))
    A = SparseOperator(((Q.T, B.T, W, B, Q),))
    G = SparseOperator(((Q.T, Q),))
    return bool(certify_positive_definite(A, shift=float(t), B=G).proved)


def lambda2_at_most_sparse(edges: np.ndarray, w: np.ndarray, n: int, t: float) -> bool:
    """Prove ``lambda_2(L) <= t`` exactly (``False``: not proved): a float Fiedler vector ``v``
    (shift-invert Lanczos), centred in rationals, with ``v'Lv <= t v'v`` in rationals; by
    Courant-Fischer ``lambda_2 = min_{v perp 1} v'Lv / v'v``. ``v'Lv = sum_e w_e (v_i - v_j)^2`` does
    not change under the centring, and ``||v - mean||^2 = sum v_i^2 - (sum v_i)^2 / n``: ``O(m)``
    rational operations on the exact binary64 entries."""
    import scipy.sparse.linalg as spla

    if n < 2:
        return False
    B = _incidence(edges, n)
    wf = np.asarray(w, dtype=float)
    L = (B.T @ (wf[:, None] * B)).tocsc() if B.shape[0] else None
    if L is None:
        v = np.arange(n, dtype=float)  # no edges: lambda_2 = 0
    else:
        scale = max(float(abs(L.diagonal()).max(initial=0.0)), 1.0)
        try:
            vals, vecs = spla.eigsh(L, k=2, sigma=-1e-3 * scale, which="LM", tol=1e-10)
        except (RuntimeError, ValueError, spla.ArpackError):
            return False
        v = vecs[:, int(np.argmax(vals))]
    q = [Fraction(float(x)) for x in v]
    total, sq = sum(q, Fraction(0)), sum((x * x for x in q), Fraction(0))
    norm2 = sq - total * total / n
    if norm2 <= 0:
        return False
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    quad = sum((Fraction(float(we)) * (q[i] - q[j]) ** 2 for (i, j), we in zip(e.tolist(), wf.tolist())),
               Fraction(0))
    return bool(quad <= Fraction(float(t)) * norm2)


def _interval_definiteness(M: Any) -> bool | None:
    """Decide positive definiteness of the rational symmetric ``M`` (a ``flint.fmpq_mat``) from a
    floating-point eigen/Cholesky decomposition checked in exact or interval arithmetic, or
    ``None`` when that check is not conclusive.

    * Definite: with ``s = lambda_min / 2`` (float estimate) and ``L`` the float Cholesky factor of
      ``M - s I``, the residual ``E = M - s I - L L'`` is enclosed in ball arithmetic (arb, 128 bits,
      the entries of ``M`` enclosed, ``L`` and ``s`` exact binary64 numbers); ``M = L L' + s I + E``
      is positive definite when ``||E||_2 <= ||E||_F < s``, checked on the upper bound of the ball.
    * Not definite: the float eigenvector ``v`` of the smallest eigenvalue, taken exactly as a
      rational vector, has ``v' M v <= 0`` in rationals.
    """
    import flint

    n = M.nrows()
    F = np.array([[float(M[i, j]) for j in range(n)] for i in range(n)])
    if not np.all(np.isfinite(F)):
        return None
    F = (F + F.T) / 2
    w, V = np.linalg.eigh(F)
    if w[0] > 0:
        s = float(w[0]) / 2
        try:
            L = np.linalg.cholesky(F - s * np.eye(n))
        except np.linalg.LinAlgError:
            return None
        with flint.ctx.workprec(128):
            La = flint.arb_mat(L.tolist())
            E = flint.arb_mat(M) - La * La.transpose() - flint.arb_mat(np.diag(np.full(n, s)).tolist())
            fro2 = (E * E.transpose()).trace()  # ||E||_F^2, enclosed
            if fro2 < flint.arb(s) ** 2:
                return True
        return None
    v = [flint.fmpq(*Fraction(float(x)).as_integer_ratio()) for x in V[:, 0]]
    vq = flint.fmpq_mat(n, 1, v)
    if (vq.transpose() * M * vq)[0, 0] <= 0:
        return False
    return None


def is_positive_definite(rows: Any) -> bool:
    """Exactly, for a rational symmetric matrix (rows of :class:`~fractions.Fraction`, or a
    ``flint.fmpq_mat``).

    First a floating-point decomposition certified in ball arithmetic either way
    (:func:`_interval_definiteness`: O(n^3) doubles plus one n x n arb product), then, when the
    smallest eigenvalue is too close to 0 for it, the characteristic polynomial (python-flint,
    exact): it is real-rooted, so by Descartes' rule its roots are all positive iff its
    coefficients strictly alternate in sign (no zero coefficient). Both are exact decisions."""
    import flint

    from certificates.catalog.topology_spectral import fmpq_matrix

    M = rows if isinstance(rows, flint.fmpq_mat) else fmpq_matrix(rows)
    if M.nrows() == 0:
        return True
    quick = _interval_definiteness(M)
    if quick is not None:
        return quick
    coeffs = M.charpoly().coeffs()  # constant term first, monic
    n = len(coeffs) - 1
    return all(c != 0 and (c > 0) == ((n - k) % 2 == 0) for k, c in enumerate(coeffs))


NS_LITERALS = (
    LiteralAssumption("eps_neck_positive", "a threshold eps_neck > 0", "alg:neck_surgery (REQUIRE)"),
    LiteralAssumption("positive_weights", "w(v_i) and w(e_ij) are positive weights (the Ric_F of Phase 2)",
                      "eq:forman_ricci (line 193)"),
    LiteralAssumption("weight_update", "Phase 3 updates the edge weights to minimize curvature variance",
                      "alg:neck_surgery (Phase 3)"),
)


@certificates.register
class NSSurgery(tc.TopologyClaim):
    id = "NS.surgery"
    source = "thm:neck_surgery, alg:neck_surgery"
    statement = ("neck surgery terminates and (1) does not increase L_ricci-internal, (2) does not decrease "
                 "lambda_2, (3) keeps every cycle with pers >= eps_neck")
    reading = ("onnverify.topology.neck_surgery with its documented choices (clique complex to dimension 2, one "
               "highest-|Ric| edge cut per validated cycle, E_new empty, optional L-BFGS-B re-weighting). "
               "(1) L_ri(G') <= L_ri(G); (2) lambda_2 of the weighted Laplacian of G' >= that of G; (3) the number "
               "of H1 bars of the clique complex with persistence >= eps_neck (infinite ones included) does not "
               "drop. Each is decided separately; the certificate's verdict is the worst of the three (REFUTED > "
               "INCONCLUSIVE > HOLDS), and its numbers are those of that property. Termination is by "
               "construction (one pass over finitely many bars).")
    input_kind = "surgery"
    units = "see property"
    for_all = True
    input_cls = SurgeryInput
    literal_assumptions = NS_LITERALS
    search_space = ("connected graphs of 4-8 nodes with up to 12 extra edges, random positive weights and states, "
                    "beta = 0.2, eps_neck in [0.1, 2]; half of them on a grid (states in {-1, 0, 1}, weights in "
                    "{1, 2, 3, 4}, eps_neck a multiple of 1/2), where ties in f_t and in the weights occur")
    cut_only = False  # NS.surgery.cut_only: Phase 3 without its weight update

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from onnverify.topology import algebraic_connectivity, neck_surgery

        inp = tc.expect_input(input, SurgeryInput)
        n = inp.n_nodes
        we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
        wv = np.ones(n) if inp.node_weight is None else inp.node_weight
        reweight = inp.reweight and not self.cut_only
        la_eps, la_pos, la_upd = NS_LITERALS
        positive = bool(np.all(we > 0) and np.all(wv > 0))
        literal = [tc.checked(la_eps, bool(inp.eps_neck > 0), f"eps_neck = {inp.eps_neck:g}"),
                   tc.checked(la_pos, positive, "every weight > 0" if positive else "a weight <= 0"),
                   tc.checked(la_upd, reweight, "L-BFGS-B on L_ricci-internal within [w/4, 4w] from the current weights"
                              if reweight else "no weight update (reweight=False): the reading NS.surgery.cut_only")]
        # the reading relaxes the weight update: reported, not required
        gate = literal[:2] if self.cut_only else literal
        if not all(a.holds for a in gate):
            decision = decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=gate)
            if not self.cut_only and literal[2].holds is False and all(a.holds for a in literal[:2]):
                decision = Decision(decision.verdict, decision.rigor, None, decision.reason + "; checked as the "
                                    "reading NS.surgery.cut_only")
            return Evidence(decision, None, None, (), tuple(literal))
        r = neck_surgery(inp.edges, inp.states, eps_neck=inp.eps_neck, alpha=inp.alpha, beta=inp.beta,
                         edge_weight=we, node_weight=wv, n_nodes=n, reweight=reweight)
        lam_old = algebraic_connectivity(inp.edges, we, n_nodes=n)
        lam_new = algebraic_connectivity(r.edges, r.edge_weights, n_nodes=n)
        c_old, p_old, (f_old, d_old) = _persistent_cycles(inp.edges, inp.states, we, wv, n, inp)
        c_new, p_new, (f_new, d_new) = _persistent_cycles(r.edges, inp.states, r.edge_weights, wv, n, inp)
        quantities = [
            Quantity("L_ricci-internal before", r.loss_before, "curvature^2", ""),
            Quantity("L_ricci-internal after", r.loss_after, "curvature^2", ""),
            Quantity("lambda_2 before", lam_old, "weight", "algebraic connectivity"),
            Quantity("lambda_2 after", lam_new, "weight", ""),
            Quantity("persistent cycles before", float(c_old), "count", "H1 bars with pers >= eps_neck"),
            Quantity("persistent cycles after", float(c_new), "count", ""),
            Quantity("short-lived cycles", float(len(r.cycles)), "count", "0 < pers < eps_neck"),
            Quantity("validated", float(sum(c.validated for c in r.cycles)), "count", "phase 2"),
            Quantity("edges cut", float(len(r.removed)), "count", "phase 3"),
            Quantity("validation threshold", r.threshold, "curvature", "mean Ric + 2 std Ric"),
        ]

        def recheck_loss() -> tuple[bool | None, Rigor]:
            with flint.ctx.workprec(128):  # eq:forman_ricci edge by edge in balls
                def loss(edges: np.ndarray, w: np.ndarray) -> Any:
                    ric = tc.arb_forman(edges, w, wv, n)
                    mean = sum(ric, tc.arb_of(0.0)) / max(len(ric), 1)
                    return sum(((x - mean) ** 2 for x in ric), tc.arb_of(0.0))

                old, new = loss(inp.edges, we), loss(r.edges, r.edge_weights)
                if new > old:
                    return True, Rigor.EXACT
                return (False if new <= old else None), Rigor.EXACT

        def recheck_lambda() -> tuple[bool | None, Rigor]:
            # lambda_2(L) > t  <=>  L + (t + 1) 11'/n - t I is positive definite (the ones vector gets
            # eigenvalue 1, the others lambda_i - t); decided exactly for a rational t between the two.
            if n < 2:
                return None, Rigor.EXACT
            if n > EXACT_LAMBDA_MAX:
                # the sparse certified pencil test and a rational Fiedler vector (O(nnz), not n^2 rationals)
                # A recheck that was carried out and proved nothing does not confirm the violation
                # (False: INCONCLUSIVE), which is not "no recheck exists" (None: REFUTED at the float
                # rigor, core.decide); both tests only ever prove, never "prove false".
                t_f = (lam_new + lam_old) / 2
                if not lam_new < t_f < lam_old:
                    return False, Rigor.VERIFIED_FLOAT
                if lambda2_above_sparse(inp.edges, we, n, t_f) and lambda2_at_most_sparse(r.edges, r.edge_weights,
                                                                                          n, t_f):
                    return True, Rigor.VERIFIED_FLOAT  # lambda_2(G') <= t < lambda_2(G)
                return False, Rigor.VERIFIED_FLOAT
            t = (Fraction(lam_new) + Fraction(lam_old)) / 2

            def above(edges: np.ndarray, w: np.ndarray) -> bool:
                # the Laplacian rebuilt from the weights in rationals (rows sum to 0 exactly)
                lap = fmpq_matrix(exact_laplacian(edges, w, n))
                # L + (t + 1)/n 11' - t I, assembled in flint (not n^2 Fraction operations)
                c = (t + 1) / n
                shifted = lap + flint.fmpq_mat(n, n, [flint.fmpq(c.numerator, c.denominator)] * (n * n))
                for i in range(n):
                    shifted[i, i] -= flint.fmpq(t.numerator, t.denominator)
                return is_positive_definite(shifted)

            old_above = above(inp.edges, we)
            new_above = above(r.edges, r.edge_weights)
            if old_above and not new_above:
                return True, Rigor.EXACT  # lambda_2(G') <= t < lambda_2(G)
            return False, Rigor.EXACT  # the exact test at t does not confirm the float violation

        def recheck_cycles() -> tuple[bool | None, Rigor]:
            # Counts are robust when every bar's persistence is farther than twice the enclosure error of
            # the filtration values from eps_neck (each bar moves by at most that error in each coordinate).
            with flint.ctx.workprec(128):
                errs = []
                for f, edges, w in ((f_old, inp.edges, we), (f_new, r.edges, r.edge_weights)):
                    ric = tc.arb_forman(edges, w, wv, n)
                    errs.append(float(tc.max_error(f.values, tc.arb_filtration(edges, inp.states, ric, inp.alpha,
                                                                                inp.beta)).upper()))
            margin = min([abs(p - inp.eps_neck) for p in (*p_old, *p_new) if np.isfinite(p)] + [inp.eps_neck],
                         default=inp.eps_neck)
            robust = bool(margin > 2 * max(errs) * (1 + 1e-12))  # a numpy bool would read as "not possible"
            return robust, Rigor.VERIFIED_FLOAT  # a bar within the error of eps_neck: not confirmed

        plot = tc.diagram_plot("clique-complex diagrams before and after surgery", [("G", d_old), ("G'", d_new)])
        if not r.removed:
            decision = Decision(Verdict.HOLDS, Rigor.EXACT, 0.0, f"no validated neck ({len(r.cycles)} short-lived "
                                "cycles, none validated): G' = G, and the three properties hold with equality")
            return Evidence(decision, r.loss_before, r.loss_after, tuple(quantities), tuple(literal), units="curvature^2",
                            artifacts={"plots": [plot]})
        band_lam = band_for(tolerance, lam_old)
        lam_decision = decide(measured=lam_new, bound=lam_old, sense=">=", band=band_lam, rigor=Rigor.NUMERICAL,
                              recheck=recheck_lambda)
        constants: tuple[FreeConstant, ...] = ()
        if r.reweighted and lam_new > band_lam:
            # Ric_F(e) = w(v_i) + w(v_j) - sum w(v_i) sqrt(w(e)/w(e_k)) - ... is invariant under w -> c w, and so are
            # L_ricci-internal and f_t: every c w* minimizes the curvature variance as well as w*, while lambda_2
            # scales with c. The paper fixes no scale, so property (2) is a function of c.
            c_star = lam_old / lam_new
            text = f"lambda_2 property REFUTED for c < {c_star:.6g}, HOLDS for c >= {c_star:.6g}"
            constants = (FreeConstant("c (scale of the re-weighted minimizer)", "quantified", 1.0, "1",
                                      "any c > 0: Ric_F, L_ricci-internal and f_t do not change under w -> c w, so the "
                                      "weight update's minimizers form rays", verdict_as_function=text,
                                      threshold=c_star),)
            lam_decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None,
                                    f"{text} (the optimizer's c = 1 gives {lam_new:.6g} against {lam_old:.6g}): the "
                                    "paper leaves the scale of the updated weights free")
        parts = [
            ("L_ricci-internal", decide(measured=r.loss_after, bound=r.loss_before, sense="<=",
                                        band=band_for(tolerance, r.loss_before), rigor=Rigor.NUMERICAL,
                                        recheck=recheck_loss),
             r.loss_after, r.loss_before, "curvature^2"),
            ("lambda_2", lam_decision, lam_new, lam_old, "weight"),
            # integer counts: c_new >= c_old  <=>  c_new >= c_old - 1/2, decided outside a band of 1/4
            ("persistent cycles", decide(measured=float(c_new), bound=c_old - 0.5, sense=">=", band=0.25,
                                         rigor=Rigor.NUMERICAL, recheck=recheck_cycles),
             float(c_new), float(c_old), "count"),
        ]
        name, decision, measured, bound, unit = min(parts, key=lambda p: _ORDER[p[1].verdict])
        summary = "; ".join(f"({k + 1}) {p[0]}: {p[1].verdict}" for k, p in enumerate(parts))
        open_choices = "the cut edge of each cycle" + (" and the local minimizer of the weight update" if r.reweighted
                                                       else "")
        choices = (f" (with the library's documented choices where alg:neck_surgery leaves them open: {open_choices})"
                   if decision.verdict is Verdict.REFUTED else "")
        decision = Decision(decision.verdict, decision.rigor, decision.slack,
                            f"{name}: {decision.reason}{choices} [{summary}]")
        return Evidence(decision, bound, measured, tuple(quantities), tuple(literal), units=unit,
                        artifacts={"plots": [plot]}, constants=constants)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        def build(g: Any, eps: float, tied: bool) -> SurgeryInput:
            if not tied:
                return SurgeryInput(g.edges, g.n_nodes, g.states, eps, g.edge_weights, g.node_weights, beta=0.2)
            # half the draws on a grid: states in {-1, 0, 1}, weights in {1, 2, 3, 4}, eps_neck a multiple
            # of 1/2. Ties in f_t and in the weights are where alg:neck_surgery's choices bite; found by
            # hypothesis before only through the literals it collected from this project's modules
            return SurgeryInput(g.edges, g.n_nodes, np.round(g.states), max(0.5, round(2 * eps) / 2),
                                np.maximum(np.round(g.edge_weights), 1.0), np.maximum(np.round(g.node_weights), 1.0),
                                beta=0.2)

        return st.builds(build, ost.connected_weighted_graphs(min_nodes=4, max_nodes=8, max_extra_edges=12),
                         st.floats(0.1, 2.0), st.booleans())

    def canonical_input(self) -> SurgeryInput:
        """The canonical scene graph (a square with a late diagonal, two triangles), eps_neck = 1."""
        edges, states = tc.canonical_graph()
        return SurgeryInput(edges, 6, states, 1.0, beta=0.25)

    def from_user(self, scene: Any = None, design: Any = None) -> SurgeryInput | None:
        """The scene with eps_neck = 25% of the spread of its filtration f_t (alpha = beta = 1)."""
        from onnverify.topology import edge_filtration

        if scene is None or getattr(scene, "states", None) is None:
            return None
        f = edge_filtration(scene)
        spread = float(np.ptp(f.values)) if f.values.size else 0.0
        return SurgeryInput(np.asarray(scene.edges), int(scene.n_nodes), np.asarray(scene.states, dtype=float),
                            0.25 * spread if spread > 0 else 1.0, getattr(scene, "edge_weights", None),
                            getattr(scene, "node_weights", None))


@certificates.register
class NSSurgeryCutOnly(NSSurgery):
    id = "NS.surgery.cut_only"
    source = "thm:neck_surgery, alg:neck_surgery (Phase 3 without the weight update)"
    reading = NSSurgery.reading.replace("optional L-BFGS-B re-weighting", "no weight update")
    reading_of = "NS.surgery"
    relaxes = ("weight_update",)
    relaxation = ("skips Phase 3's 'update edge weights to minimize curvature variance': the cut edges go and the "
                  "others keep their weights; removing an edge never raises lambda_2 (L' <= L), so property (2) "
                  "fails whenever an edge of positive weight is cut and lambda_2 strictly drops")
    cut_only = True

    def canonical_input(self) -> SurgeryInput:
        edges, states = tc.canonical_graph()
        return SurgeryInput(edges, 6, states, 1.0, beta=0.25, reweight=False)
