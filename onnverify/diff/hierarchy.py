"""A least-squares lexicographic hierarchy (Theorem 6) as a differentiable layer.

Level ``k`` minimizes ``1/2 ||A_k x - b_k||^2`` over the optimal set of the levels above, the
base set being ``{E x = e}`` (def:pareto_hierarchy, :func:`onnverify.programs.build_hierarchy`).
With ``Z`` an orthonormal basis of the freedom left and ``M_k = A_k Z`` of rank ``r_k`` (decided
with the program's ``rank_tolerance``), level ``k`` maps ``x_{k-1}`` to

.. math:: x_k = (I - Z M_k^+ A_k)\\,x_{k-1} + Z M_k^+ b_k,  \\qquad x_0 = E^+ e,

so for fixed ranks the solution is *linear* in the data ``theta = (e, b_1, ..., b_K)``:
``x = X theta``. The layer builds ``X`` once (dense, as the program's own null-space
recursion), and ``forward``, ``vjp`` (``X' g``) and ``jvp`` (``X dtheta``) are products with it:
exact, and the same for every batch item.

The map is not differentiable, in any useful sense, where a level's rank is about to change: a
singular value of ``M_k`` within a factor ``RANK_GAP`` of the rank threshold means an arbitrarily
small change of the level's matrices changes ``r_k`` and makes ``x`` jump. The layer then raises
:class:`~onnverify.errors.NotDifferentiableError` naming the level and the singular value.
Levels with inequalities (``G_k``) are not handled here (their derivative needs the active set of
each level's QP) and are refused when the layer is built.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as la

from onnverify.diff._core import Differentiability, Layer, LayerState
from onnverify.errors import ConstraintError, InvalidValueError

__all__ = ["RANK_GAP", "HierarchyLayer", "HierarchyState", "hierarchy"]

#: a singular value within this factor of the rank threshold (either side) is a rank change
RANK_GAP = 100.0


class HierarchyLayer(Layer):
    """The hierarchy's solution ``x(e, b_1, ..., b_K)``, differentiable (module docstring).

    Attributes:
        program: the :class:`~onnverify.programs.HierarchyProgram`.
        data_names: ``("e", "b1", ..., "bK")`` (``"e"`` only with base constraints); ``level_names``
            gives the level of each ``b``.
        jacobian: ``X`` (``(N, len(theta))``): ``x = X theta``.
        verdict: the :class:`Differentiability` (it does not depend on the data).
    """

    def __init__(self, program) -> None:
        levels = program.levels
        for k, lv in enumerate(levels):
            if lv.G is not None:
                raise InvalidValueError(
                    f"levels[{k}] ({lv.name!r}): has inequalities G x <= h; onnverify.diff.hierarchy "
                    "differentiates least-squares levels only", field=f"levels[{k}].G")
        if program.base_inequalities is not None:
            raise InvalidValueError("inequalities: base inequalities are not handled by "
                                    "onnverify.diff.hierarchy", field="inequalities")
        self.program = program
        N = program.n_vars
        self.n_vars = N
        self.level_names = tuple(lv.name for lv in levels)
        names, shapes = [], {}
        if program.base is not None:
            names.append("e")
            shapes["e"] = (program.base[0].shape[0],)
        for k, lv in enumerate(levels):
            names.append(f"b{k + 1}")
            shapes[f"b{k + 1}"] = (lv.A.shape[0],)
        self.data_names = tuple(names)
        self._shapes = shapes
        self._output_shape = (N,)
        self._offsets = np.cumsum([0] + [shapes[n][0] for n in names])
        self.jacobian, self.verdict = self._build()

    def _build(self):
        prog = self.program
        N, rt = self.n_vars, prog.rank_tolerance
        X = np.zeros((N, int(self._offsets[-1])))
        col = 0
        if prog.base is not None:
            E, _ = prog.base
            X[:, : E.shape[0]] = np.linalg.pinv(E)
            Z = la.null_space(E, rcond=rt) if E.shape[0] else np.eye(N)
            col = 1
        else:
            Z = np.eye(N)
        ranks, margins = [], []
        worst = (np.inf, "no level")
        for k, lv in enumerate(prog.levels):
            A = np.asarray(lv.A, dtype=float)
            p = Z.shape[1]
            if p == 0:
                ranks.append(0)
                continue
            M = A @ Z
            _, S, Vt = np.linalg.svd(M, full_matrices=True)
            thr = rt * max(S.max(initial=0.0), 1.0)
            rank = int(np.sum(S > thr))
            ranks.append(rank)
            keep = S[rank - 1] / thr if rank else np.inf
            drop = thr / S[rank] if rank < S.size and S[rank] > 0 else np.inf
            gap = float(min(keep, drop))
            margins.append(gap)
            if gap < worst[0]:
                s_near = S[rank - 1] if keep <= drop else S[rank]
                worst = (gap, f"level {k} ({lv.name!r}): singular value {s_near:.3g} of A_k Z, rank "
                              f"threshold {thr:.3g}")
            if rank:
                Sr = S[:rank]
                Vr = Vt[:rank].T
                Ur = M @ Vr / Sr
                ZMp = Z @ (Vr / Sr) @ Ur.T  # Z M^+
                X = X - ZMp @ (A @ X)
                lo = self._offsets[col + k]
                X[:, lo: lo + A.shape[0]] += ZMp
                Z = Z @ Vt[rank:].T
        details = {"ranks": ranks, "rank_gaps": margins, "nullspace_dim": int(Z.shape[1]),
                   "rank_tolerance": rt, "where": worst[1], "field": "levels"}
        if worst[0] < RANK_GAP:
            verdict = Differentiability(
                False, f"rank change at {worst[1]}: the two are within a factor {worst[0]:.3g} < "
                f"{RANK_GAP:g}; "
                "an arbitrarily small change of the level makes its rank, and x, jump", "numerical",
                worst[0], details)
        else:
            verdict = Differentiability(
                True, f"every level's rank is robust (smallest gap {worst[0]:.3g} at {worst[1]}); "
                "x is linear in (e, b)", "numerical", worst[0], details)
        return X, verdict

    def _theta(self, data: tuple) -> tuple[np.ndarray, list[bool], int | None]:
        arrays, flags, batch = self._batch(data)
        B = 1 if batch is None else batch
        theta = np.concatenate([np.broadcast_to(a, (B,) + self._shapes[n]) for a, n in
                                zip(arrays, self.data_names)], axis=1)
        return theta, flags, batch

    def forward(self, *data: Any) -> HierarchyState:
        """``x = X theta`` for data ``(e, b1, ..., bK)`` (any may carry a leading batch axis).

        Raises:
            ConstraintError: ``E x = e`` is inconsistent (the hierarchy needs a nonempty ``S_0``).
        """
        theta, flags, batch = self._theta(data)
        x = theta @ self.jacobian.T
        res = {"base_violation_rel": 0.0}
        if self.program.base is not None:
            E = self.program.base[0]
            e = theta[:, : E.shape[0]]
            gap = np.abs(x @ E.T - e).max(initial=0.0) / (1.0 + np.abs(e).max(initial=0.0))
            if gap > 1e-9:
                raise ConstraintError(f"e: E x = e is inconsistent (relative least-squares residual "
                                      f"{gap:.3g}); the hierarchy needs a nonempty S_0", field="e")
            res["base_violation_rel"] = float(gap)
        return HierarchyState(self, x[0] if batch is None else x, batch, res, flags)

    def differentiability(self, *data: Any) -> Differentiability:
        """The verdict on the levels' ranks (the data only need to be consistent)."""
        self.forward(*data)
        return self.verdict


class HierarchyState(LayerState):
    """A hierarchy forward solve: ``x`` and the layer's linear map."""

    def __init__(self, layer, x, batch, residuals, flags) -> None:
        """Built by :meth:`HierarchyLayer.forward`: ``layer``, ``x``, ``batch``, ``residuals`` as in
        :class:`LayerState`; ``flags`` which data were batched."""
        self.layer, self.x, self.batch, self.residuals, self._flags = layer, x, batch, residuals, flags

    def vjp(self, g_x: Any) -> tuple[np.ndarray, ...]:
        """Cotangents of ``(e, b1, ..., bK)``: ``X' g`` split by datum.

        Raises:
            NotDifferentiableError: a level's rank is at a change (module docstring).
        """
        g = self._cotangent(g_x)
        self.layer.verdict.require()
        G = np.atleast_2d(g) @ self.layer.jacobian
        off = self.layer._offsets
        parts = [G[:, off[i]: off[i + 1]] for i in range(len(off) - 1)]
        if self.batch is None:
            parts = [p_[0] for p_ in parts]
        return self._reduce(parts, self._flags)

    def jvp(self, *tangents: Any) -> np.ndarray:
        """``dx = X dtheta`` for tangents of ``(e, b1, ..., bK)`` (``None``: zero).

        Raises:
            NotDifferentiableError: as :meth:`vjp`.
        """
        ts = self._tangents(tangents)
        self.layer.verdict.require()
        B = 1 if self.batch is None else self.batch
        dtheta = np.concatenate([np.reshape(t, (B, -1)) for t in ts], axis=1)
        dx = dtheta @ self.layer.jacobian.T
        return dx[0] if self.batch is None else dx


def hierarchy(program_or_scene, levels=None, **kwargs: Any) -> HierarchyLayer:
    """The differentiable hierarchy of a :class:`~onnverify.programs.HierarchyProgram`, or of
    ``build_hierarchy(scene, levels, **kwargs)`` when given a scene and levels.

    Args:
        program_or_scene: a built :class:`~onnverify.programs.HierarchyProgram` (e.g. from
            :func:`onnverify.programs.build_paper_hierarchy`), or a scene.
        levels: the levels, with a scene (as :func:`onnverify.programs.build_hierarchy`).
        **kwargs: ``constraints``, ``rank_tolerance``, ``blocks`` of ``build_hierarchy``.

    Raises:
        InvalidValueError: a level (or the base) has inequalities.
    """
    from onnverify.programs.hierarchy import HierarchyProgram, build_hierarchy

    if isinstance(program_or_scene, HierarchyProgram):
        if levels is not None or kwargs:
            raise InvalidValueError("levels: give a HierarchyProgram alone, or a scene with levels",
                                    field="levels")
        return HierarchyLayer(program_or_scene)
    if levels is None:
        raise InvalidValueError("levels: expected the hierarchy's levels (or a HierarchyProgram)",
                                field="levels")
    return HierarchyLayer(build_hierarchy(program_or_scene, levels, **kwargs))
