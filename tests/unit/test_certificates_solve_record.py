"""A SolveRecord judges a solution from the QP data, never from what the solution says of itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

import solvers
from certificates import SolveRecord, Verdict, decide, Rigor


def _qp() -> solvers.QP:
    # min 1/2 ||x||^2 - 1'x  s.t.  x_0 + x_1 = 1: the minimizer is (1/2, 1/2), y = 1/2
    return solvers.QP(P=sp.identity(2, format="csc"), q=-np.ones(2), A=sp.csc_matrix(np.ones((1, 2))), b=np.ones(1))


def test_a_lying_solution_is_not_accurate_whatever_it_stores():
    good = solvers.solve(_qp(), backend="direct")
    assert SolveRecord.from_solution("x*", good).accurate
    # the same object with a wrong point but the old residuals and OPTIMAL status kept
    liar = dataclasses.replace(good, x=np.array([3.0, -2.0]))
    assert liar.residuals is good.residuals and liar.status is solvers.Status.OPTIMAL
    record = SolveRecord.from_solution("x*", liar)
    assert not record.accurate and record.status == "INACCURATE"
    # (3, -2) is feasible, so only the recomputed stationarity can catch it
    assert record.residuals["primal_rel"] == 0.0 and record.residuals["stationarity_rel"] > 1e-3
    d = decide(measured=0.0, bound=1.0, band=1e-9, rigor=Rigor.NUMERICAL, solutions=(record,))
    assert d.verdict is Verdict.INCONCLUSIVE  # a HOLDS can never rest on it


def test_a_solution_without_a_point_is_not_accurate():
    good = solvers.solve(_qp(), backend="direct")
    record = SolveRecord.from_solution("x*", dataclasses.replace(good, x=None))
    assert not record.accurate
