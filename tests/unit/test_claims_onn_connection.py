"""Theorem 2 certificates on inputs whose answers follow from mathematics stated here.

Triangle with d = 2 and transforms (I, I, R): the cycle holonomy is R, so
dim ker L_conn = dim ker(R - I): 2 for R = I, 0 for a rotation by 90 degrees, 1 for a reflection.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings

import certificates
from certificates import Verdict
from certificates.catalog.onn_connection import ConnectionInput, canonical_connection_scene, connection_inputs
from certificates.errors import ClaimInputError
from onnverify.scene import Scene


def triangle(R):
    eye = np.eye(2)
    return Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("a", "c")],
                 transforms=[eye, eye, R], offsets=[[1.0, 0.0], [0.0, 1.0], [0.5, -0.5]])


def line1d(*, weight=1.0, anchors=None):
    """d = 1, T = I on a triangle: ker L_conn = constants."""
    return Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("a", "c")],
                 offsets=[[1.0], [0.0], [0.5]], edge_weights=[weight] * 3, anchors=anchors)


ROT90 = np.array([[0.0, -1.0], [1.0, 0.0]])
REFLECT = np.diag([1.0, -1.0])


@pytest.mark.parametrize("R, dim", [(np.eye(2), 2), (ROT90, 0), (REFLECT, 1)])
def test_kernel_dim_is_dim_ker_of_holonomy_minus_identity(R, dim):
    cert = certificates.check("T2.kernel_dim", ConnectionInput(triangle(R)))
    assert cert.measured == dim == 2 - np.linalg.matrix_rank(R - np.eye(2))
    assert cert.verdict is (Verdict.HOLDS if dim == 2 else Verdict.REFUTED)
    if dim != 2:
        assert cert.rigor is certificates.Rigor.EXACT


def test_kernel_dim_disconnected_is_assumptions_unmet():
    scene = Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("c", "d")], states=[[0.0]] * 4)
    cert = certificates.check("T2.kernel_dim", ConnectionInput(scene))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET


def test_unique_holds_with_default_anchor_and_fails_with_a_full_rank_anchor_outside_the_kernel():
    good = certificates.check("T2.unique", ConnectionInput(line1d()))
    assert good.verdict is Verdict.HOLDS and good.measured == 0
    # A = e_a - e_b has full row rank r = 1 = d, but annihilates the constants (ker L_conn).
    bad = certificates.check("T2.unique", ConnectionInput(line1d(anchors=(sp.csr_array(np.array([[1.0, -1.0, 0.0]])), [0.0]))))
    assert bad.verdict is Verdict.REFUTED and bad.measured == 1 and bad.rigor is certificates.Rigor.EXACT
    crossing = certificates.check("T2.unique", ConnectionInput(line1d(anchors=(sp.csr_array(np.array([[1.0, -0.5, 0.0]])), [0.0]))))
    assert crossing.verdict is Verdict.HOLDS  # (1, -1/2, 0) . (1, 1, 1) != 0


def test_unique_rank_deficient_anchors_is_assumptions_unmet():
    A = sp.csr_array(np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    cert = certificates.check("T2.unique", ConnectionInput(line1d(anchors=(A, [0.0, 0.0]))))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET


@pytest.mark.parametrize("s", [1.0, 1e-2])
def test_sensitivity_scales_as_one_over_s_while_kappa_does_not(s):
    A = sp.csr_array(np.array([[s, 0.0, 0.0]]))
    ref = certificates.check("T2.sensitivity", ConnectionInput(line1d(anchors=(sp.csr_array(np.array([[1.0, 0, 0]])), [0.0]))))
    cert = certificates.check("T2.sensitivity", ConnectionInput(line1d(weight=s, anchors=(A, [0.0]))))
    # K(s) = s K(1): the condition number is invariant and the worst gain is multiplied by 1/s.
    assert cert.bound == pytest.approx(ref.bound, rel=1e-9)
    assert cert.measured == pytest.approx(ref.measured / s, rel=1e-6)
    assert cert.quantity("worst_gain").value == pytest.approx(ref.quantity("worst_gain").value / s, rel=1e-9)
    # REFUTED only when the ratio exceeds every reading of kappa (the largest is the bound).
    if cert.measured > 1.01 * cert.bound:
        assert cert.verdict is Verdict.REFUTED
    else:
        assert cert.verdict is not Verdict.REFUTED
    assert (s < 1) == (cert.verdict is Verdict.REFUTED)


def test_sensitivity_inaccurate_solve_is_inconclusive(monkeypatch):
    import solvers
    from solvers.solution import Status, make_solution

    real = solvers.solve

    def corrupted(qp, backend="direct", **kw):
        sol = real(qp, backend, **kw)
        return make_solution(qp, backend="corrupted", claimed=Status.OPTIMAL, native_status="solved",
                             tolerance=kw.get("tolerance", "default"), x=np.asarray(sol.x) + 0.3, y=sol.y)

    monkeypatch.setattr(solvers, "solve", corrupted)
    cert = certificates.check("T2.sensitivity", ConnectionInput(line1d(weight=1e-2, anchors=(sp.csr_array(np.array([[1e-2, 0, 0]])), [0.0]))))
    assert cert.verdict is Verdict.INCONCLUSIVE


def test_gauge_invariance_orthogonal_holds_general_fails():
    scene = triangle(ROT90)
    th = 0.7
    Q = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    ortho = certificates.check("T2.gauge_invariance", ConnectionInput(scene, gauge=np.array([Q, Q.T, REFLECT])))
    assert ortho.verdict is Verdict.HOLDS
    general = certificates.check("T2.gauge_invariance", ConnectionInput(scene))
    assert general.verdict is Verdict.REFUTED and general.rigor is certificates.Rigor.EXACT


@pytest.mark.parametrize("c, verdict", [(1.0, Verdict.HOLDS), (1.1, Verdict.REFUTED), (-1.0, Verdict.HOLDS)])
def test_gauge_invariance_scalar_gauge_closed_form(c, verdict):
    # g_i = c I for every node: Phi_g(g.f) = c^2 Phi(f).
    scene = triangle(ROT90)
    f = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.8]])
    cert = certificates.check("T2.gauge_invariance", ConnectionInput(scene, gauge=np.array([c * np.eye(2)] * 3), f=f))
    phi = cert.quantity("Phi_f").value
    assert cert.quantity("Phi_g_gf").value == pytest.approx(c * c * phi, rel=1e-12)
    assert cert.measured == pytest.approx(abs(c * c - 1) * phi / max(1.0, phi), abs=1e-12)
    assert cert.verdict is verdict


@pytest.mark.parametrize("claim_id", ["T2.kernel_dim", "T2.unique", "T2.sensitivity", "T2.gauge_invariance"])
def test_replay_reproduces(claim_id):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, claim.canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured


@pytest.mark.parametrize("kwargs, match", [
    ({"scene": 3}, "scene: expected an onnverify.Scene"),
    ({"scene": canonical_connection_scene(), "gauge": np.eye(2)}, "gauge: expected finite shape"),
    ({"scene": canonical_connection_scene(), "f": [1.0, 2.0]}, "f: expected 6 finite numbers"),
    ({"scene": canonical_connection_scene(), "delta_b": [np.nan] * 6}, "delta_b: expected finite"),
])
def test_bad_inputs(kwargs, match):
    with pytest.raises(ClaimInputError, match=match):
        ConnectionInput(**kwargs)


@settings(max_examples=10, deadline=None)
@given(connection_inputs())
def test_property_kernel_dim_agrees_with_layer_and_gauge_bounds_hold(inp):
    cert = certificates.check("T2.kernel_dim", inp)
    assert cert.quantity("kernel_dim_svd").value == cert.quantity("kernel_dim_holonomy").value
    g = certificates.check("T2.gauge_invariance", inp)
    lo, hi = g.quantity("lower_bound").value, g.quantity("upper_bound").value
    val = g.quantity("Phi_g_gf").value
    assert lo * (1 - 1e-9) - 1e-12 <= val <= hi * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("s", [1.0, 1e-2, 1e2])
def test_sensitivity_corrected_is_scale_free(s):
    A = sp.csr_array(np.array([[s, 0.0, 0.0]]))
    cert = certificates.check("T2.sensitivity.corrected", ConnectionInput(line1d(weight=s, anchors=(A, [0.0]))))
    assert cert.verdict is Verdict.HOLDS and cert.measured <= cert.bound
    plain = certificates.check("T2.sensitivity", ConnectionInput(line1d(weight=s, anchors=(A, [0.0]))))
    # every reading of kappa is >= 1 and scale invariant; the gain is 1/s times that at s = 1 (= 1 here)
    assert plain.quantity("kappa_min").value >= 1 - 1e-12
    assert plain.verdict is {1e-2: Verdict.REFUTED, 1.0: Verdict.INCONCLUSIVE, 1e2: Verdict.HOLDS}[s]


def test_kernel_dim_layer_disagreeing_with_svd_is_inconclusive(monkeypatch):
    import dataclasses

    from onnverify.programs.connection import ConnectionProgram

    real = ConnectionProgram.diagnostics

    def wrong(self, **kw):
        return dataclasses.replace(real(self, **kw), kernel_dim=2)

    monkeypatch.setattr(ConnectionProgram, "diagnostics", wrong)
    # Where the exact rank is affordable it decides, whatever the layer says.
    exact = certificates.check("T2.kernel_dim", ConnectionInput(triangle(ROT90)))  # truly 0
    assert exact.verdict is Verdict.REFUTED and exact.measured == 0 and exact.rigor is certificates.Rigor.EXACT
    assert exact.quantity("kernel_dim_holonomy").value == 2
    # Above that size the float counts must agree, else the verdict is INCONCLUSIVE.
    from certificates.catalog import _onn_common

    monkeypatch.setattr(_onn_common, "exact_allowed", lambda n: False)
    cert = certificates.check("T2.kernel_dim", ConnectionInput(triangle(ROT90)))
    assert cert.verdict is Verdict.INCONCLUSIVE
