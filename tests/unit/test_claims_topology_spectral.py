"""SP.weyl and its named readings: every admissible reading of ||Delta E|| reported, the paper's id never
refuted through one of them, and Weyl's bound decided exactly where it is attained. The decisive
eigenvalues are recomputed here by other algorithms (scipy's LAPACK driver, flint's acb_mat.eig with
Rump's enclosures) than the claim's (numpy, then exact characteristic polynomials)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

import certificates
from certificates import Verdict, check
from certificates.catalog._topology_inputs import PerturbationInput
from certificates.catalog.topology_spectral import exact_laplacian, exact_weyl_violated

RING = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])


def laplacian(edges, w, n):
    lap = np.zeros((n, n))
    for (i, j), x in zip(edges, w):
        lap[[i, j], [i, j]] += x
        lap[i, j] -= x
        lap[j, i] -= x
    return lap


def readings_by_scipy(edges, w, w2, n):
    """Each combinatorial reading's slack, eigenvalues from scipy.linalg.eigh (another LAPACK driver)."""
    a, b = laplacian(edges, w, n), laplacian(edges, w2, n)
    ea, eb = scipy.linalg.eigh(a, eigvals_only=True, driver="evr"), scipy.linalg.eigh(b, eigvals_only=True, driver="evr")
    d_lam = np.abs(eb - ea).max()
    d_lap = np.abs(scipy.linalg.eigh(b - a, eigvals_only=True)).max()
    nmax = max(np.abs(ea).max(), np.abs(eb).max())
    dw = np.asarray(w2) - np.asarray(w)
    eps = {"laplacian_2": d_lap, "relative": d_lap / nmax, "weights_inf": np.abs(dw).max(),
           "weights_2": np.linalg.norm(dw)}
    return {k: e * nmax - d_lam for k, e in eps.items()}


def test_paper_id_is_inconclusive_when_the_readings_disagree():
    claim = certificates.claim("SP.weyl")
    inp = claim.canonical_input()
    slack = readings_by_scipy(inp.edges, inp.weight, inp.weight_new, 4)
    assert slack["laplacian_2"] < -1e-3 and slack["relative"] >= -1e-12  # scipy: absolute fails, relative holds
    cert = check("SP.weyl", inp)
    assert cert.verdict is Verdict.INCONCLUSIVE
    readings = cert.artifacts["readings"]
    assert readings["combinatorial/laplacian_2"] == "REFUTED"
    assert readings["combinatorial/relative"] == "HOLDS"
    assert "SP.weyl.absolute" in cert.reason and "SP.weyl.corrected" in cert.reason
    assert {c.name: c.source for c in cert.constants}["norm of Delta E"] == "quantified"
    # the named absolute reading is refuted exactly on the same input; the paper's id is not
    absolute = check("SP.weyl.absolute", inp)
    assert absolute.verdict is Verdict.REFUTED and absolute.rigor.value == "exact"
    assert certificates.claim("SP.weyl.absolute").reading_of == "SP.weyl"


def test_a_reading_fixed_by_the_user_is_decided_alone():
    inp = certificates.claim("SP.weyl").canonical_input()
    fixed = PerturbationInput(inp.edges, 4, inp.weight, inp.weight_new, norm="laplacian_2", laplacian="combinatorial")
    cert = check("SP.weyl", fixed)
    assert cert.verdict is Verdict.REFUTED
    assert {c.name: c.source for c in cert.constants}["norm of Delta E"] == "user"


@pytest.mark.parametrize("w, w_new", [(0.125, 0.25), (0.25, 0.375), (0.5, 0.75), (1.0, 1.5)])
def test_absolute_reading_single_edge_crosses_at_half(w, w_new):
    # one edge: spectrum (0, 2w); Delta lambda = 2|w' - w| = ||L~ - L|| = eps; bound eps * 2 max(w, w')
    cert = check("SP.weyl.absolute", PerturbationInput(np.array([[0, 1]]), 2, [w], [w_new]))
    assert cert.measured == pytest.approx(2 * abs(w_new - w))
    assert cert.verdict is (Verdict.HOLDS if 2 * max(w, w_new) > 1 else Verdict.REFUTED)


def test_absolute_reading_attained_with_equality_is_decided_exactly():
    # w 0.25 -> 0.5: Delta lambda = 0.5 = ||L~ - L|| * ||L~|| = 0.5 * 1 (rational eigenvalues)
    cert = check("SP.weyl.absolute", PerturbationInput(np.array([[0, 1]]), 2, [0.25], [0.5]))
    assert cert.verdict is Verdict.HOLDS and cert.rigor.value == "exact"


def test_normalized_laplacian_holds_where_combinatorial_fails():
    w = np.array([0.0625, 0.09375, 0.078125, 0.0625])
    w2 = w.copy()
    w2[1] = 0.15625
    cert = check("SP.weyl", PerturbationInput(RING, 4, w, w2, norm="laplacian_2", laplacian="normalized"))
    assert cert.quantity("||L||_2").value >= 1.0
    assert cert.verdict is Verdict.HOLDS


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 7), st.sampled_from([0.5, 0.75, 1.25, 2.0]), st.data())
def test_weyl_attained_by_a_uniform_rescaling_is_decided_exactly(n, factor, data):
    # L~ = c L exactly (a dyadic factor): Delta lambda_i = (c - 1) lambda_i, ||L~ - L|| = |c - 1| lambda_max:
    # the bound is met with equality at i = n, which the exact procedure must decide as HOLDS
    edges = np.array([[i, i + 1] for i in range(n - 1)] + [[0, n - 1]] * (n > 2))
    w = np.array(data.draw(st.lists(st.sampled_from([0.125, 0.25, 0.5, 1.0, 1.5]), min_size=len(edges),
                                    max_size=len(edges))))
    ea = scipy.linalg.eigh(laplacian(edges, w, n), eigvals_only=True)
    assert abs(factor - 1) * ea.max() == pytest.approx(np.abs((factor - 1) * ea).max())
    cert = check("SP.weyl.corrected", PerturbationInput(edges, n, w, w * factor))
    assert cert.verdict is Verdict.HOLDS and cert.rigor.value == "exact"


def test_exact_procedure_agrees_with_rump_enclosures():
    # an independent enclosure of the eigenvalues (acb_mat.eig, not the characteristic polynomial)
    from certificates import exact

    rng = np.random.default_rng(3)
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 0], [1, 3]])
    for _ in range(5):
        w = rng.uniform(0.1, 2, len(edges))
        w2 = w * rng.uniform(0.5, 1.5, len(edges))
        a, b = laplacian(edges, w, 5), laplacian(edges, w2, 5)
        ea, eb, ed = exact.eigvalsh(a), exact.eigvalsh(b), exact.eigvalsh(b - a)
        lhs = max(float(abs(y - x).upper()) for x, y in zip(ea, eb))
        rhs = max(float(abs(z).lower()) for z in ed)
        violated, _ = exact_weyl_violated(exact_laplacian(edges, w, 5), exact_laplacian(edges, w2, 5))
        assert violated is False
        assert lhs <= rhs * (1 + 1e-9) + 1e-12


def test_exact_procedure_sees_a_violation():
    # the absolute reading on small weights: scipy says the bound fails by a clear margin, the claim refutes exactly
    edges = np.array([[0, 1], [1, 2]])
    inp = PerturbationInput(edges, 3, [0.0625, 0.125], [0.125, 0.125], norm="laplacian_2", laplacian="combinatorial")
    assert readings_by_scipy(edges, inp.weight, inp.weight_new, 3)["laplacian_2"] < 0
    assert check("SP.weyl", inp).verdict is Verdict.REFUTED


def test_corrected_search_decides_every_draw():
    cert = certificates.search("SP.weyl.corrected", max_examples=20, seed=0)
    counts = cert.artifacts["search"]["verdicts"]
    assert counts["INCONCLUSIVE"] == 0 and counts["REFUTED"] == 0


def test_negative_weight_is_not_a_graph_laplacian():
    cert = check("SP.weyl", PerturbationInput(np.array([[0, 1]]), 2, [1.0], [-0.5]))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert any(a.name == "graph_laplacian" and a.holds is False for a in cert.assumptions)
