"""Exact spectra of rational Laplacians, for the SP.weyl claims.

Eigenvalues are the real roots of the exact characteristic polynomial (python-flint ``fmpq_mat``),
isolated in ball arithmetic; Weyl's comparison ``max_i |lambda_i(B) - lambda_i(A)| <= ||B - A||_2``
is decided exactly, equality included: when the two sides cannot be separated at 1024 bits, they
are shown to be the same algebraic number (a common root of the characteristic polynomial of the
Kronecker difference ``B (x) I - I (x) A``, whose roots are the differences lambda_j(B) - lambda_k(A),
and of ``p_D(x) p_D(-x)``, ``p_D`` that of ``D = B - A``), isolated by both.

The float side of the claims takes dense ``eigvalsh`` of ``L``, ``L~`` and ``L~ - L`` below
``banded_spectra.BANDED_MIN_NODES`` nodes; from there (scene scale) the sparse Laplacians' spectra in
reverse Cuthill-McKee order by LAPACK's banded driver, ``L~ - L``'s from its nonzero principal block
(:mod:`certificates._internal.banded_spectra`), the route named in the quantities.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates._internal import banded_spectra as bs
from certificates.registry import Evidence
from certificates.catalog import _topology_common as tc
from certificates.catalog._topology_inputs import NORMS, PerturbationInput
from certificates.core import (
    Assumption,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    Rigor,
    Verdict,
    decide,
)
from certificates.errors import ClaimInputError

__all__ = ["SPWeyl", "SPWeylAbsolute", "SPWeylCorrected", "exact_laplacian", "exact_spectrum", "exact_weyl_violated",
           "fmpq_matrix", "sparse_laplacian"]

PRECISIONS = (128, 256, 512, 1024)


def exact_laplacian(edges: np.ndarray, weights: Any, n: int) -> list[list[Fraction]]:
    """``L = D - A`` in rationals from the input's weights (each float exactly), so its rows sum to 0."""
    lap = [[Fraction(0)] * n for _ in range(n)]
    for (i, j), x in zip(edges.tolist(), np.asarray(weights, dtype=float).tolist()):
        w = Fraction(x)
        lap[i][i] += w
        lap[j][j] += w
        lap[i][j] -= w
        lap[j][i] -= w
    return lap


def fmpq_matrix(rows: list[list[Fraction]]) -> Any:
    import flint

    n = len(rows)
    return flint.fmpq_mat(n, n, [flint.fmpq(x.numerator, x.denominator) for row in rows for x in row])


def _real_roots(poly: Any) -> list[tuple[Any, int]]:
    """Distinct real roots of a rational polynomial (isolating balls at the current precision), with
    multiplicities, ascending. The polynomials here are characteristic polynomials of symmetric
    matrices, so every root is real; a root whose ball misses the real axis would be a bug."""
    out = []
    if poly.degree() <= 0:
        return out
    for factor, mult in poly.factor_squarefree()[1]:
        for root, inner in factor.complex_roots():
            if not root.imag.contains(0):
                raise ArithmeticError(f"characteristic polynomial has a non-real root {root}")
            out.append((root.real, int(mult) * int(inner)))
    return sorted(out, key=lambda r: float(r[0].mid()))


def exact_spectrum(rows: list[list[Fraction]], prec: int = 256) -> list[Any]:
    """The eigenvalues (with multiplicity, ascending) of a rational symmetric matrix as isolating balls."""
    import flint

    poly = fmpq_matrix(rows).charpoly()
    with flint.ctx.workprec(prec):
        return [r for r, m in _real_roots(poly) for _ in range(m)]


def _kron_difference(a: list[list[Fraction]], b: list[list[Fraction]]) -> list[list[Fraction]]:
    n = len(a)
    out = [[Fraction(0)] * (n * n) for _ in range(n * n)]
    for i in range(n):
        for k in range(n):
            for j in range(n):
                for l in range(n):
                    v = (b[i][j] if k == l else 0) - (a[k][l] if i == j else 0)
                    if v:
                        out[i * n + k][j * n + l] = Fraction(v)
    return out


def _unique_overlap(ball: Any, roots: list[tuple[Any, int]]) -> Any | None:
    hits = [r for r, _ in roots if r.overlaps(ball)]
    return hits[0] if len(hits) == 1 else None


def exact_weyl_violated(a: list[list[Fraction]], b: list[list[Fraction]]) -> tuple[bool | None, str]:
    """Decide ``max_i |lambda_i(B) - lambda_i(A)| > ||B - A||_2`` exactly for rational symmetric A, B.

    Returns ``(True, why)`` when violated, ``(False, why)`` when it holds (with equality where the
    two sides are the same algebraic number), ``(None, why)`` when 1024 bits do not decide."""
    import flint

    n = len(a)
    d_rows = [[b[i][j] - a[i][j] for j in range(n)] for i in range(n)]
    if all(x == 0 for row in d_rows for x in row):
        return False, "B = A: every difference is 0"
    p_a, p_b, p_d = (fmpq_matrix(m).charpoly() for m in (a, b, d_rows))
    x = flint.fmpq_poly([0, 1])
    p_pm = p_d * p_d(-x)  # roots: +-eig(B - A)
    p_kron = None
    for prec in PRECISIONS:
        with flint.ctx.workprec(prec):
            ea = [r for r, m in _real_roots(p_a) for _ in range(m)]
            eb = [r for r, m in _real_roots(p_b) for _ in range(m)]
            ed = [r for r, m in _real_roots(p_d) for _ in range(m)]
            lo, hi = abs(ed[0]), abs(ed[-1])
            d_candidates = [hi] if hi > lo else [lo] if lo > hi else [lo, hi]
            d = d_candidates[0] if len(d_candidates) == 1 else lo.union(hi)
            undecided = []
            for i, (x_a, x_b) in enumerate(zip(ea, eb)):
                gap = abs(x_b - x_a)
                if gap < d:
                    continue
                if gap > d:
                    return True, (f"|lambda_{i + 1}(B) - lambda_{i + 1}(A)| in {gap.str(10)} > ||B - A||_2 in "
                                  f"{d.str(10)} (exact characteristic polynomials, {prec} bits)")
                undecided.append((i, x_b - x_a))
            if not undecided:
                return False, f"every |Delta lambda_i| < ||B - A||_2 ({prec} bits, exact characteristic polynomials)"
            if p_kron is None:
                p_kron = fmpq_matrix(_kron_difference(a, b)).charpoly()
            g = p_kron.gcd(p_pm)
            r_roots, v_roots, g_roots = _real_roots(p_kron), _real_roots(p_pm), _real_roots(g)
            all_equal = True
            for i, delta in undecided:
                sign = 1 if delta.mid() > 0 else -1
                rho_r = _unique_overlap(delta, r_roots)
                matched = False
                for cand in d_candidates:
                    v = sign * cand
                    rho_v = _unique_overlap(v, v_roots)
                    if rho_r is None or rho_v is None:
                        continue
                    for gamma, _ in g_roots:
                        if (_unique_overlap(gamma, r_roots) is rho_r and _unique_overlap(gamma, v_roots) is rho_v):
                            matched = True
                            break
                    if matched:
                        break
                if not matched:
                    all_equal = False
                    break
            if all_equal:
                idx = ", ".join(str(i + 1) for i, _ in undecided)
                return False, (f"|Delta lambda_i| = ||B - A||_2 exactly for i = {idx} (a common root of the "
                               f"characteristic polynomials of B (x) I - I (x) A and of +-(B - A), isolated at "
                               f"{prec} bits); every other |Delta lambda_i| is smaller")
    return None, "the two sides could not be separated nor shown equal at 1024 bits"


# ------------------------------------------------------------------ the SP.weyl claims

LAPLACIANS = ("combinatorial", "normalized")

SP_LITERALS = (
    LiteralAssumption("graph_laplacian", "L is a graph Laplacian with eigenvalues 0 = lambda_1 <= lambda_2 <= ... <= "
                      "lambda_n; L~ is that of the perturbed graph (same vertices, edge weights >= 0)",
                      "thm:spectral_stability"),
    LiteralAssumption("perturbation_norm", "the edge perturbation Delta E satisfies ||Delta E|| <= eps",
                      "thm:spectral_stability"),
)

_NORM_TEXT = {
    "laplacian_2": "eps = ||L~ - L||_2 (absolute)",
    "relative": "eps = ||L~ - L||_2 / max(||L||, ||L~||) (relative)",
    "weights_inf": "eps = max_e |w~_e - w_e| (weight change, inf norm)",
    "weights_2": "eps = ||w~ - w||_2 (weight change, 2 norm)",
}


def sparse_laplacian(edges: np.ndarray, w: np.ndarray, n: int, laplacian: str = "combinatorial") -> Any:
    """``L = D - A`` (or ``I - D^-1/2 A D^-1/2``, 0 rows and columns at isolated vertices) as a
    scipy.sparse CSR array: the entries of :func:`_topology_common.dense_laplacian` /
    ``normalized_laplacian`` (sums of the same weights, in another order), exactly symmetric.

    Args:
        edges: ``(m, 2)`` node indices in ``[0, n)``; a repeated edge adds its weights, a self-loop adds 0.
        w: the ``m`` edge weights (0: an absent edge).
        n: the number of nodes.
        laplacian: ``"combinatorial"`` or ``"normalized"`` (ClaimInputError otherwise).
    """
    import scipy.sparse as sp

    if laplacian not in LAPLACIANS:
        raise ClaimInputError(f"laplacian={laplacian!r}: expected 'combinatorial' or 'normalized'", field="laplacian")
    keep = edges[:, 0] != edges[:, 1]  # a self-loop adds and removes the same weight: 0
    i, j, x = edges[keep, 0], edges[keep, 1], np.asarray(w, dtype=float)[keep]
    adj = sp.coo_array((np.concatenate([x, x]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)).tocsr()
    adj.sum_duplicates()
    deg = np.asarray(adj.sum(axis=1)).ravel()
    lap = (sp.diags_array(deg) - adj).tocsr()
    if laplacian == "combinatorial":
        return lap
    scale = np.where(deg > 0, 1.0 / np.sqrt(np.where(deg > 0, deg, 1.0)), 0.0)
    coo = lap.tocoo()
    out = sp.csr_array((scale[coo.row] * coo.data * scale[coo.col], (coo.row, coo.col)), shape=(n, n))
    return ((out + out.T) / 2).tocsr()  # exactly symmetric


def _sparse_plans(inp: PerturbationInput, laplacian: str) -> dict[str, Any]:
    """L, L~ and L~ - L as sparse matrices with the plan of each spectrum (banded_spectra)."""
    lap = sparse_laplacian(inp.edges, inp.weight, inp.n_nodes, laplacian)
    lap_t = sparse_laplacian(inp.edges, inp.weight_new, inp.n_nodes, laplacian)
    diff = (lap_t - lap).tocsr()
    mats = {"L": lap, "L~": lap_t, "L~ - L": diff}
    return {"mats": mats, "plans": {k: bs.plan_spectrum(m) for k, m in mats.items()}}


def _spectra_over_budget(inp: PerturbationInput, plans: dict[str, dict[str, Any]]) -> tuple[str, list[Quantity]] | None:
    """The reason (naming the size, the band, the estimate and the limit) and its quantities when the
    spectra of every reading would take more than ``banded_spectra.SPECTRA_MAX_S`` estimated seconds;
    ``None`` when they fit."""
    every = [p for side in plans.values() for p in side["plans"].values()]
    total = sum(p.estimate_s for p in every)
    if total <= bs.SPECTRA_MAX_S:
        return None
    b = max(p.bandwidth for p in every)
    why = (f"not computed on this input ({len(inp.edges):,} edges, {inp.n_nodes:,} nodes): the {len(every)} spectra "
           f"(L, L~, L~ - L of the {' and '.join(plans)} Laplacian; L: {plans[next(iter(plans))]['plans']['L'].describe()}) "
           f"are estimated at {total:.3g} s, over the SP.weyl claims' size limit of {bs.SPECTRA_MAX_S:g} s (banded "
           f"cost ~ n^2 (b + 1) with b = {b})")
    return why, [Quantity("nodes", float(inp.n_nodes), "1", ""), Quantity("RCM half-bandwidth b", float(b), "1", ""),
                 Quantity("estimated spectra time", total, "s", f"limit {bs.SPECTRA_MAX_S:g} s")]


def _float_side(inp: PerturbationInput, laplacian: str, sparse: dict[str, Any] | None = None) -> dict[str, Any]:
    if sparse is None:  # the dense route (every input below banded_spectra.BANDED_MIN_NODES nodes)
        build = tc.dense_laplacian if laplacian == "combinatorial" else tc.normalized_laplacian
        lap, lap_t = build(inp.edges, inp.weight, inp.n_nodes), build(inp.edges, inp.weight_new, inp.n_nodes)
        ev, ev_t = np.linalg.eigvalsh(lap), np.linalg.eigvalsh(lap_t)
        d_lap = float(np.abs(np.linalg.eigvalsh(lap_t - lap)).max(initial=0.0))
        route = {"spectra": f"dense eigvalsh (n = {inp.n_nodes:,})", "diff": f"dense eigvalsh (n = {inp.n_nodes:,})"}
    else:  # banded / principal blocks, each spectrum checked against tr M and ||M||_F
        mats, plans = sparse["mats"], sparse["plans"]
        evs = {}
        for key in ("L", "L~", "L~ - L"):
            ev_k = bs.spectrum(plans[key])
            tol = 32 * max(inp.n_nodes, 1) * tc.EPS * max(1.0, float(np.abs(ev_k).max(initial=0.0)))
            bs.check_spectrum(mats[key], ev_k, tol, field=f"{key} ({laplacian})")
            evs[key] = ev_k
        ev, ev_t = evs["L"], evs["L~"]
        d_lap = float(np.abs(evs["L~ - L"]).max(initial=0.0))
        route = {"spectra": plans["L"].describe(), "diff": plans["L~ - L"].describe()}
    n_l, n_lt = float(np.abs(ev).max(initial=0.0)), float(np.abs(ev_t).max(initial=0.0))
    dw = inp.weight_new - inp.weight
    norm_max = max(n_l, n_lt)
    eps = {"laplacian_2": d_lap, "relative": d_lap / norm_max if norm_max > 0 else 0.0,
           "weights_inf": float(np.abs(dw).max(initial=0.0)), "weights_2": float(np.linalg.norm(dw))}
    return {"ev": ev, "ev_t": ev_t, "d_lam": float(np.abs(ev_t - ev).max(initial=0.0)), "d_lap": d_lap,
            "n_l": n_l, "n_lt": n_lt, "norm_max": norm_max, "eps": eps, "route": route}


def _exact_sides(inp: PerturbationInput, norm: str, bound_kind: str) -> tuple[bool | None, str]:
    """Recompute every quantity from the input's weights (exact rationals, combinatorial Laplacian):
    the eigenvalues of L and L~ and of L~ - L as roots of their exact characteristic polynomials,
    eps under ``norm``, max(||L||, ||L~||); decide ``max_i |Delta lambda_i| > bound``."""
    import flint

    a = exact_laplacian(inp.edges, inp.weight, inp.n_nodes)
    b = exact_laplacian(inp.edges, inp.weight_new, inp.n_nodes)
    if bound_kind == "weyl" or norm == "relative":
        # relative eps times max(||L||, ||L~||) is ||L~ - L||_2: Weyl's comparison, decided with equality
        return exact_weyl_violated(a, b)
    n = inp.n_nodes
    d_rows = [[b[i][j] - a[i][j] for j in range(n)] for i in range(n)]
    for prec in PRECISIONS:
        with flint.ctx.workprec(prec):
            ea, eb, ed = (exact_spectrum(m, prec) for m in (a, b, d_rows))
            lhs = max((abs(y - x) for x, y in zip(ea, eb)), key=lambda z: float(z.mid()), default=flint.arb(0))
            nmax = max((abs(z) for z in (*ea, *eb)), key=lambda z: float(z.mid()), default=flint.arb(0))
            d_lap = max((abs(z) for z in ed), key=lambda z: float(z.mid()), default=flint.arb(0))
            dw = [abs(Fraction(y) - Fraction(x)) for x, y in zip(inp.weight.tolist(), inp.weight_new.tolist())]
            eps = {"laplacian_2": d_lap, "weights_inf": tc.arb_of(max(dw, default=Fraction(0))),
                   "weights_2": tc.arb_of(sum((x * x for x in dw), Fraction(0))).sqrt()}[norm]
            rhs = eps * nmax
            if lhs > rhs:
                return True, f"max |Delta lambda| in {lhs.str(8)} > eps max(||L||, ||L~||) in {rhs.str(8)} ({prec} bits)"
            if lhs < rhs:
                return False, f"max |Delta lambda| in {lhs.str(8)} < {rhs.str(8)} ({prec} bits)"
            if lhs.is_exact() and rhs.is_exact() and lhs == rhs:  # rational eigenvalues: equality is exact
                return False, f"max |Delta lambda| = eps max(||L||, ||L~||) = {lhs.str(8)} exactly (rational roots)"
    return None, "not separated at 1024 bits"


def _decide_reading(inp: PerturbationInput, laplacian: str, norm: str, side: dict[str, Any], bound_kind: str,
                    assumptions: list[Assumption]) -> tuple[Decision, float]:
    bound = side["d_lap"] if bound_kind == "weyl" else side["eps"][norm] * side["norm_max"]
    # LAPACK's symmetric eigensolvers are backward stable: each eigenvalue within p(n) u ||L||_2 (LAPACK
    # Users' Guide, 3rd ed., sec. 4.7, https://netlib.org/lapack/lug/node89.html: xSYEVD, and the banded
    # xSBEV/xSBEVD of the scene-scale route, with dsbev_2stage's orthogonal band reduction; see
    # certificates._internal.banded_spectra), p(n) taken as 32 n. The principal-block spectrum of L~ - L
    # is exact up to the block's own (smaller) bound, and every banded spectrum is checked against tr M
    # and ||M||_F^2 before it is used.
    band = 32 * max(inp.n_nodes, 1) * tc.EPS * max(1.0, side["norm_max"], side["d_lap"])
    exact_ok = laplacian == "combinatorial" and inp.n_nodes <= 12

    def recheck() -> tuple[bool | None, Rigor]:
        if not exact_ok:
            return None, Rigor.EXACT  # square roots of degrees (normalized) or too large for the charpolys
        violated, _ = _exact_sides(inp, norm, bound_kind)
        return violated, Rigor.EXACT

    # decisive where an exact procedure exists: equality (a bound attained, e.g. a uniform rescaling) is
    # then decided, never left INCONCLUSIVE
    decision = decide(measured=side["d_lam"], bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                      assumptions=assumptions, recheck=recheck, decisive_recheck=exact_ok)
    if decision.verdict is Verdict.HOLDS and exact_ok and decision.rigor is not Rigor.EXACT:
        # a float margin says it holds; the exact procedure makes that a proof on this input
        violated, why = _exact_sides(inp, norm, bound_kind)
        if violated is False:
            decision = Decision(Verdict.HOLDS, Rigor.EXACT, decision.slack, f"{decision.reason}; exactly: {why}")
        elif violated is True:  # cannot happen outside the band unless the float spectrum is wrong
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                                f"float says it holds by {decision.slack:.3g}, the exact recheck says violated: {why}")
    if decision.verdict is Verdict.REFUTED and not exact_ok:
        # no recheck at a higher rigor exists here: a float violation is not a refutation
        decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                            f"float computation says violated by {-(decision.slack or 0):.3g}; no exact recheck for the "
                            f"{laplacian} Laplacian on {inp.n_nodes} nodes")
    return decision, bound


class _WeylBase(tc.TopologyClaim):
    input_kind = "edge_perturbation"
    units = "eigenvalue units"
    for_all = True
    input_cls = PerturbationInput
    literal_assumptions = SP_LITERALS
    bound_kind = "paper"  # "paper": eps max(||L||, ||L~||); "weyl": ||L~ - L||_2
    fixed_norms: tuple[str, ...] | None = None  # a reading that fixes the norm of Delta E
    fixed_laplacians: tuple[str, ...] | None = None
    search_space = ("connected graphs of 1-8 nodes, edge weights in [0.05, 2], every edge rescaled by a factor in "
                    "[0.5, 1.5] or all by one exact dyadic factor (the bound attained), norm and Laplacian unset")

    def _readings(self, inp: PerturbationInput) -> list[tuple[str, str]]:
        norms = (inp.norm,) if inp.norm is not None else (self.fixed_norms or NORMS)
        laps = (inp.laplacian,) if inp.laplacian is not None else (self.fixed_laplacians or LAPLACIANS)
        return [(lap, nm) for lap in laps for nm in norms]

    def _assumptions(self, inp: PerturbationInput) -> list[Assumption]:
        ok = bool(np.all(inp.weight >= 0) and np.all(inp.weight_new >= 0))
        la, lb = SP_LITERALS
        return [
            Assumption(la.name, la.statement, ok, "every weight >= 0: L = D - A (or I - D^-1/2 A D^-1/2) is PSD with "
                       "lambda_1 = 0" if ok else "a negative weight: not a graph Laplacian", source=la.source),
            Assumption(lb.name, lb.statement, True, "eps = ||Delta E|| under each reading: the tightest admissible eps "
                       "(a larger eps only enlarges the right side)", source=lb.source),
        ]

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = tc.expect_input(input, PerturbationInput)
        for name in ("weight", "weight_new"):
            if not np.all(np.isfinite(getattr(inp, name))):
                raise ClaimInputError(f"{name}: expected finite weights (0 = absent edge)", field=name)
        if len(inp.edges) and (int(inp.edges.min()) < 0 or int(inp.edges.max()) >= inp.n_nodes):
            raise ClaimInputError(f"edges: node indices must lie in [0, n_nodes) = [0, {inp.n_nodes}), got "
                                  f"[{int(inp.edges.min())}, {int(inp.edges.max())}]", field="edges")
        assumptions = self._assumptions(inp)
        readings = self._readings(inp)
        if not all(a.holds for a in assumptions):
            decision = decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=assumptions)
            return Evidence(decision, None, None, (), tuple(assumptions), constants=self._constants(inp, {}))
        laps = sorted({r[0] for r in readings})
        if inp.n_nodes >= bs.BANDED_MIN_NODES:  # scene scale: sparse spectra (banded, principal blocks)
            sparse = {lap: _sparse_plans(inp, lap) for lap in laps}
            over = _spectra_over_budget(inp, sparse)
            if over is not None:
                decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None, over[0])
                return Evidence(decision, None, None, tuple(over[1]), tuple(assumptions),
                                constants=self._constants(inp, {}))
            sides = {lap: _float_side(inp, lap, sparse[lap]) for lap in laps}
        else:
            sides = {lap: _float_side(inp, lap) for lap in laps}
        results: dict[tuple[str, str], tuple[Decision, float]] = {}
        for lap, nm in readings:
            results[(lap, nm)] = _decide_reading(inp, lap, nm, sides[lap], self.bound_kind, assumptions)
        decision = self._combine(results)
        first = readings[0]
        side = sides[first[0]]
        quantities = [
            Quantity("max_i |lambda_i(L~) - lambda_i(L)|", side["d_lam"], self.units,
                     f"{first[0]} Laplacian; spectra of L, L~: {side['route']['spectra']}"),
            Quantity("||L||_2", side["n_l"], self.units, ""), Quantity("||L~||_2", side["n_lt"], self.units, ""),
            Quantity("||L~ - L||_2", side["d_lap"], self.units, f"Weyl's bound: |Delta lambda_i| <= ||L~ - L||_2; "
                     f"spectrum of L~ - L: {side['route']['diff']}"),
        ]
        for (lap, nm), (dec, bnd) in results.items():
            quantities.append(Quantity(f"bound [{lap}, {nm}]", bnd, self.units, f"{_NORM_TEXT[nm]}: {dec.verdict}"))
        quantities.append(Quantity("worst_case max|Delta lambda| / ||L~ - L||_2", 1.0, "1",
                                   "sup over all perturbations (closed form: Weyl, attained by rescaling every weight by "
                                   "one factor); the absolute readings therefore need max(||L||, ||L~||) >= 1"))
        plot = {"type": "series", "title": "Laplacian spectrum before and after", "x": list(range(1, inp.n_nodes + 1)),
                "ys": {"lambda_i(L)": side["ev"].tolist(), "lambda_i(L~)": side["ev_t"].tolist()}, "xlabel": "i",
                "ylabel": "eigenvalue"}
        bound = results[first][1]
        return Evidence(decision, bound, side["d_lam"], tuple(quantities), tuple(assumptions),
                        artifacts={"plots": [plot], "readings": {f"{k[0]}/{k[1]}": v[0].verdict.value
                                                                 for k, v in results.items()}},
                        constants=self._constants(inp, results))

    def _combine(self, results: dict[tuple[str, str], tuple[Decision, float]]) -> Decision:
        """One reading: its decision. Several (the paper leaves them open): REFUTED only when every
        admissible reading refutes, HOLDS only when every one holds, else INCONCLUSIVE naming each."""
        decisions = [d for d, _ in results.values()]
        if len(decisions) == 1:
            return decisions[0]
        verdicts = {d.verdict for d in decisions}
        listing = "; ".join(f"{lap}/{nm}: {d.verdict}" for (lap, nm), (d, _) in results.items())
        if verdicts == {Verdict.REFUTED} or verdicts == {Verdict.HOLDS}:
            weakest = max((d.rigor for d in decisions), key=list(Rigor).index)
            slack = min((d.slack for d in decisions if d.slack is not None), default=None)
            return Decision(decisions[0].verdict, weakest, slack, f"the same verdict under every admissible reading "
                            f"of ||Delta E|| and of the Laplacian ({listing})")
        return Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None,
                        f"the verdict depends on the reading of ||Delta E|| and of 'graph Laplacian', which the paper "
                        f"leaves open ({listing}); the absolute reading is checked as SP.weyl.absolute, the relative "
                        f"one (Weyl's inequality) as SP.weyl.corrected")

    def _constants(self, inp: PerturbationInput, results: dict[tuple[str, str], tuple[Decision, float]]
                   ) -> tuple[FreeConstant, ...]:
        listing = "; ".join(f"{lap}/{nm}: {d.verdict}" for (lap, nm), (d, _) in results.items())
        out = [FreeConstant("eps", "tightest", None, "see reading",
                            "any eps >= ||Delta E||; eps = ||Delta E|| gives the smallest right side, so a verdict "
                            "there is the statement's")]
        # a named reading fixes the norm and the Laplacian in its statement: they are not free there
        if self.bound_kind == "paper" and (inp.norm is not None or self.fixed_norms is None):
            out.append(FreeConstant("norm of Delta E", "user" if inp.norm is not None else "quantified", None, "1",
                                    "laplacian_2, relative, weights_inf, weights_2 (the paper names none)",
                                    verdict_as_function=listing))
        if inp.laplacian is not None or self.fixed_laplacians is None:
            out.append(FreeConstant("Laplacian", "user" if inp.laplacian is not None else "quantified", None, "1",
                                    "combinatorial D - A or normalized I - D^-1/2 A D^-1/2 ('graph Laplacian')",
                                    verdict_as_function=listing))
        return tuple(out)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> PerturbationInput:
            g = draw(ost.connected_weighted_graphs(max_nodes=8, min_weight=0.05, max_weight=2.0))
            if draw(st.integers(0, 4)) == 0:  # one exact factor for every edge: the Weyl bound is attained
                factor = draw(st.sampled_from([0.5, 0.75, 1.25, 2.0]))
                return PerturbationInput(g.edges, g.n_nodes, g.edge_weights, g.edge_weights * factor)
            scale = draw(st.lists(st.floats(0.5, 1.5), min_size=g.n_edges, max_size=g.n_edges))
            return PerturbationInput(g.edges, g.n_nodes, g.edge_weights, g.edge_weights * np.array(scale))

        return build()

    def canonical_input(self) -> PerturbationInput:
        """A 4-object ring with similarity weights 1/16 .. 3/32 (||L|| < 1), one relation strengthened from
        3/32 to 5/32 (dyadic weights: every quantity is exact in floating point)."""
        edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
        w = np.array([0.0625, 0.09375, 0.078125, 0.0625])
        w2 = w.copy()
        w2[1] = 0.15625
        return PerturbationInput(edges, 4, w, w2)

    def from_user(self, scene: Any = None, design: Any = None) -> PerturbationInput | None:
        """The scene's edge weights, and the same with the heaviest relation's weight raised by 10%."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        e = np.asarray(scene.edges)
        w = np.ones(len(e)) if getattr(scene, "edge_weights", None) is None else np.asarray(scene.edge_weights, float)
        w2 = w.copy()
        if w2.size:
            w2[int(np.argmax(w2))] *= 1.1
        return PerturbationInput(e, int(scene.n_nodes), w, w2)


@certificates.register
class SPWeyl(_WeylBase):
    id = "SP.weyl"
    source = "thm:spectral_stability"
    statement = ("edge perturbations Delta E with ||Delta E|| <= eps satisfy |lambda_i(L~) - lambda_i(L)| <= "
                 "eps max(||L||, ||L~||)")
    reading = ("L, L~ the graph Laplacians before and after (same vertex set; a weight 0 is an absent edge), ||.|| the "
               "spectral norm, eps = ||Delta E|| (the tightest admissible eps). The paper names neither the norm of "
               "Delta E nor which Laplacian, so every admissible reading is checked unless the input fixes one: "
               "||Delta E|| = ||L~ - L||_2 (absolute), ||L~ - L||_2 / max(||L||, ||L~||) (relative: the claim is then "
               "Weyl's inequality), or the inf / 2 norm of the weight change; the combinatorial D - A or the "
               "normalized Laplacian. REFUTED only when every reading refutes, HOLDS only when every one holds, "
               "otherwise INCONCLUSIVE naming what each gives. Under the absolute readings of D - A the two sides "
               "scale differently (weights x c: left x c, right x c^2), so they fail once the weights are small; "
               "the relative reading always holds (Weyl).")


@certificates.register
class SPWeylAbsolute(_WeylBase):
    id = "SP.weyl.absolute"
    source = "thm:spectral_stability (absolute reading of ||Delta E||)"
    statement = "|lambda_i(L~) - lambda_i(L)| <= ||L~ - L||_2 max(||L||, ||L~||) for the combinatorial Laplacian L = D - A"
    reading = ("the reading eps = ||L~ - L||_2 (absolute) with L = D - A; decided exactly on rational inputs "
               "(eigenvalues as roots of exact characteristic polynomials).")
    reading_of = "SP.weyl"
    relaxes = ("perturbation_norm",)
    relaxation = ("fixes the norm the paper leaves open: ||Delta E|| = ||L~ - L||_2, not relative to max(||L||, ||L~||), "
                  "and the combinatorial Laplacian; a witness refutes this reading, not SP.weyl, whose relative "
                  "reading is Weyl's inequality")
    fixed_norms = ("laplacian_2",)
    fixed_laplacians = ("combinatorial",)


@certificates.register
class SPWeylCorrected(_WeylBase):
    id = "SP.weyl.corrected"
    source = "thm:spectral_stability (Weyl's inequality)"
    statement = "|lambda_i(L~) - lambda_i(L)| <= ||L~ - L||_2"
    reading = ("Weyl's inequality for the symmetric Laplacians: max_i |Delta lambda_i| <= ||L~ - L||_2 (no "
               "normalization); on the combinatorial Laplacian (default) decided exactly from the input's rational "
               "weights, equality included (the bound is attained by a uniform rescaling).")
    reading_of = "SP.weyl"
    relaxes = ("perturbation_norm",)
    relaxation = ("reads ||Delta E|| relative to max(||L||, ||L~||), which turns the right side into ||L~ - L||_2 "
                  "(Weyl's inequality)")
    bound_kind = "weyl"
    fixed_norms = ("laplacian_2",)
    fixed_laplacians = ("combinatorial",)
