"""QP backends contributed by other distributions, through the entry-point group
``onnverify.backends``.

The interface
-------------
A distribution adds a backend by declaring one entry point per backend name::

    # pyproject.toml of the plug-in
    [project.entry-points."onnverify.backends"]
    myqp = "myqp_onnverify.spec:BACKEND"

The entry point's object is a :class:`solvers.BackendSpec` whose ``name`` equals the entry
point's name, and whose ``module`` names the module that solves::

    # myqp_onnverify/spec.py: imported when backends are listed, so keep it light
    from solvers import BackendSpec, Capabilities

    BACKEND = BackendSpec(
        name="myqp", module="myqp_onnverify.backend", package="myqp", pip="myqp",
        variant=None, description="MyQP interior point",
        capabilities=Capabilities(inequalities=True, bounds=True, warm_start=False,
                                  sparse=True, duals=True, infeasibility_detection=True,
                                  rank_deficient_equalities=True, time_limit=False),
    )

``module`` follows the protocol of the built-in backends (:mod:`solvers.backends.osqp_`): it
defines ``solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options)``
that returns a :class:`solvers.Solution` for ``qp`` labelled ``spec.name``, usually built
with :func:`solvers.solution.make_solution`. ``package`` is probed with
``importlib.util.find_spec`` to report whether the backend is installed; neither it nor
``module`` is imported before the backend is asked to solve.

What the plug-in gets, and what it cannot change
------------------------------------------------
- ``solvers.solve(qp, "myqp")``, ``solvers.compare``, ``onnverify solve --backend myqp`` and
  ``onnverify backends`` treat it like a built-in backend: the one resolver
  (:func:`solvers.resolve_backend`) knows its name, and the capability flags decide which
  problems it is given (``UnsupportedProblem`` otherwise).
- Its answer is judged by :func:`solvers.solve` exactly as a built-in one: residuals
  recomputed from ``qp``, OPTIMAL only if they meet the tolerance, PRIMAL_/DUAL_INFEASIBLE
  only with a certificate verified from the data. A plug-in that returns a wrong ``x`` with
  status OPTIMAL gets INACCURATE; one that returns something else than a ``Solution`` or
  raises gets ``BackendFailed`` (the native exception chained).
- Names are case-insensitive and written in lower case (``[a-z0-9][a-z0-9_.+-]*``, optionally
  ``family:variant``). A name or alias of a built-in backend, or a name in a built-in family
  (``casadi:mine``, ``osqp:fast``), is refused; so is a name two distributions both declare.

Failures are contained: an entry point that cannot be loaded, loads something other than a
valid ``BackendSpec``, or clashes is *refused*: it is absent from
:func:`solvers.all_backends`, listed with its reason by ``onnverify backends``
(:func:`refused_plugins`), and asking for its name raises :class:`BackendPluginError`
naming the entry point and its distribution. A ``module`` that fails to import or has no
valid ``solve_qp`` raises the same error when the backend is first used. A distribution whose
``entry_points.txt`` does not parse is refused as a whole (listed as ``<its-name>``) without
hiding the other distributions' plug-ins. Built-in backends never depend on a plug-in loading.

Discovery runs once, on the first question about the backend list (not on
``import solvers``), and is cached; :func:`refresh` discards the cache (after installing a
plug-in in a running interpreter).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import re
import threading
import types
from dataclasses import dataclass, fields
from typing import Any, Callable, Iterable

from solvers.errors import SolverError
from solvers.registry import BackendSpec, Capabilities

__all__ = [
    "GROUP",
    "BackendPluginError",
    "Plugin",
    "discover",
    "load_plugin_module",
    "plugin_spec",
    "refresh",
    "refused_plugins",
]

GROUP = "onnverify.backends"
_NAME = re.compile(r"^[a-z0-9][a-z0-9_.+-]*(:[a-z0-9][a-z0-9_.+-]*)?$")
_SOLVE_KEYWORDS = ("tolerance", "warm_start", "max_iter", "time_limit_s", "options")


class BackendPluginError(SolverError, ImportError):
    """A backend plug-in (entry point of group ``onnverify.backends``) was refused or failed
    to load; ``entry_point`` is its ``name = module:attr`` text, ``distribution`` the
    distribution that declares it, ``reason`` what is wrong."""

    def __init__(self, name: str, entry_point: str, distribution: str, reason: str) -> None:
        super().__init__(
            f"backend {name!r} is a plug-in that cannot be used: entry point {entry_point!r} "
            f"(group {GROUP!r}, distribution {distribution}): {reason}",
            field="backend",
        )
        self.backend = name
        self.entry_point = entry_point
        self.distribution = distribution
        self.reason = reason


@dataclass(frozen=True)
class Plugin:
    """One entry point of group ``onnverify.backends``: ``name`` (the entry point's name,
    lower-cased), ``entry_point`` (``"name = module:attr"``), ``distribution``
    (``"dist-name 1.2"``), and either its validated ``spec`` or the ``reason`` it was
    refused."""

    name: str
    entry_point: str
    distribution: str
    spec: BackendSpec | None
    reason: str | None = None

    def error(self) -> BackendPluginError:
        """The error that asking for this refused plug-in raises."""
        return BackendPluginError(self.name, self.entry_point, self.distribution,
                                  self.reason or "refused")


_LOCK = threading.RLock()
_CACHE: dict[str, Plugin] | None = None
_DISCOVERING = False
_MODULES: dict[str, types.ModuleType] = {}


def refresh() -> None:
    """Forget the discovered plug-ins and their loaded modules; the next question rediscovers."""
    global _CACHE
    with _LOCK:
        _CACHE = None
        _MODULES.clear()


def discover() -> dict[str, Plugin]:
    """Every entry point of group ``onnverify.backends``, by name: accepted or refused.

    Loads each entry point's object (the plug-in's spec module), never the backend module it
    names. Cached until :func:`refresh`.
    """
    global _CACHE, _DISCOVERING
    with _LOCK:
        if _CACHE is None:
            if _DISCOVERING:  # a plug-in's spec module asked for the list while being loaded
                return {}
            _DISCOVERING = True
            try:
                _CACHE = _discover()
            finally:
                _DISCOVERING = False
        return _CACHE


def plugin_spec(name: str) -> BackendSpec | None:
    """The spec of the accepted plug-in ``name`` (canonical, lower case), ``None`` if no
    plug-in has that name.

    Raises:
        BackendPluginError: the plug-in ``name`` exists but was refused.
    """
    plugin = discover().get(name)
    if plugin is None:
        return None
    if plugin.spec is None:
        raise plugin.error()
    return plugin.spec


def refused_plugins() -> list[Plugin]:
    """The refused entry points (``spec`` is ``None``, ``reason`` says why), sorted by name."""
    return [p for _, p in sorted(discover().items()) if p.spec is None]


def load_plugin_module(spec: BackendSpec) -> types.ModuleType:
    """The backend module of plug-in ``spec``, imported on first use, its ``solve_qp``
    wrapped so that any exception it raises becomes :class:`solvers.errors.BackendFailed`.

    Raises:
        BackendPluginError: the module does not import, or has no ``solve_qp`` accepting
            ``(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options)``.
    """
    with _LOCK:
        module = _MODULES.get(spec.name)
        if module is None:
            plugin = discover()[spec.name]
            module = _MODULES[spec.name] = _wrap(plugin, _import(plugin, spec))
        return module


# ---------------------------------------------------------------------------- discovery
def _distribution_text(ep: importlib.metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return "unknown distribution"
    try:
        return f"{dist.name} {dist.version}"
    except Exception:  # noqa: BLE001 - broken METADATA: still name the entry point
        return "a distribution with unreadable metadata"


def _builtin_names() -> tuple[set[str], set[str]]:
    from solvers.registry import _ALIASES, _REGISTRY

    names = set(_REGISTRY) | set(_ALIASES)
    families = {n.split(":", 1)[0] for n in names if ":" in n}
    return names, families


def _entry_points(unreadable: list[Plugin]) -> Iterable[importlib.metadata.EntryPoint]:
    """The group's entry points, distribution by distribution (the first of a name on
    ``sys.path`` wins, as in ``importlib.metadata.entry_points``), so that one distribution
    whose entry_points.txt does not parse is refused alone instead of hiding every plug-in."""
    seen: set[str] = set()
    try:
        dists = list(importlib.metadata.distributions())
    except Exception:  # noqa: BLE001 - an unreadable sys.path entry must not break the built-ins
        return []
    out: list[importlib.metadata.EntryPoint] = []
    for dist in dists:
        try:  # from the path name when it can (cheap), as importlib.metadata does
            key = getattr(dist, "_normalized_name", None) or dist.metadata["Name"] or ""
            key = re.sub(r"[-_.]+", "-", key).lower()
        except Exception:  # noqa: BLE001
            key = ""
        if key and key in seen:
            continue
        seen.add(key)
        try:
            out.extend(dist.entry_points.select(group=GROUP))
        except Exception as err:  # noqa: BLE001 - refused by name below, the rest kept
            if GROUP not in (dist.read_text("entry_points.txt") or ""):
                continue  # its metadata is broken, but it declares no backend
            try:
                where = f"{dist.metadata['Name']} {dist.version}"
            except Exception:  # noqa: BLE001
                where = key or "unknown distribution"
            unreadable.append(Plugin(f"<{key or 'unnamed'}>", "entry_points.txt", where, None,
                                     f"its entry_points.txt does not parse "
                                     f"({type(err).__name__}: {err}); none of its backends "
                                     "can be loaded"))
    return out


def _discover() -> dict[str, Plugin]:
    builtin, families = _builtin_names()
    found: dict[str, list[Plugin]] = {}
    unreadable: list[Plugin] = []
    for ep in _entry_points(unreadable):
        text = f"{ep.name} = {ep.value}"
        dist = _distribution_text(ep)
        name = ep.name.strip().lower()
        reason = _name_problem(ep.name, builtin, families)
        spec = None
        if reason is None:
            spec, reason = _load_spec(ep)
        found.setdefault(name, []).append(
            Plugin(name, text, dist, None if reason else spec, reason))
    plugins: dict[str, Plugin] = {}
    for name, candidates in found.items():
        if len(candidates) > 1:
            where = "; ".join(f"{p.entry_point!r} in {p.distribution}" for p in candidates)
            reason = f"the name {name!r} is declared by several entry points ({where})"
            first = candidates[0]
            plugins[name] = Plugin(name, first.entry_point, first.distribution, None, reason)
        else:
            plugins[name] = candidates[0]
    plugins.update((p.name, p) for p in unreadable)
    return plugins


def _name_problem(raw: str, builtin: set[str], families: set[str]) -> str | None:
    name = raw.strip().lower()
    if name in builtin:
        return (f"the name {name!r} is a built-in backend or alias; a plug-in cannot replace "
                "it (choose another name)")
    if ":" in name and name.split(":", 1)[0] in families:
        return (f"the prefix {name.split(':', 1)[0] + ':'!r} is reserved for built-in backends "
                "(choose another family name)")
    if raw != name or not _NAME.match(name):
        return (f"the name {raw!r} is not a valid backend name (lower case "
                "[a-z0-9][a-z0-9_.+-]*, optionally family:variant)")
    return None


def _load_spec(ep: importlib.metadata.EntryPoint) -> tuple[BackendSpec | None, str | None]:
    try:
        obj = ep.load()
    except BaseException as err:  # noqa: BLE001 - SystemExit in a plug-in too: contained
        if isinstance(err, KeyboardInterrupt):
            raise
        return None, f"loading it raised {type(err).__name__}: {err}"
    if callable(obj) and not isinstance(obj, BackendSpec):
        return None, (f"it loads a {type(obj).__name__}, expected a solvers.BackendSpec "
                      "instance (not a factory)")
    if not isinstance(obj, BackendSpec):
        return None, f"it loads a {type(obj).__name__}, expected a solvers.BackendSpec"
    return obj, _spec_problem(obj, ep.name)


def _spec_problem(spec: BackendSpec, ep_name: str) -> str | None:
    if spec.name != ep_name:
        return (f"its BackendSpec is named {spec.name!r}, expected the entry point's name "
                f"{ep_name!r}")
    if not isinstance(spec.module, str) or not re.match(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$",
                                                        spec.module):
        return f"BackendSpec.module: expected a dotted module name, got {spec.module!r}"
    for attr in ("package", "pip", "variant"):
        value = getattr(spec, attr)
        if value is not None and not (isinstance(value, str) and value):
            return f"BackendSpec.{attr}: expected a non-empty str or None, got {value!r}"
    if spec.package is not None and not re.match(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$",
                                                 spec.package):
        return f"BackendSpec.package: expected an importable package name, got {spec.package!r}"
    if not isinstance(spec.description, str):
        return f"BackendSpec.description: expected a str, got {type(spec.description).__name__}"
    caps = spec.capabilities
    if not isinstance(caps, Capabilities):
        return (f"BackendSpec.capabilities: expected a solvers.Capabilities, got "
                f"{type(caps).__name__}")
    for f in fields(Capabilities):
        value = getattr(caps, f.name)
        if f.name == "max_n":
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                return f"Capabilities.max_n: expected a positive int or None, got {value!r}"
        elif not isinstance(value, bool):
            return f"Capabilities.{f.name}: expected True or False, got {value!r}"
    return None


# ------------------------------------------------------------------------- loading
def _import(plugin: Plugin, spec: BackendSpec) -> Callable[..., Any]:
    def refused(reason: str) -> BackendPluginError:
        return BackendPluginError(plugin.name, plugin.entry_point, plugin.distribution, reason)

    try:
        module = importlib.import_module(spec.module)
    except BaseException as err:  # noqa: BLE001 - contained, named, chained
        if isinstance(err, KeyboardInterrupt):
            raise
        raise refused(f"importing its module {spec.module!r} raised "
                      f"{type(err).__name__}: {err}") from err
    fn = getattr(module, "solve_qp", None)
    if not callable(fn):
        raise refused(f"its module {spec.module!r} has no callable solve_qp")
    try:
        inspect.signature(fn).bind(None, None, **{k: None for k in _SOLVE_KEYWORDS})
    except TypeError as err:
        raise refused(f"{spec.module}.solve_qp does not accept (qp, spec, *, "
                      f"{', '.join(_SOLVE_KEYWORDS)}): {err}") from None
    except ValueError:  # no signature (a builtin): trust the call, BackendFailed if wrong
        pass
    return fn


def _wrap(plugin: Plugin, fn: Callable[..., Any]) -> types.ModuleType:
    from solvers._internal.native import native_call

    module = types.ModuleType(f"solvers._plugins.{plugin.name}",
                              f"Backend plug-in {plugin.name!r} ({plugin.entry_point}, "
                              f"{plugin.distribution}).")

    def solve_qp(qp: Any, spec: BackendSpec, **kwargs: Any) -> Any:
        return native_call(spec.name, fn, qp, spec, **kwargs)

    solve_qp.__doc__ = f"``{fn.__module__}.solve_qp``; its exceptions become BackendFailed."
    module.solve_qp = solve_qp  # type: ignore[attr-defined]
    module.__wrapped__ = fn  # type: ignore[attr-defined]
    return module
