"""The table of backends: names, capability flags, and deferred imports.

A backend is a module under :mod:`solvers.backends` (or :mod:`solvers.direct`) with a
function ``solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options)``
returning a :class:`solvers.Solution`. Its third-party package is probed with
``importlib.util.find_spec`` and only imported when the backend runs, so that listing the
backends never imports osqp, casadi or cvxpy.

Other distributions add backends through the entry-point group ``onnverify.backends``
(:mod:`solvers._internal.plugins`); every function here includes them.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from dataclasses import dataclass, fields
from types import ModuleType

from solvers.errors import BackendNotInstalled, UnknownBackend

__all__ = [
    "BackendSpec",
    "Capabilities",
    "all_backends",
    "available_backends",
    "backend_aliases",
    "backend_table",
    "get_backend",
    "is_installed",
    "load_backend",
    "resolve_backend",
]


@dataclass(frozen=True)
class Capabilities:
    """What a backend can do. A problem that needs a missing flag raises ``UnsupportedProblem``.

    Attributes:
        inequalities: handles ``G x <= h``.
        bounds: handles ``lb <= x <= ub``.
        warm_start: uses ``warm_start=`` (a previous Solution or a primal guess).
        sparse: works on sparse data without densifying it.
        duals: returns multipliers ``y, z, z_box``.
        infeasibility_detection: reports PRIMAL_/DUAL_INFEASIBLE (else it may return ERROR,
            MAX_ITER or INACCURATE on such problems).
        rank_deficient_equalities: solves problems whose ``A`` has redundant consistent rows.
        time_limit: honours ``time_limit_s=``.
        max_n: largest number of variables accepted (dense or active-set solvers whose cost
            grows like ``n^3``), ``None`` for no limit; a larger problem raises
            ``UnsupportedProblem`` instead of running for minutes.
        equalities_with_inequalities: handles ``A x = b`` and ``G x <= h`` in one problem.
    """

    inequalities: bool
    bounds: bool
    warm_start: bool
    sparse: bool
    duals: bool
    infeasibility_detection: bool
    rank_deficient_equalities: bool
    time_limit: bool
    max_n: int | None = None
    equalities_with_inequalities: bool = True


@dataclass(frozen=True)
class BackendSpec:
    """One registered backend: ``name`` (``"casadi:qpoases"``), its module, the package it
    needs (``package`` for ``find_spec``, ``pip`` for the install hint), the native solver
    variant it selects (``variant``), its :class:`Capabilities` (``capabilities``), and a
    one-line ``description`` for listings."""

    name: str
    module: str
    package: str | None
    pip: str | None
    variant: str | None
    capabilities: Capabilities
    description: str


def _caps(**kw: object) -> Capabilities:
    return Capabilities(**kw)


_ITERATIVE = dict(
    inequalities=True, bounds=True, sparse=True, duals=True, rank_deficient_equalities=True
)

_SPECS: list[BackendSpec] = [
    BackendSpec(
        "direct", "solvers.direct", None, None, "splu",
        _caps(inequalities=False, bounds=False, warm_start=False, sparse=True, duals=True,
              infeasibility_detection=False, rank_deficient_equalities=False, time_limit=False),
        "sparse LU of the KKT matrix (SuperLU); equality-constrained problems only; the reference",
    ),
    BackendSpec(
        "osqp", "solvers.backends.osqp_", "osqp", "osqp", None,
        _caps(warm_start=True, infeasibility_detection=True, time_limit=True, **_ITERATIVE),
        "OSQP (ADMM), polished",
    ),
    BackendSpec(
        "proxsuite", "solvers.backends.proxsuite_", "proxsuite", "proxsuite", "sparse",
        _caps(warm_start=True, infeasibility_detection=True, time_limit=False, **_ITERATIVE),
        "ProxQP (proximal augmented Lagrangian), sparse backend",
    ),
    BackendSpec(
        "proxsuite:dense", "solvers.backends.proxsuite_", "proxsuite", "proxsuite", "dense",
        _caps(inequalities=True, bounds=True, sparse=False, duals=True,
              rank_deficient_equalities=True, warm_start=True, infeasibility_detection=False,
              time_limit=False, max_n=5000),
        "ProxQP (proximal augmented Lagrangian), dense backend (n^2 memory: n <= 5000)",
    ),
    BackendSpec(
        "cvxpy", "solvers.backends.cvxpy_", "cvxpy", "cvxpy", "CLARABEL",
        _caps(warm_start=False, infeasibility_detection=True, time_limit=True, **_ITERATIVE),
        "CVXPY modelling layer, Clarabel interior point",
    ),
    BackendSpec(
        "cvxpy:osqp", "solvers.backends.cvxpy_", "cvxpy", "cvxpy", "OSQP",
        _caps(warm_start=False, infeasibility_detection=True, time_limit=True, **_ITERATIVE),
        "CVXPY modelling layer, OSQP (polished, our eps)",
    ),
    BackendSpec(
        "piqp", "solvers.backends.piqp_", "piqp", "piqp", "sparse",
        _caps(warm_start=False, infeasibility_detection=True, time_limit=False, **_ITERATIVE),
        "PIQP (proximal interior point), sparse KKT",
    ),
    BackendSpec(
        "piqp:dense", "solvers.backends.piqp_", "piqp", "piqp", "dense",
        _caps(inequalities=True, bounds=True, sparse=False, duals=True,
              rank_deficient_equalities=True, warm_start=False, infeasibility_detection=True,
              time_limit=False, max_n=5000),
        "PIQP (proximal interior point), dense Cholesky (n^2 memory: n <= 5000)",
    ),
    BackendSpec(
        "clarabel", "solvers.backends.clarabel_", "clarabel", "clarabel", None,
        _caps(warm_start=False, infeasibility_detection=True, time_limit=True, **_ITERATIVE),
        "Clarabel interior point called directly (zero and nonnegative cones, no CVXPY)",
    ),
]

# Measured on the conformance corpus: qpOASES (dense) needs ~200 s, HiGHS and DAQP ~4 s for
# an equality-constrained n = 2000 problem that OSQP solves in 3 ms, hence max_n.
_CASADI_PLUGINS = {
    # plugin: (sparse, infeasibility_detection, rank_deficient_equalities, max_n, description)
    "qpoases": (False, True, True, 500, "qpOASES active set (dense)"),
    "osqp": (True, True, True, None, "OSQP through casadi"),
    "proxqp": (True, False, True, None, "ProxQP (sparse, rebuilt every call) through casadi"),
    # HiGHS detects primal infeasibility but answers "Optimal" on an unbounded QP.
    "highs": (False, False, True, 1000, "HiGHS QP (active set, dense reduced Hessian)"),
    "daqp": (False, False, False, 1000, "DAQP dual active set (dense, P must be PD)"),
    "qrqp": (True, False, False, None, "casadi's own active-set qrqp"),
}
for _plugin, (_sparse, _infeas, _rank, _max_n, _desc) in _CASADI_PLUGINS.items():
    _SPECS.append(
        BackendSpec(
            f"casadi:{_plugin}", "solvers.backends.casadi_", "casadi", "casadi", _plugin,
            _caps(inequalities=True, bounds=True, warm_start=False, sparse=_sparse, duals=True,
                  infeasibility_detection=_infeas, rank_deficient_equalities=_rank,
                  time_limit=False, max_n=_max_n,
                  equalities_with_inequalities=_plugin != "proxqp"),
            f"casadi conic, plugin {_plugin}: {_desc}",
        )
    )

_REGISTRY: dict[str, BackendSpec] = {spec.name: spec for spec in _SPECS}
# Short aliases: the default variant of a family.
_ALIASES = {"casadi": "casadi:qpoases", "cvxpy:clarabel": "cvxpy", "proxsuite:sparse": "proxsuite",
            "proxqp": "proxsuite"}


def _plugins():  # deferred: plugins imports this module
    from solvers._internal import plugins

    return plugins


def all_backends() -> list[str]:
    """Names of every registered backend, installed or not, sorted: the built-in ones and
    the accepted plug-ins (entry points of group ``onnverify.backends``)."""
    accepted = [name for name, p in _plugins().discover().items() if p.spec is not None]
    return sorted([*_REGISTRY, *accepted])


def is_installed(name: str) -> bool:
    """Whether the package backend ``name`` needs can be imported (probed, not imported)."""
    spec = get_backend(name)
    try:
        return spec.package is None or importlib.util.find_spec(spec.package) is not None
    except (ImportError, ValueError):  # a plug-in's dotted package whose parent is missing
        return False


def available_backends() -> list[str]:
    """Names of the registered backends whose package is installed, sorted."""
    return [name for name in all_backends() if is_installed(name)]


def backend_aliases() -> dict[str, str]:
    """Every alias accepted for a backend name, mapped to its canonical name."""
    return dict(sorted(_ALIASES.items()))


def resolve_backend(name: str) -> str:
    """The canonical name of backend ``name`` (case-insensitive; aliases resolve to their
    target): the one resolver behind :func:`solvers.solve` and every CLI command.

    Raises:
        UnknownBackend: no such name (``"cvxpy:nonsense"`` included); the message suggests
            the nearest names.
        BackendPluginError: ``name`` is a plug-in that was refused (the message says why).
    """
    if not isinstance(name, str):
        raise UnknownBackend(repr(name), all_backends(), [])
    key = name.strip().lower()
    key = _ALIASES.get(key, key)
    if key in _REGISTRY:
        return key
    if _plugins().plugin_spec(key) is not None:
        return key
    candidates = all_backends() + sorted(_ALIASES)
    suggestions = difflib.get_close_matches(name.strip().lower(), candidates, n=3, cutoff=0.5)
    raise UnknownBackend(name, all_backends(), suggestions)


def get_backend(name: str) -> BackendSpec:
    """The :class:`BackendSpec` registered as ``name`` (resolved by :func:`resolve_backend`).

    Raises:
        UnknownBackend: no such name; the message suggests the nearest ones.
        BackendPluginError: ``name`` is a refused plug-in.
    """
    key = resolve_backend(name)
    return _REGISTRY[key] if key in _REGISTRY else _plugins().plugin_spec(key)


def load_backend(name: str) -> tuple[BackendSpec, ModuleType]:
    """The spec and the imported backend module for ``name``.

    Raises:
        UnknownBackend: no such name.
        BackendNotInstalled: its package is missing (lists the installed backends).
        BackendPluginError: a plug-in that was refused, or whose module does not load.
    """
    spec = get_backend(name)
    if not is_installed(spec.name):
        raise BackendNotInstalled(spec.name, spec.pip or spec.package, available_backends())
    if spec.name not in _REGISTRY:
        return spec, _plugins().load_plugin_module(spec)
    return spec, importlib.import_module(spec.module)


def backend_table() -> list[dict[str, object]]:
    """One printable row per registered backend: name, its aliases, installed, where it
    comes from (``"built-in"`` or ``"plug-in <distribution> <version>"``), and the
    capability flags."""
    rows = []
    plugins = _plugins().discover()
    for name in all_backends():
        spec = get_backend(name)
        row: dict[str, object] = {
            "name": name,
            "aliases": [alias for alias, target in backend_aliases().items() if target == name],
            "installed": is_installed(name),
            "source": "built-in" if name in _REGISTRY else f"plug-in {plugins[name].distribution}",
        }
        for f in fields(Capabilities):
            row[f.name] = getattr(spec.capabilities, f.name)
        row["description"] = spec.description
        rows.append(row)
    return rows
