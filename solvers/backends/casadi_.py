"""The ``casadi:<plugin>`` backends: casadi's ``conic`` QP interface.

casadi solves ``min 1/2 x'Hx + g'x  s.t.  lba <= a x <= uba, lbx <= x <= ubx`` and returns
``lam_a`` and ``lam_x`` positive at an active upper side and negative at an active lower
side, with stationarity ``Hx + g + a'lam_a + lam_x = 0``: exactly our signs, so
``(y, z) = lam_a`` split by rows and ``z_box = lam_x``.

Traps handled here: plugins print (qpOASES a banner, OSQP its iterations) so printing is
switched off per plugin *and* the file descriptors are silenced around the call;
``error_on_fail`` is set to False so an infeasible problem returns a status instead of
raising; casadi's osqp plugin stacks identity rows for the bounds itself (we pass bounds as
``lbx/ubx``, never as rows); its proxqp plugin rebuilds the ProxQP solver on every call, so
its setup time is part of ``solve_time_s``. Tolerances map to each plugin's own options.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solvers.errors import InvalidOptionError
from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.cache import derived
from solvers._internal.native import native_call, silenced_fds
from solvers._internal.options import WarmStart
from solvers._internal.stacking import cached_two_sided
from solvers._internal.timing import stopwatch

__all__ = ["plugin_options", "solve_qp"]

_BIG = 1e20

# Native return statuses that mean the problem is unbounded below (dual infeasible).
_DUAL_INFEASIBLE = {
    "dual infeasible", "dual infeasible inaccurate", "PROXQP_DUAL_INFEASIBLE", "Unbounded",
    "QP_UNBOUNDED", "RET_QP_UNBOUNDED",
}
_PRIMAL_INFEASIBLE = {
    "primal infeasible", "primal infeasible inaccurate", "PROXQP_PRIMAL_INFEASIBLE",
    "Infeasible", "RET_QP_INFEASIBLE", "QP_INFEASIBLE",
}
_UNIFIED = {
    "SOLVER_RET_SUCCESS": Status.OPTIMAL,
    "SOLVER_RET_LIMITED": Status.MAX_ITER,
    "SOLVER_RET_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
}


def plugin_options(plugin: str, tolerance: Tolerance, max_iter: int | None) -> dict[str, Any]:
    """casadi conic options for ``plugin`` that aim at ``tolerance`` and print nothing."""
    eps = tolerance.tightest / 10
    opts: dict[str, Any] = {"error_on_fail": False, "print_time": False, "verbose": False}
    if plugin == "qpoases":
        opts.update({"printLevel": "none", "sparse": False})
        if max_iter is not None:
            opts["nWSR"] = max_iter
    elif plugin == "osqp":
        native = {"verbose": False, "eps_abs": eps, "eps_rel": eps, "polish": True,
                  "max_iter": max_iter if max_iter is not None else 20000}
        opts["osqp"] = native
    elif plugin == "proxqp":
        # The plugin cannot switch on ProxQP's duality-gap test, so complementarity is only
        # reached through a much tighter primal/dual eps.
        native = {"verbose": False, "eps_abs": eps * 1e-3, "eps_rel": 0.0,
                  "max_iter": max_iter if max_iter is not None else 10000}
        opts["proxqp"] = native
    elif plugin == "highs":
        native = {"output_flag": False, "primal_feasibility_tolerance": eps,
                  "dual_feasibility_tolerance": eps}
        if max_iter is not None:
            native["qp_iteration_limit"] = max_iter
        opts["highs"] = native
    elif plugin == "daqp":
        native = {"primal_tol": eps, "dual_tol": eps}
        if max_iter is not None:
            native["iter_limit"] = max_iter
        opts["daqp"] = native
    elif plugin == "qrqp":
        opts.update({"print_iter": False, "print_header": False, "print_info": False,
                     "print_lincomb": False, "constr_viol_tol": eps, "dual_inf_tol": eps})
        if max_iter is not None:
            opts["max_iter"] = max_iter
    else:
        raise InvalidOptionError(f"casadi plugin {plugin!r} is not supported", field="backend")
    return opts


def _dm(ca: Any, M: Any) -> Any:
    """A casadi DM with the sparsity of the CSC matrix ``M`` (built from its arrays; casadi's
    own conversion of a scipy matrix is far slower)."""
    M = M.tocsc()
    M.sort_indices()
    sparsity = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(sparsity, M.data.tolist())


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def _claim(plugin: str, stats: dict[str, Any]) -> Status:
    native = str(stats.get("return_status", ""))
    if plugin == "daqp":
        # DAQP exit flags: 1 optimal, 2 soft optimal, -1 infeasible, -3 unbounded, -4 limit.
        return {"1": Status.OPTIMAL, "2": Status.OPTIMAL, "-1": Status.PRIMAL_INFEASIBLE,
                "-3": Status.DUAL_INFEASIBLE, "-4": Status.MAX_ITER}.get(native, Status.ERROR)
    if plugin == "qpoases":
        # qpOASES says so in words ("... could not be solved due to infeasibility!").
        if "unboundedness" in native:
            return Status.DUAL_INFEASIBLE
        if "infeasibility" in native:
            return Status.PRIMAL_INFEASIBLE
    if native in _DUAL_INFEASIBLE:
        return Status.DUAL_INFEASIBLE
    if native in _PRIMAL_INFEASIBLE:
        return Status.PRIMAL_INFEASIBLE
    unified = str(stats.get("unified_return_status", ""))
    if unified == "SOLVER_RET_SUCCESS" and not stats.get("success", False):
        return Status.ERROR
    return _UNIFIED.get(unified, Status.ERROR)


def solve_qp(
    qp: QP,
    spec: BackendSpec,
    *,
    tolerance: Tolerance,
    warm_start: WarmStart | None,
    max_iter: int | None,
    time_limit_s: float | None,
    options: dict[str, Any],
) -> Solution:
    """Solve ``qp`` with casadi's ``conic`` and the plugin ``spec.variant``."""
    import casadi as ca

    plugin = str(spec.variant)
    # casadi 3.8's proxqp plugin copies ProxQP's z into lam_a by the row's index among *all*
    # rows instead of among the inequality rows, so with both kinds of rows its multipliers
    # belong to other constraints: the registry flags it (equalities_with_inequalities=False)
    # and solvers.solve refuses such problems before we get here.
    # casadi 3.8's qpoases plugin ignores lbx/ubx on a one-variable problem without constraint
    # rows (10 of 20 random 1-D problems came back at the unconstrained minimizer with
    # "Successful return"; n >= 2 was never affected): pass the bound as a row instead.
    bound_rows = (plugin == "qpoases" and qp.n == 1 and qp.n_eq + qp.n_ineq == 0
                  and bool(np.isfinite(qp.lb).any() or np.isfinite(qp.ub).any()))
    ts = cached_two_sided(qp, bounds_as_rows=bound_rows)
    opts = _merge(plugin_options(plugin, tolerance, max_iter), options)
    H, A = derived(qp, "casadi_matrices", lambda: (_dm(ca, qp.P), _dm(ca, ts.C)))
    args = {
        "h": H, "g": ca.DM(qp.q), "a": A,
        "lba": ca.DM(np.clip(ts.l, -_BIG, _BIG) if plugin == "qrqp" else ts.l),
        "uba": ca.DM(np.clip(ts.u, -_BIG, _BIG) if plugin == "qrqp" else ts.u),
        "lbx": ca.DM(np.full(qp.n, -np.inf) if bound_rows else qp.lb),
        "ubx": ca.DM(np.full(qp.n, np.inf) if bound_rows else qp.ub),
    }
    with silenced_fds():
        with stopwatch() as t_setup:
            solver = native_call(
                spec.name, ca.conic, "qp", plugin, {"h": H.sparsity(), "a": A.sparsity()}, opts
            )
        with stopwatch() as t_solve:
            out = native_call(spec.name, solver, **args)
        stats = dict(solver.stats())
    native = stats.get("return_status")
    claimed = _claim(plugin, stats)
    x = y = z = z_box = None
    if claimed in (Status.OPTIMAL, Status.MAX_ITER):
        x = np.array(out["x"], dtype=float).reshape(-1)
        lam_a = np.array(out["lam_a"], dtype=float).reshape(-1)
        y, z = lam_a[: qp.n_eq], lam_a[qp.n_eq: qp.n_eq + qp.n_ineq]
        z_box = np.array(out["lam_x"], dtype=float).reshape(-1)
        if bound_rows:  # the bound rows' multipliers are the bound multipliers (same sign rule)
            z_box[ts.bounded] += lam_a[qp.n_eq + qp.n_ineq:]
    iters = stats.get("iter_count")
    return make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        x=x, y=y, z=z, z_box=z_box,
        iterations=None if iters is None or iters < 0 else iters,
        setup_time_s=t_setup[0], solve_time_s=t_solve[0],
        info={"unified_return_status": stats.get("unified_return_status")},
    )
