"""The scene-scale spectra of the SP.weyl claims (certificates._internal.banded_spectra): RCM + LAPACK's
banded drivers and the principal-block spectrum of L~ - L give dense eigvalsh's eigenvalues within the
claims' backward-error band on random weighted graphs (disconnected ones and weight-0 edges included),
closed forms on paths and cycles, and the claims decide as on the dense route."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from certificates import Verdict
from certificates._internal import banded_spectra as bs
from certificates.catalog import _topology_common as tc
from certificates.catalog import topology_spectral as ts
from certificates.catalog._topology_inputs import PerturbationInput
from certificates.registry import claim

EPS = float(np.finfo(float).eps)
DRIVERS = ["dsbevd"] + (["dsbev_2stage"] if bs._lapacke_dsbev_2stage() is not None else [])


def band_of(n: int, *norms: float) -> float:
    """The claims' tolerance band: 32 n u max(1, ||.||)."""
    return 32 * max(n, 1) * EPS * max(1.0, *norms)


def random_graph(seed: int, n_min: int = 20, n_max: int = 200) -> tuple[np.ndarray, np.ndarray, int]:
    """A random geometric graph in the unit square plus a few long edges, weights in [0.05, 3], some 0
    (absent), sometimes a second component and isolated nodes."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    n = int(rng.integers(n_min, n_max + 1))
    pts = rng.random((n, 2))
    pairs = cKDTree(pts).query_pairs(2.2 / math.sqrt(n), output_type="ndarray")
    extra = rng.integers(0, n, (int(rng.integers(0, 5)), 2))
    edges = np.vstack([pairs.reshape(-1, 2), extra[extra[:, 0] != extra[:, 1]]]).astype(np.int64)
    if rng.random() < 0.3:  # cut the graph in two and leave nodes isolated
        edges = edges[(edges < n // 2).all(axis=1) | (edges >= n // 2 + 3).all(axis=1)]
    w = rng.uniform(0.05, 3.0, len(edges))
    w[rng.random(len(edges)) < 0.1] = 0.0
    return edges, w, n


def dense_of(edges: np.ndarray, w: np.ndarray, n: int, laplacian: str) -> np.ndarray:
    build = tc.dense_laplacian if laplacian == "combinatorial" else tc.normalized_laplacian
    return build(edges, w, n)


def forced(M, driver: str) -> np.ndarray:
    return bs.spectrum(bs.plan_spectrum(M, driver=driver, force_banded=True))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), laplacian=st.sampled_from(["combinatorial", "normalized"]),
       driver=st.sampled_from(DRIVERS))
def test_banded_spectra_equal_dense_eigvalsh_within_the_band(seed, laplacian, driver):
    edges, w, n = random_graph(seed)
    M = ts.sparse_laplacian(edges, w, n, laplacian)
    dense = dense_of(edges, w, n, laplacian)
    assert np.abs(M.toarray() - dense).max() <= 8 * EPS * max(1.0, np.abs(dense).max())  # same matrix, other sums
    want = np.linalg.eigvalsh(dense)
    got = forced(M, driver)
    assert got.shape == (n,)
    assert np.all(np.diff(got) >= 0)
    assert np.abs(got - want).max() <= band_of(n, np.abs(want).max())
    bs.check_spectrum(M, got, band_of(n, np.abs(want).max()))
    # zero eigenvalues: one per component of the positive-weight graph (isolated nodes included)
    if laplacian == "combinatorial":
        from scipy.sparse.csgraph import connected_components

        pos = w > 0
        g = sp.coo_array((w[pos], (edges[pos, 0], edges[pos, 1])), shape=(n, n))
        k, _ = connected_components(g, directed=False)
        assert int(np.sum(np.abs(got) <= band_of(n, np.abs(want).max()))) == k


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), laplacian=st.sampled_from(["combinatorial", "normalized"]),
       changed=st.integers(1, 6))
def test_difference_by_its_principal_block_equals_dense(seed, laplacian, changed):
    edges, w, n = random_graph(seed)
    rng = np.random.default_rng(seed + 1)
    w2 = w.copy()
    pick = rng.choice(len(w), size=min(changed, len(w)), replace=False) if len(w) else []
    w2[pick] = w2[pick] * rng.uniform(0.5, 1.5, len(pick)) + rng.uniform(0, 0.2, len(pick))
    D = (ts.sparse_laplacian(edges, w2, n, laplacian) - ts.sparse_laplacian(edges, w, n, laplacian)).tocsr()
    plan = bs.plan_spectrum(D)
    got = bs.spectrum(plan)
    want = np.linalg.eigvalsh(dense_of(edges, w2, n, laplacian) - dense_of(edges, w, n, laplacian))
    nb = sum(len(b.nodes) for b in plan.blocks)
    assert nb <= 2 * changed * (1 if laplacian == "combinatorial" else n)  # only the touched rows
    if laplacian == "combinatorial":
        assert nb <= 2 * len(pick)
    assert np.abs(got - want).max() <= band_of(n, np.abs(want).max())
    assert abs(np.abs(got).max(initial=0) - np.abs(want).max(initial=0)) <= band_of(n, np.abs(want).max())


@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("n", [70, 257])
def test_paths_and_cycles_have_their_closed_form_spectra(driver, n):
    path = np.array([(i, i + 1) for i in range(n - 1)])
    cycle = np.vstack([path, [(n - 1, 0)]])
    rng = np.random.default_rng(n)
    perm = rng.permutation(n)  # scrambled labels: RCM must find the band again
    k = np.arange(n)
    for edges, want, b in ((path, 2 - 2 * np.cos(k * np.pi / n), 1), (cycle, np.sort(2 - 2 * np.cos(2 * k * np.pi / n)), 2)):
        M = ts.sparse_laplacian(perm[edges], np.ones(len(edges)), n)
        plan = bs.plan_spectrum(M, driver=driver, force_banded=True)
        assert plan.bandwidth == b and f"b = {b}" in plan.describe()
        assert np.abs(bs.spectrum(plan) - want).max() <= band_of(n, 4.0)


def test_disconnected_graph_zero_weights_and_isolated_nodes():
    # two paths, an edge of weight 0 (absent), 3 isolated nodes: eigenvalues are the union of the blocks'
    e1 = np.array([(i, i + 1) for i in range(99)])
    e2 = np.array([(i, i + 1) for i in range(100, 179)])
    edges = np.vstack([e1, e2, [(50, 150)], [(180, 181)]])
    w = np.concatenate([np.ones(99), 2 * np.ones(79), [0.0], [0.0]])
    n = 183
    for lap in ("combinatorial", "normalized"):
        M = ts.sparse_laplacian(edges, w, n, lap)
        plan = bs.plan_spectrum(M, force_banded=True)
        assert len(plan.blocks) == 2 and len(plan.singles) == 3 and np.all(plan.singles == 0)
        want = np.linalg.eigvalsh(dense_of(edges, w, n, lap))
        assert np.abs(bs.spectrum(plan) - want).max() <= band_of(n, 4.0)


def test_a_wrong_spectrum_fails_the_trace_checks():
    edges, w, n = random_graph(7, 60, 60)
    M = ts.sparse_laplacian(edges, w, n)
    ev = forced(M, DRIVERS[-1])
    tol = band_of(n, np.abs(ev).max())
    bs.check_spectrum(M, ev, tol)
    for bad in (ev + 1e-6, np.sort(np.r_[ev[:-1], ev[-1] * 1.001])):
        with pytest.raises(bs.SpectrumCheckError, match="tr M"):
            bs.check_spectrum(M, bad, tol)


def test_bad_driver_and_laplacian_are_named():
    from certificates.errors import ClaimInputError

    with pytest.raises(ValueError, match="driver='lapack'"):
        bs.banded_eigvalsh(np.ones((2, 3)), driver="lapack")
    with pytest.raises(ClaimInputError, match="laplacian='signless'"):
        ts.sparse_laplacian(np.array([[0, 1]]), np.ones(1), 2, "signless")


# ------------------------------------------------------------------ the claims on either route


def geometric_scene(edges: int, seed: int = 0):
    """benchmarks/bench_certify_scale.py's generator (the scenes the cost models are fitted on)."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_certify_scale.py"
    spec = importlib.util.spec_from_file_location("_bench_certify_scale_for_banded", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.geometric_scene(edges, seed)


def _force_banded(monkeypatch):
    monkeypatch.setattr(bs, "BANDED_MIN_NODES", 0)
    monkeypatch.setattr(bs, "FORCE_BANDED", True)


@pytest.mark.parametrize("claim_id", ["SP.weyl", "SP.weyl.absolute", "SP.weyl.corrected"])
@pytest.mark.parametrize("edges", [300, 700])
def test_claims_decide_as_on_the_dense_route(monkeypatch, claim_id, edges):
    c = claim(claim_id)
    inp = c.from_user(geometric_scene(edges))
    assert inp.n_nodes < bs.BANDED_MIN_NODES
    dense = c.evaluate(inp, backend="direct", tolerance="default")
    _force_banded(monkeypatch)
    banded = c.evaluate(inp, backend="direct", tolerance="default")
    assert banded.decision.verdict is dense.decision.verdict and banded.decision.rigor is dense.decision.rigor
    assert banded.artifacts["readings"] == dense.artifacts["readings"]
    qd, qb = {q.name: q for q in dense.quantities}, {q.name: q for q in banded.quantities}
    tol = band_of(inp.n_nodes, qd["||L||_2"].value, qd["||L~||_2"].value)
    for name, q in qd.items():
        assert abs(qb[name].value - q.value) <= tol * max(1.0, abs(q.value)), name
    name = "max_i |lambda_i(L~) - lambda_i(L)|"
    assert "dense eigvalsh" in qd[name].description and "banded" in qb[name].description
    # from_user changes one edge: a block of 2 rows, every other row of L~ - L zero
    assert f"{inp.n_nodes - 2:,} of {inp.n_nodes:,} rows zero" in qb["||L~ - L||_2"].description


def test_small_inputs_keep_the_dense_route():
    cert = claim("SP.weyl").evaluate(claim("SP.weyl").canonical_input(), backend="direct", tolerance="default")
    assert "dense eigvalsh (n = 4)" in cert.quantities[0].description


def test_disconnected_scene_with_absent_edges_on_the_banded_route(monkeypatch):
    edges, w, n = random_graph(11, 150, 150)
    edges = np.vstack([edges, [(n - 1, n - 2)]])
    w = np.r_[w, 0.0]
    w2 = w.copy()
    w2[-1] = 0.5  # an absent edge appears
    inp = PerturbationInput(edges, n, w, w2)
    c = claim("SP.weyl.corrected")
    dense = c.evaluate(inp, backend="direct", tolerance="default")
    _force_banded(monkeypatch)
    banded = c.evaluate(inp, backend="direct", tolerance="default")
    assert banded.decision.verdict is dense.decision.verdict is Verdict.HOLDS
    assert math.isclose(banded.measured, dense.measured, rel_tol=0, abs_tol=band_of(n, 10.0))


def test_over_the_time_limit_is_refused_by_name(monkeypatch):
    inp = claim("SP.weyl").from_user(geometric_scene(300))
    _force_banded(monkeypatch)
    monkeypatch.setattr(bs, "SPECTRA_MAX_S", 1e-9)
    ev = claim("SP.weyl").evaluate(inp, backend="direct", tolerance="default")
    assert ev.decision.verdict is Verdict.INCONCLUSIVE
    assert f"({len(inp.edges):,} edges, {inp.n_nodes:,} nodes)" in ev.decision.reason
    assert "size limit of 1e-09 s" in ev.decision.reason and "b = " in ev.decision.reason


def test_node_index_out_of_range_is_named():
    from certificates.errors import ClaimInputError

    with pytest.raises(ClaimInputError, match=r"edges: node indices must lie in \[0, n_nodes\)"):
        claim("SP.weyl").evaluate(PerturbationInput(np.array([[0, 5]]), 3, [1.0], [2.0]), backend="direct",
                                  tolerance="default")


def test_cost_model_follows_the_route():
    from certificates._internal import costs

    assert costs._BANDED_MIN_NODES == bs.BANDED_MIN_NODES  # copied, not imported
    at = {n: costs.estimate("SP.weyl", costs.InputSize(nodes=n, edges=3 * n, cycles=2 * n, state_dim=3))
          for n in (100, 499, 500, 3249)}
    # the dense side ends at the switch: memory and time drop there, then grow like n b ~ n^1.5 and n^2 b
    assert at[499].memory_bytes > at[500].memory_bytes and at[499].time_s > at[500].time_s
    assert at[3249].memory_bytes - at[500].memory_bytes < 64 * 2**20  # no dense n x n copy at 3,249 nodes
    assert "banded" in at[3249].dominant and "dsbev_2stage" in at[3249].dominant
