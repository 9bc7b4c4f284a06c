"""Multi-scale filtrations ``f^(sigma) = Phi_sigma(f)`` (alg:multiscale_topology, thm:multiscale_stability).

The paper asks four properties of a smoothing operator ``Phi_sigma``: identity at scale 0,
order preservation (``f <= g`` pointwise implies ``Phi f <= Phi g``), 1-Lipschitz for the sup norm,
and more smoothing at a larger scale. Three operators have all four:

* ``"shrink"``: ``Phi_sigma(x) = x / (1 + sigma)`` (pointwise contraction toward 0; the spread
  ``max f - min f`` shrinks as ``1 / (1 + sigma)``).
* ``"soft_threshold"``: ``Phi_sigma(x) = sign(x) max(|x| - sigma, 0)`` (pointwise; values within
  ``sigma`` of 0 merge at 0).
* ``"heat"``: ``Phi_sigma(f) = exp(-sigma L_line) f`` with ``L_line`` the combinatorial Laplacian
  of the line graph (edges adjacent when they share a vertex). ``exp(-sigma L)`` is a doubly
  stochastic matrix with non-negative entries, hence order preserving and 1-Lipschitz in sup
  norm; its semigroup property makes larger ``sigma`` smoother (the Dirichlet energy
  ``f^T L f`` decreases). Not pointwise: it smooths along the graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError
from onnverify.topology.filtration import EdgeFiltration, from_values
from onnverify.topology.persistence import Diagrams, diagrams

__all__ = ["SMOOTHINGS", "MultiscaleDiagrams", "line_graph_laplacian", "multiscale_diagrams", "smooth"]

SMOOTHINGS: tuple[str, ...] = ("heat", "shrink", "soft_threshold")


def line_graph_laplacian(edges: np.ndarray) -> sp.csr_matrix:
    """Combinatorial Laplacian of the line graph: ``D - A`` with ``A = |B1| |B1|^T - 2 I``."""
    m = edges.shape[0]
    n = int(edges.max()) + 1 if m else 0
    inc = sp.csr_matrix((np.ones(2 * m), (np.repeat(np.arange(m), 2), edges.ravel())), shape=(m, n))
    adj = (inc @ inc.T).tolil()
    adj.setdiag(0)
    adj = adj.tocsr()
    adj.eliminate_zeros()
    adj.data[:] = 1.0  # simple graph: two edges share at most one vertex
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return (sp.diags(deg) - adj).tocsr()


def _check_sigma(sigma: Any) -> float:
    if isinstance(sigma, bool) or not isinstance(sigma, (int, float, np.integer, np.floating)) \
            or not np.isfinite(sigma) or sigma < 0:
        raise InvalidValueError(f"sigma={sigma!r}: expected a finite scale >= 0", field="sigma")
    return float(sigma)


def smooth(values: Any, sigma: float, *, kind: str = "shrink", edges: Any = None) -> np.ndarray:
    """``Phi_sigma(f)`` for the operator ``kind`` (module docstring); ``edges`` needed for ``"heat"``.

    Args:
        values: ``(m,)`` edge values ``f``.
        sigma: the scale (>= 0).
        kind: ``"shrink"``, ``"soft_threshold"`` or ``"heat"``.
        edges: the graph's edges (``"heat"`` only).
    """
    from onnverify.topology._internal.graph_input import as_float_array, resolve_graph

    f = as_float_array(values, field="values", shape=(None,))
    s = _check_sigma(sigma)
    if kind == "shrink":
        return f / (1.0 + s)
    if kind == "soft_threshold":
        return np.sign(f) * np.maximum(np.abs(f) - s, 0.0)
    if kind == "heat":
        if edges is None:
            raise InvalidValueError("edges: the 'heat' smoothing needs the graph's edges", field="edges")
        g = resolve_graph(edges)
        if g.n_edges != f.size:
            raise InvalidValueError(f"values: expected {g.n_edges} edge values, got {f.size}", field="values")
        if s == 0.0 or f.size == 0:
            return f.copy()
        from scipy.sparse.linalg import expm_multiply

        return np.asarray(expm_multiply(-s * line_graph_laplacian(g.edges), f))
    raise InvalidValueError(f"kind={kind!r}: expected one of {list(SMOOTHINGS)}", field="kind")


@dataclass(frozen=True)
class MultiscaleDiagrams:
    """The diagrams ``D_k^(sigma)`` of ``f^(sigma) = Phi_sigma(f)`` at each scale (alg:multiscale_topology).

    The three tuples are parallel: entry ``i`` belongs to ``scales[i]``.

    Attributes:
        scales: the scales ``sigma >= 0`` of ``Sigma``, in the order given (for ``"shrink"``
            and ``"heat"`` dimensionless; for ``"soft_threshold"`` in the units of ``f``).
        filtrations: the smoothed filtrations ``f^(sigma)`` on the same graph, each with the
            vertex convention of ``source``.
        diagrams: the persistence diagrams of each ``f^(sigma)``
            (:class:`~onnverify.topology.persistence.Diagrams`).
        kind: the smoothing operator ``Phi``: ``"shrink"``, ``"soft_threshold"`` or ``"heat"``
            (module docstring).
        source: the unsmoothed filtration ``f`` they came from; every operator is the
            identity at ``sigma = 0``, so a scale of 0 reproduces it.
    """

    scales: tuple[float, ...]
    filtrations: tuple[EdgeFiltration, ...]
    diagrams: tuple[Diagrams, ...]
    kind: str
    source: EdgeFiltration


def multiscale_diagrams(filtration: EdgeFiltration, scales: Sequence[float], *, kind: str = "shrink",
                        max_dim: int = 1, complex: str = "graph") -> MultiscaleDiagrams:
    """The diagrams ``D_k^(sigma)`` of ``f^(sigma) = Phi_sigma(f)`` for every ``sigma`` (alg:multiscale_topology,
    step 2). Vertex values follow the filtration's convention at every scale. ``filtration`` is an
    :class:`EdgeFiltration` or a scene-like object (its ``f_t`` with ``alpha = beta = 1``).

    Args:
        filtration: the filtration ``f`` (or a scene).
        scales: the scales ``Sigma`` (each >= 0).
        kind: the smoothing operator (module docstring).
        max_dim, complex: as in :func:`~onnverify.topology.persistence.diagrams`.
    """
    if not isinstance(filtration, EdgeFiltration) and hasattr(filtration, "states"):
        from onnverify.topology.filtration import edge_filtration

        filtration = edge_filtration(filtration)  # a scene: its f_t with alpha = beta = 1
    if not isinstance(filtration, EdgeFiltration):
        raise InvalidValueError(f"filtration: expected an EdgeFiltration, got {type(filtration).__name__}",
                                field="filtration")
    sig = tuple(_check_sigma(s) for s in scales)
    if not sig:
        raise InvalidValueError("scales: expected at least one scale", field="scales")
    fs, ds = [], []
    for s in sig:
        vals = smooth(filtration.values, s, kind=kind, edges=filtration.edges)
        # All three operators keep f >= 0, so the "zero" convention stays valid at every scale.
        fsig = from_values(filtration.edges, vals, filtration.n_nodes, convention=filtration.convention)
        fs.append(fsig)
        ds.append(diagrams(fsig, max_dim=max_dim, complex=complex))
    return MultiscaleDiagrams(scales=sig, filtrations=tuple(fs), diagrams=tuple(ds), kind=kind, source=filtration)
