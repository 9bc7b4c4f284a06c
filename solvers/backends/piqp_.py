"""The ``piqp`` and ``piqp:dense`` backends: PIQP (proximal interior point; Schwan, Jiang, Kuhn
and Jones 2023), sparse or dense.

PIQP takes ``min 1/2 x'Px + c'x  s.t.  Ax = b, h_l <= Gx <= h_u, x_l <= x <= x_u`` and returns
``y`` and the nonnegative multipliers ``z_l, z_u`` (rows of ``G``) and ``z_bl, z_bu`` (bounds)
with stationarity ``Px + c + A'y + G'(z_u - z_l) + (z_bu - z_bl) = 0``; ours has one signed
multiplier per side, so ``y = y``, ``z = z_u - z_l`` and ``z_box = z_bu - z_bl`` (with
``h_l = -inf``, ``z_l = 0``). Infinite bounds are passed as they are (PIQP's own "no bound").

Tolerance mapping: ``eps_abs = eps_rel = tightest / 10`` and PIQP's duality-gap test switched on
with the same bound; the answer is then re-judged by our residuals like every backend's.
PIQP has no time limit, no warm start in its Python interface, and no explicit infeasibility
certificate: on PIQP_PRIMAL_INFEASIBLE its (diverging) multipliers are offered as the Farkas
certificate, on PIQP_DUAL_INFEASIBLE its ``x`` as the direction, and either is verified from
the data (or replaced by one :mod:`solvers` computes) before the claim stands.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solvers.problem import QP
from solvers.registry import BackendSpec
from solvers.solution import Solution, Status, make_solution
from solvers.tolerance import Tolerance
from solvers._internal.cache import derived
from solvers._internal.native import native_call
from solvers._internal.options import WarmStart
from solvers._internal.timing import stopwatch

__all__ = ["native_settings", "solve_qp"]

_STATUS = {
    "PIQP_SOLVED": Status.OPTIMAL,
    "PIQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "PIQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "PIQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    # PIQP_NUMERICS, PIQP_UNSOLVED, PIQP_INVALID_SETTINGS: ERROR (the default)
}


def native_settings(tolerance: Tolerance, max_iter: int | None) -> dict[str, Any]:
    """PIQP settings that aim at ``tolerance`` (before the user's ``options=`` override)."""
    eps = tolerance.tightest / 10
    return {
        "verbose": False,
        "eps_abs": eps,
        "eps_rel": eps,
        "check_duality_gap": True,
        "eps_duality_gap_abs": eps,
        "eps_duality_gap_rel": eps,
        "max_iter": max_iter if max_iter is not None else 500,
    }


def _configure(settings: Any, values: dict[str, Any]) -> None:
    from solvers.errors import InvalidOptionError

    for key, value in values.items():
        if not hasattr(settings, key):
            raise InvalidOptionError(f"options[{key!r}]: not a PIQP setting", field="options")
        setattr(settings, key, value)


def _native_data(qp: QP, dense: bool) -> tuple[Any, ...]:
    """``(P_upper, A, G)`` in the form PIQP takes (CSC, upper triangle of ``P``; or dense)."""
    import scipy.sparse as sp

    if dense:
        return qp.P.toarray(), qp.A.toarray(), qp.G.toarray()
    return sp.triu(qp.P, format="csc"), qp.A.tocsc(), qp.G.tocsc()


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
    """Solve ``qp`` with PIQP (``spec.variant`` is ``"sparse"`` or ``"dense"``); see
    :func:`solvers.solve`. ``warm_start`` and ``time_limit_s`` are refused before this by the
    capability flags."""
    import piqp

    dense = spec.variant == "dense"
    P, A, G = derived(qp, f"piqp:{spec.variant}", lambda: _native_data(qp, dense))
    settings = native_settings(tolerance, max_iter)
    settings.update(options)
    with stopwatch() as t_setup:
        solver = piqp.DenseSolver() if dense else piqp.SparseSolver()
        _configure(solver.settings, settings)
        native_call(spec.name, solver.setup, P, qp.q, A, qp.b, G, None, qp.h, qp.lb, qp.ub)
    with stopwatch() as t_solve:
        native_call(spec.name, solver.solve)
    res = solver.result
    native = res.info.status.name
    claimed = _STATUS.get(native, Status.ERROR)
    x = y = z = z_box = certificate = None
    if claimed in (Status.OPTIMAL, Status.MAX_ITER):
        x, y, z, z_box = _point(res)
    elif claimed is Status.PRIMAL_INFEASIBLE:
        certificate = _point(res)[1:]
    elif claimed is Status.DUAL_INFEASIBLE:
        certificate = np.array(res.x)
    return make_solution(
        qp, backend=spec.name, claimed=claimed, native_status=native, tolerance=tolerance,
        x=x, y=y, z=z, z_box=z_box, certificate=certificate, iterations=int(res.info.iter),
        setup_time_s=t_setup[0], solve_time_s=t_solve[0],
        info={"native_setup_time_s": float(res.info.setup_time),
              "native_solve_time_s": float(res.info.solve_time),
              "native_duality_gap": float(res.info.duality_gap)},
    )


def _point(res: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, z, z_box)`` in our signs from PIQP's result."""
    z = np.array(res.z_u) - np.array(res.z_l)
    z_box = np.array(res.z_bu) - np.array(res.z_bl)
    return np.array(res.x), np.array(res.y), z, z_box
