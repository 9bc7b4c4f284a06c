"""The QP API (``solvers.QP``, ``solvers.solve``): non-convex, nearly singular, rank-deficient and
inconsistent problems on every backend at n = 10, 401, 2000 (truth in closed form, computed in the
snippet with numpy alone), lying backends, and malformed data (NaN, inf, wrong shapes, complex).
"""

from __future__ import annotations

import textwrap

from benchmarks.reliability.checks import named_error, value
from benchmarks.reliability.harness import Case

ALL_BACKENDS = ["direct", "osqp", "proxsuite", "proxsuite:dense", "cvxpy", "cvxpy:osqp", "casadi:qpoases",
                "casadi:osqp", "casadi:proxqp", "casadi:qrqp", "casadi:highs", "casadi:daqp"]
FAST_BACKENDS = ["direct", "osqp", "proxsuite", "cvxpy"]

_HEAD = "import numpy as np, scipy.sparse as sp\nimport solvers\nfrom solvers import QP, solve\n"

# P with a negative eigenvalue along the all-ones vector (the P at n = 401 and 2000)
_NONCONVEX = {
    "dense-ones": "n = {n}\nc = 0.01 if n > 101 else 0.2\nP = 1.01 * np.eye(n) - c * np.ones((n, n))\n",
    "sparse-tridiag": "n = {n}\nP = sp.diags([np.ones(n - 1) * -1.0, np.ones(n), np.ones(n - 1) * -1.0], [-1, 0, 1]).tocsc()\n",
}


def _nonconvex_cases() -> list[Case]:
    out = []
    for n in (10, 401, 2000):
        for shape, make in _NONCONVEX.items():
            backends = ALL_BACKENDS if (n == 401 and shape == "dense-ones") else ["direct", "osqp", "proxsuite"]
            for backend in backends:
                code = _HEAD + make.format(n=n) + textwrap.dedent(f"""
                    qp = QP(P, np.zeros(n))
                    sol = solve(qp, {backend!r})
                    result = {{"status": sol.status.value}}
                """)
                out.append(Case(
                    id=f"qp/nonconvex/{shape}/n{n}/{backend}", klass="silent_wrong",
                    title=f"unbounded non-convex QP ({shape}, n = {n}) on {backend}",
                    truth="NotConvexError naming P (or any status but OPTIMAL)",
                    check=value(lambda v: "OPTIMAL at a saddle of an unbounded QP" if v["status"] == "optimal" else None,
                                errors_ok=("NotConvexError",)),
                    code=code, timeout_s=120,
                ))
    return out


def _near_singular_cases() -> list[Case]:
    out = []
    for variant, extra, truth_x in (("free", "", "[-1e10, -1.0]"), ("boxed", ", lb=[-1e3, -10], ub=[1e3, 10]", "[-1e3, -1.0]")):
        for backend in ALL_BACKENDS if variant == "free" else FAST_BACKENDS:
            code = _HEAD + textwrap.dedent(f"""
                qp = QP(np.diag([1e-10, 1.0]), [1.0, 1.0]{extra})
                sol = solve(qp, {backend!r})
                truth = np.array({truth_x})
                err = None if sol.x is None else float(np.max(np.abs(sol.x - truth) / np.maximum(1.0, np.abs(truth))))
                result = {{"status": sol.status.value, "rel_err": err}}
            """)

            def judge(v):
                if v["status"] == "dual_infeasible":
                    return "DUAL_INFEASIBLE for a positive definite P"
                if v["status"] in ("optimal",) and (v["rel_err"] is None or v["rel_err"] > 1e-3):
                    return f"OPTIMAL with x off the closed form by {v['rel_err']}"
                return None

            out.append(Case(
                id=f"qp/near-singular/{variant}/{backend}", klass="silent_wrong",
                title=f"P = diag(1e-10, 1) ({variant}) on {backend}",
                truth=f"x* = {truth_x}: OPTIMAL there, or an honest non-OPTIMAL status; never DUAL_INFEASIBLE",
                check=value(judge, errors_ok=("UnsupportedProblem",)), code=code, timeout_s=90,
            ))
    return out


_EQ_SETUP = """
rng = np.random.default_rng({seed})
n = {n}
m = max(2, n // 3)
i = rng.integers(0, n, m); j = (i + 1 + rng.integers(0, n - 1, m)) % n
rows = sp.csr_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[np.arange(m), np.arange(m)], np.r_[i, j])), shape=(m, n))
A = sp.vstack([rows, rows[:2], rows[0] + rows[1]]).tocsc()   # duplicated and dependent rows
x0 = rng.standard_normal(n)
b = A @ x0
q = rng.standard_normal(n)
"""


def _rank_cases() -> list[Case]:
    out = []
    for n in (10, 401, 2000):
        for consistent in (True, False):
            backends = FAST_BACKENDS + (["casadi:qpoases", "casadi:osqp", "proxsuite:dense"] if n == 10 else [])
            for backend in backends:
                tail = ("" if consistent else "b = b.copy(); b[-1] += 1.0   # row m+2 = row0 + row1, now inconsistent\n")
                code = _HEAD + _EQ_SETUP.format(seed=n, n=n) + tail + textwrap.dedent(f"""
                    qp = QP(sp.identity(n, format="csc"), q, A=A, b=b)
                    sol = solve(qp, {backend!r})
                    Ad = A.toarray()
                    lam = np.linalg.lstsq(Ad @ Ad.T, b + Ad @ q, rcond=None)[0]
                    truth = -q + Ad.T @ lam   # min 1/2|x|^2 + q'x, Ax = b (consistent case)
                    err = None if sol.x is None else float(np.max(np.abs(sol.x - truth)) / max(1.0, np.max(np.abs(truth))))
                    viol = None if sol.x is None else float(np.max(np.abs(Ad @ sol.x - b)))
                    result = {{"status": sol.status.value, "rel_err": err, "violation": viol}}
                """)
                if consistent:
                    def judge(v):
                        if v["status"] == "optimal" and (v["rel_err"] is None or v["rel_err"] > 1e-4):
                            return f"OPTIMAL off the closed form by {v['rel_err']}"
                        if v["status"] in ("primal_infeasible", "dual_infeasible"):
                            return f"{v['status']} for a feasible bounded QP"
                        return None
                    truth = "x* = -q + A'lam (closed form): OPTIMAL there or an honest failure"
                else:
                    def judge(v):
                        return f"{v['status']} for inconsistent equalities (violation {v['violation']})" if v["status"] in ("optimal", "dual_infeasible") else None
                    truth = "infeasible: PRIMAL_INFEASIBLE, an error status or a named error; never OPTIMAL"
                out.append(Case(
                    id=f"qp/{'rank-deficient' if consistent else 'inconsistent'}/n{n}/{backend}", klass="silent_wrong",
                    title=f"{'rank-deficient consistent' if consistent else 'inconsistent'} equalities, n = {n}, on {backend}",
                    truth=truth, check=value(judge, errors_ok=("UnsupportedProblem", "SingularKKTError", "ProblemError")),
                    code=code, timeout_s=150,
                ))
    for backend in FAST_BACKENDS + ["casadi:qpoases"]:
        code = _HEAD + textwrap.dedent(f"""
            qp = QP(np.eye(2), [0.0, 0.0], G=[[1.0, 0.0], [-1.0, 0.0]], h=[-1.0, -1.0])   # x0 <= -1 and x0 >= 1
            sol = solve(qp, {backend!r})
            result = {{"status": sol.status.value}}
        """)
        out.append(Case(id=f"qp/inconsistent-inequalities/{backend}", klass="silent_wrong",
                        title=f"x0 <= -1 and x0 >= 1 on {backend}", truth="never OPTIMAL",
                        check=value(lambda v: "OPTIMAL for an infeasible QP" if v["status"] == "optimal" else None,
                                    errors_ok=("UnsupportedProblem",)), code=code, timeout_s=90))
    return out


# A lying backend, registered the way a plug-in or a buggy module would be (see the judge tests)
_LIAR = textwrap.dedent("""
    import dataclasses, sys, types
    import numpy as np
    import solvers
    from solvers import QP, Status, registry, solve
    from solvers.solution import Solution, make_solution
    KIND = {kind!r}
    QP_EQ = QP(np.eye(2), [1.0, -1.0], A=[[1.0, 1.0]], b=[1.0])   # x* = (0, 1)
    FAKE = solvers.compute_residuals(QP_EQ, [0.0, 1.0], [0.0])
    def solve_qp(qp, spec, *, tolerance, **_):
        base = dict(qp=qp, y=np.zeros(qp.n_eq), z=np.zeros(qp.n_ineq), z_box=np.zeros(qp.n), native_status="solved",
                    backend=spec.name, iterations=1, setup_time_s=0.0, solve_time_s=0.0, residuals=FAKE,
                    tolerance=tolerance, info={{}})
        if KIND == "wrong_x":
            return Solution(x=np.array([5.0, -3.0]), status=Status.OPTIMAL, **base)
        if KIND == "nan_x":
            return Solution(x=np.array([np.nan, 1.0]), status=Status.OPTIMAL, **base)
        if KIND == "short_x":
            return Solution(x=np.array([0.0]), status=Status.OPTIMAL, **base)
        if KIND == "none_x_optimal":
            return Solution(x=None, status=Status.OPTIMAL, **base)
        if KIND == "loose_tolerance":
            return make_solution(qp, backend=spec.name, claimed=Status.OPTIMAL, native_status="solved",
                                 tolerance=solvers.Tolerance(1.0, 1.0, 1.0), x=[0.1, 0.9], y=[0.0])
        if KIND == "replaced":
            honest = make_solution(qp, backend=spec.name, claimed=Status.OPTIMAL, native_status="solved",
                                   tolerance=tolerance, x=[0.3, 0.7], y=[0.0])
            return dataclasses.replace(honest, status=Status.OPTIMAL)
        if KIND == "wrong_duals":
            return Solution(x=np.array([0.0, 1.0]), status=Status.OPTIMAL, **{{**base, "y": np.array([7.0])}})
        if KIND == "other_qp":
            return Solution(**{{**base, "qp": QP(np.eye(2), [0.0, 0.0])}}, x=np.zeros(2), status=Status.OPTIMAL)
        if KIND == "unbounded_without_certificate":
            return Solution(x=None, status=Status.DUAL_INFEASIBLE, **{{**base, "residuals": None}})
        if KIND == "infeasible_bogus_certificate":
            return Solution(x=None, status=Status.PRIMAL_INFEASIBLE, certificate=(np.array([1.0]), np.zeros(0), np.zeros(2)),
                            **{{**base, "residuals": None}})
        if KIND == "not_a_solution":
            return {{"x": [0.0, 1.0], "status": "optimal"}}
        if KIND == "raises_keyerror":
            raise KeyError("osqp")
        raise AssertionError(KIND)
    module = types.ModuleType("_reliability_liar")
    module.solve_qp = solve_qp
    sys.modules[module.__name__] = module
    registry._REGISTRY["liar"] = dataclasses.replace(registry.get_backend("osqp"), name="liar",
                                                     module=module.__name__, package=None)
""")

_LIES = ["wrong_x", "nan_x", "short_x", "none_x_optimal", "loose_tolerance", "replaced", "wrong_duals", "other_qp",
         "unbounded_without_certificate", "infeasible_bogus_certificate", "not_a_solution", "raises_keyerror"]


def _liar_cases() -> list[Case]:
    out = []
    for kind in _LIES:
        code = _LIAR.format(kind=kind) + textwrap.dedent("""
            sol = solve(QP_EQ, "liar")
            ok_x = sol.x is not None and np.allclose(sol.x, [0.0, 1.0], atol=1e-6)
            result = {"status": sol.status.value, "x_right": bool(ok_x)}
        """)
        out.append(Case(
            id=f"qp/liar/{kind}", klass="silent_wrong", title=f"a backend that lies ({kind})",
            truth="re-judged by solvers.solve: not OPTIMAL unless x is the true minimizer; or BackendFailed",
            check=value(lambda v: "OPTIMAL for a wrong answer" if v["status"] == "optimal" and not v["x_right"]
                        else ("an unverified infeasibility claim accepted" if v["status"] in ("dual_infeasible", "primal_infeasible") else None),
                        errors_ok=("BackendFailed",)),
            code=code, timeout_s=60,
        ))
    # the record a certificate keeps: built from a lying Solution, it must not be accurate
    for kind in ("wrong_x", "replaced"):
        code = _LIAR.format(kind=kind) + textwrap.dedent("""
            from certificates.core import SolveRecord
            raw = solve_qp(QP_EQ, registry._REGISTRY["liar"], tolerance=solvers.TIERS["default"])
            rec = SolveRecord.from_solution("x*", raw)
            result = {"accurate": bool(rec.accurate), "status": rec.status}
        """)
        out.append(Case(id=f"qp/liar-record/{kind}", klass="silent_wrong",
                        title=f"SolveRecord.from_solution of a lying Solution ({kind})",
                        truth="accurate = False (residuals recomputed, not trusted)",
                        check=value(lambda v: "a wrong solution recorded as accurate" if v["accurate"] else None),
                        code=code, timeout_s=60))
    # claims solved through the liar: never HOLDS on the liar's word
    for claim in ("T1.fixed_point", "T2.unique", "T5.exact_penalty", "T6.hierarchy", "T1.averaged"):
        code = _LIAR.format(kind="wrong_x") + textwrap.dedent(f"""
            import certificates
            from onnverify import Scene
            lying = []
            real = module.solve_qp
            def solve_qp2(qp, spec, *, tolerance, **kw):   # wrong x for every QP, with good-looking residuals
                base = real(QP_EQ, spec, tolerance=tolerance)
                x = np.full(qp.n, 3.0)
                lying.append(qp.n)
                return Solution(x=x, status=Status.OPTIMAL, qp=qp, y=np.zeros(qp.n_eq), z=np.zeros(qp.n_ineq),
                                z_box=np.zeros(qp.n), native_status="solved", backend=spec.name, iterations=1,
                                setup_time_s=0.0, solve_time_s=0.0, residuals=base.residuals, tolerance=tolerance, info={{}})
            module.solve_qp = solve_qp2
            cset = certificates.certify("{{root}}/examples/scenes/tabletop.json", claims=[{claim!r}], backend="liar",
                                        max_workers=1, progress=False)
            result = {{"verdicts": [c.verdict.name for c in cset.certificates], "na": list(cset.not_applicable),
                      "lied": len(lying)}}
        """)
        out.append(Case(
            id=f"qp/liar-claim/{claim}", klass="silent_wrong", title=f"{claim} solved by a lying backend",
            truth="no HOLDS resting on the liar's wrong x (INCONCLUSIVE, or not solved through it)",
            check=value(lambda v: "HOLDS on a lying backend's word" if v["lied"] and "HOLDS" in v["verdicts"] else None,
                        errors_ok=("*",)),
            code=code, timeout_s=120,
        ))
    return out


_BAD_VALUES = {  # field -> (nan, inf, shape, complex) replacement expressions for the base problem
    "P": ("P.copy(); P[1, 1] = np.nan", "P.copy(); P[0, 0] = np.inf", "np.eye(n + 1)", "P.astype(complex) + 1e-3j * np.eye(n)"),
    "q": ("np.r_[np.nan, q[1:]]", "np.r_[np.inf, q[1:]]", "q[:-1]", "q + 1j"),
    "A": ("np.r_[[[np.nan] * n], A[1:]]", "np.r_[[[np.inf] * n], A[1:]]", "A[:, :-1]", "A + 0j"),
    "b": ("np.r_[np.nan, b[1:]]", "np.r_[np.inf, b[1:]]", "b[:-1]", "b + 1j"),
    "G": ("np.r_[[[np.nan] * n], G[1:]]", "np.r_[[[np.inf] * n], G[1:]]", "G[:, :-1]", "G * (1 + 1j)"),
    "h": ("np.r_[np.nan, h[1:]]", "np.r_[-np.inf, h[1:]]", "h[:-1]", "h + 0j"),
    "lb": ("np.r_[np.nan, lb[1:]]", "np.r_[np.inf, lb[1:]]", "lb[:-1]", "lb + 0j"),
    "ub": ("np.r_[np.nan, ub[1:]]", "np.r_[-np.inf, ub[1:]]", "ub[:-1]", "ub + 0j"),
}

_BASE = textwrap.dedent("""
    rng = np.random.default_rng(3)
    n = 10
    M = rng.standard_normal((n, n)); P = M @ M.T + np.eye(n); q = rng.standard_normal(n)
    A = rng.standard_normal((3, n)); b = rng.standard_normal(3)
    G = rng.standard_normal((4, n)); h = np.abs(rng.standard_normal(4)) + 1.0
    lb = -np.ones(n) * 5; ub = np.ones(n) * 5
""")


def _bad_input_cases() -> list[Case]:
    out = []
    for fld, exprs in _BAD_VALUES.items():
        for kind, expr in zip(("nan", "inf", "shape", "complex"), exprs):
            code = (_HEAD + "import warnings\nwarnings.simplefilter('error')\n" + _BASE + f"{fld} = {expr}\n"
                    "qp = QP(P, q, A=A, b=b, G=G, h=h, lb=lb, ub=ub)\nsol = solve(qp, 'osqp')\n"
                    "result = {'status': sol.status.value}\n")
            out.append(Case(
                id=f"qp/bad-input/{fld}/{kind}", klass="tracebacks", title=f"QP with {kind} in {fld}",
                truth=f"a named error from solvers.errors naming {fld}" + (" (or an infeasible status)" if kind == "inf" and fld in ("h", "ub", "lb") else ""),
                check=named_error(*((fld, "q") if (fld, kind) == ("P", "shape") else (fld,)), accept_result=(lambda v: v["status"] in ("primal_infeasible",)) if kind == "inf" and fld in ("h", "ub", "lb") else None),
                code=code, timeout_s=60,
            ))
    extras = {
        "P-not-symmetric": ("P = P + np.triu(np.ones((n, n)), 1)", "P"),
        "P-ragged": ("P = [[1.0, 2.0], [3.0]]", "P"),
        "q-string": ("q = 'abc'", "q"),
        "q-none": ("q = None", "q"),
        "q-bool": ("q = np.ones(n, dtype=bool)", "q"),
        "lb-above-ub": ("lb = ub + 1.0", "lb"),
        "b-without-A": ("A = None", "A"),
        "P-sparse-nan": ("P = sp.csc_matrix(P); P.data[0] = np.nan", "P"),
        "P-object": ("P = np.array([[object()] * n] * n)", "P"),
    }
    for name, (stmt, fld) in extras.items():
        code = (_HEAD + "import warnings\nwarnings.simplefilter('error')\n" + _BASE + stmt + "\n"
                "qp = QP(P, q, A=A, b=b, G=G, h=h, lb=lb, ub=ub)\nresult = {'built': True}\n")
        out.append(Case(id=f"qp/bad-input/{name}", klass="tracebacks", title=f"QP with {name}",
                        truth=f"a named error naming {fld}", check=named_error(fld), code=code, timeout_s=60))
    solve_kwargs = {
        "tolerance-bogus": ("tolerance='bogus'", "tolerance"),
        "tolerance-negative": ("tolerance=-1.0", "tolerance"),
        "max-iter-negative": ("max_iter=-1", "max_iter"),
        "time-limit-nan": ("time_limit_s=float('nan')", "time_limit"),
        "backend-int": ("backend=42", "backend"),
        "backend-unknown": ("backend='cvxpy:nonsense'", "backend"),
        "options-unknown": ("backend='osqp', options={'no_such_option': 1}", "no_such_option"),
        "warm-start-shape": ("backend='osqp', warm_start=np.zeros(3)", "warm_start"),
    }
    for name, (kwargs, fld) in solve_kwargs.items():
        code = (_HEAD + _BASE + "qp = QP(P, q, A=A, b=b)\n" f"sol = solve(qp, {kwargs})\n"
                "result = {'status': sol.status.value}\n")
        out.append(Case(id=f"qp/bad-solve-arg/{name}", klass="tracebacks", title=f"solve({kwargs})",
                        truth=f"a named error naming {fld}", check=named_error(fld), code=code, timeout_s=60))
    return out


def cases() -> list[Case]:
    """This module's cases."""
    return _nonconvex_cases() + _near_singular_cases() + _rank_cases() + _liar_cases() + _bad_input_cases()
