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
Levels with inequalities ``1/2 ||max(0, G_k x - h_k)||^2`` (and base inequalities
``G_0 x <= h_0``) make the map piecewise linear. The forward solve is the program's (a QP backend
per level); at its answer each level's active set is read off and the answer is re-derived as an
equality hierarchy: soft rows with ``G_i x > h_i`` join the level's least squares (their optimal
violation is unique, so they are implicit equalities below), inherited hard rows active at the
level become equalities there, the rest drop out. Inside that piece ``x = X theta`` with
``theta = (e, b_k, h_k, h_0)``, re-solved exactly. The derivative exists where the piece is
unique: strict complementarity (every active hard row with a multiplier ``> 0``, no soft row at
``G_i x = h_i``, where ``max(0, .)^2`` has no second derivative), independent active rows (LICQ),
and ranks away from their thresholds; else :class:`~onnverify.errors.NotDifferentiableError`
names the level, the row and the margin.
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
        data_names: ``("e", "b1", "h1", ..., "bK", "hK", "h0")``: ``e`` with base equalities,
            ``b_k``/``h_k`` for levels with ``A_k``/``G_k``, ``h0`` with base inequalities;
            ``level_names`` gives the level of index ``k``.
        jacobian: ``X`` (``(N, len(theta))``): ``x = X theta``, without inequalities (else
            ``None``: each forward solve finds its piece).
        verdict: the :class:`Differentiability` without inequalities (it does not depend on the
            data; else ``None``, see :meth:`differentiability`).
    """

    def __init__(self, program, *, backend: str = "proxsuite") -> None:
        """Args:
            program: the hierarchy program.
            backend: the QP backend of the levels with inequalities (forward solve only).
        """
        levels = program.levels
        self.program = program
        self.backend = backend
        self.inequality = program.base_inequalities is not None or any(lv.G is not None for lv in levels)
        N = program.n_vars
        self.n_vars = N
        self.level_names = tuple(lv.name for lv in levels)
        names, shapes = [], {}
        if program.base is not None:
            names.append("e")
            shapes["e"] = (program.base[0].shape[0],)
        for k, lv in enumerate(levels):
            if lv.A is not None:
                names.append(f"b{k + 1}")
                shapes[f"b{k + 1}"] = (lv.A.shape[0],)
            if lv.G is not None:
                names.append(f"h{k + 1}")
                shapes[f"h{k + 1}"] = (lv.G.shape[0],)
        if program.base_inequalities is not None:
            names.append("h0")
            shapes["h0"] = (program.base_inequalities[0].shape[0],)
        self.data_names = tuple(names)
        self._shapes = shapes
        self._output_shape = (N,)
        self._offsets = np.cumsum([0] + [shapes[n][0] for n in names])
        self._col = {n: int(self._offsets[i]) for i, n in enumerate(names)}
        if self.inequality:
            self.jacobian, self.verdict = None, None
        else:
            self.jacobian, self.verdict = self._build()

    def _build(self):
        prog = self.program
        N, rt = self.n_vars, prog.rank_tolerance
        X = np.zeros((N, int(self._offsets[-1])))
        if prog.base is not None:
            E, _ = prog.base
            X[:, : E.shape[0]] = np.linalg.pinv(E)
            Z = la.null_space(E, rcond=rt) if E.shape[0] else np.eye(N)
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
                lo = self._col[f"b{k + 1}"]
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

    # ---------------------------------------------------------------- inequality levels
    def _program_at(self, theta: np.ndarray):
        """The program with its data replaced by ``theta`` (one item)."""
        import dataclasses

        from onnverify.programs.hierarchy import HierarchyLevel

        prog, col, sh = self.program, self._col, self._shapes

        def part(name):
            return theta[col[name]: col[name] + sh[name][0]]

        levels = tuple(HierarchyLevel(lv.name, lv.A, part(f"b{k + 1}") if lv.A is not None else None,
                                      lv.G, part(f"h{k + 1}") if lv.G is not None else None)
                       for k, lv in enumerate(prog.levels))
        base = None if prog.base is None else (prog.base[0], part("e"))
        ineq = None if prog.base_inequalities is None else (prog.base_inequalities[0], part("h0"))
        return dataclasses.replace(prog, levels=levels, base=base, base_inequalities=ineq)

    def _piece(self, theta: np.ndarray):
        """``(x, X, verdict)`` at one item: the program's solve, its active sets, and the exact
        re-solve of the equality hierarchy they define (module docstring)."""
        from onnverify.programs import solve

        prog = self.program
        N, rt, col = self.n_vars, prog.rank_tolerance, self._col
        result = solve(self._program_at(theta), backend=self.backend, tolerance="high")
        x_levels = [lv.x for lv in result.details["levels"]]
        X = np.zeros((N, theta.size))
        if prog.base is not None:
            E = prog.base[0]
            X[:, col["e"]: col["e"] + E.shape[0]] = np.linalg.pinv(E)
            Z = la.null_space(E, rcond=rt) if E.shape[0] else np.eye(N)
        else:
            Z = np.eye(N)
        hard: list[tuple[np.ndarray, int, str]] = []  # (row g, column of its bound in theta, name)
        held: set[str] = set()  # hard rows imposed as equalities at the level they became active
        if prog.base_inequalities is not None:
            G0 = prog.base_inequalities[0]
            hard += [(G0[i], col["h0"] + i, f"base inequality {i}") for i in range(G0.shape[0])]
        margins: list[tuple[float, str]] = []
        ranks = []
        for k, lv in enumerate(prog.levels):
            xk = x_levels[k]
            scale = 1.0 + float(np.abs(xk).max(initial=0.0))
            delta = 1e-6 * scale
            # inherited hard rows active at this level, not already implied by the levels above
            act = []
            for g, c, name in hard:
                if name in held or np.linalg.norm(g @ Z) <= 1e-9 * max(1.0, np.linalg.norm(g)):
                    continue  # imposed above, or implied by the equalities above
                if theta[c] - g @ xk <= delta:
                    act.append((g, c, name))
            rows, cols = [], []
            if lv.A is not None:
                rows.append(np.asarray(lv.A, dtype=float))
                cols += list(range(col[f"b{k + 1}"], col[f"b{k + 1}"] + lv.A.shape[0]))
            if lv.G is not None:
                G = np.asarray(lv.G, dtype=float)
                sres = G @ xk - theta[col[f"h{k + 1}"]: col[f"h{k + 1}"] + G.shape[0]]
                viol = np.flatnonzero(sres > delta)
                # the optimal violation w* = max(0, G x - h) is unique: its distance from the kink
                margins += [(float(sres[i] / scale), f"level {k} ({lv.name!r}): soft row {int(i)} "
                             f"(G x - h = {sres[i]:.3g})") for i in viol]
                sat = np.flatnonzero(sres <= delta)  # w* = 0: a hard row G x <= h below
                rows.append(G[viol])
                cols += [col[f"h{k + 1}"] + int(i) for i in viol]
                hard += [(G[i], col[f"h{k + 1}"] + int(i), f"row {int(i)} of level {k}") for i in sat]
            Aeq = np.vstack(rows) if rows else np.zeros((0, N))
            if act:
                # multipliers from the level's optimum (A x* and w* are unique, so is the gradient):
                # Z'(grad + H'mu) = 0; only rows with mu > 0 bind, the others a later check judges
                grad = Aeq.T @ (Aeq @ xk - theta[cols]) if Aeq.shape[0] else np.zeros(N)
                H = np.array([g for g, _, _ in act])
                mu = np.linalg.lstsq((H @ Z).T, -(Z.T @ grad), rcond=None)[0]
                gscale = 1.0 + float(np.abs(grad).max(initial=0.0))
                binding = [j for j in range(len(act)) if mu[j] > 1e-7 * gscale]
                for j in binding:
                    held.add(act[j][2])
                    margins.append((float(mu[j] / gscale), f"level {k} ({lv.name!r}): {act[j][2]} "
                                                           f"active, multiplier {mu[j]:.3g}"))
                act = [act[j] for j in binding]
            if act:
                H = np.array([g for g, _, _ in act])
                HZ = H @ Z
                _, sh_, Vt = np.linalg.svd(HZ, full_matrices=True)
                r_h = int(np.sum(sh_ > 1e-9 * max(1.0, sh_.max(initial=0.0))))
                licq = float(sh_.min(initial=np.inf) / max(1.0, sh_.max(initial=0.0))) if r_h == len(act) else 0.0
                margins.append((licq, f"level {k} ({lv.name!r}): active rows "
                                      f"{[n for _, _, n in act]} (independence)"))
                ZH = Z @ np.linalg.pinv(HZ)
                X = X - ZH @ (H @ X)
                for j, (_, c, _) in enumerate(act):
                    X[:, c] += ZH[:, j]
                Z = Z @ Vt[r_h:].T
            if Aeq.shape[0] and Z.shape[1]:
                M = Aeq @ Z
                _, S, Vt = np.linalg.svd(M, full_matrices=True)
                thr = rt * max(S.max(initial=0.0), 1.0)
                rank = int(np.sum(S > thr))
                keep = S[rank - 1] / thr if rank else np.inf
                drop = thr / S[rank] if rank < S.size and S[rank] > 0 else np.inf
                margins.append((float(min(keep, drop)) / RANK_GAP,
                                f"level {k} ({lv.name!r}): rank {rank} of A_k Z against its threshold"))
                if rank:
                    Sr, Vr = S[:rank], Vt[:rank].T
                    ZMp = Z @ (Vr / Sr) @ (M @ Vr / Sr).T
                    X = X - ZMp @ (Aeq @ X)
                    for j, c in enumerate(cols):
                        X[:, c] += ZMp[:, j]
                    Z = Z @ Vt[rank:].T
                ranks.append(rank)
            else:
                ranks.append(0)
        x = X @ theta
        # every other inequality row must hold strictly at the answer: one at its bound that no
        # level imposed (a weakly active row, or a soft row at the kink of max(0, .)^2) is a kink
        fscale = 1.0 + float(np.abs(x).max(initial=0.0))
        margins += [(float((theta[c] - g @ x) / fscale), f"{name} (slack {theta[c] - g @ x:.3g} at the "
                     "answer)") for g, c, name in hard if name not in held]
        gap = float(np.abs(x - result.details["z"]).max(initial=0.0)) / (1.0 + float(np.abs(x).max(initial=0.0)))
        details = {"ranks": ranks, "nullspace_dim": int(Z.shape[1]), "program_gap_rel": gap,
                   "field": "levels"}
        if not margins:
            margins.append((np.inf, "no inequality row"))
        margin, where = min(margins)
        details["where"] = where
        if gap > 1e-6:
            verdict = Differentiability(None, f"the active sets read off the program's solve do not "
                                        f"reproduce it (relative gap {gap:.3g}); the piece is not known",
                                        "none", float(margin), details)
        elif Z.shape[1]:
            verdict = Differentiability(False, f"the solution is not unique ({Z.shape[1]} free "
                                        "directions after the last level)", "numerical", 0.0, details)
        elif margin <= 1e-6:
            verdict = Differentiability(False, f"no strict complementarity / a degenerate piece at "
                                        f"{where} (margin {margin:.3g})", "numerical", float(margin), details)
        else:
            verdict = Differentiability(True, f"strictly complementary piece, smallest margin "
                                        f"{margin:.3g} at {where}", "numerical", float(margin), details)
        return x, X, verdict

    def forward(self, *data: Any) -> HierarchyState:
        """``x = X theta`` for data ``(e, b1, h1, ..., h0)`` (any may carry a leading batch axis).

        Raises:
            ConstraintError: ``E x = e`` is inconsistent (the hierarchy needs a nonempty ``S_0``).
        """
        theta, flags, batch = self._theta(data)
        res = {"base_violation_rel": 0.0}
        if self.inequality:
            pieces = [self._piece(row) for row in theta]
            x = np.array([p_[0] for p_ in pieces])
            maps = [(p_[1], p_[2]) for p_ in pieces]
            res["program_gap_rel"] = max(p_[2].details.get("program_gap_rel", 0.0) for p_ in pieces)
        else:
            x = theta @ self.jacobian.T
            maps = [(self.jacobian, self.verdict)]
        if self.program.base is not None:
            E = self.program.base[0]
            e = theta[:, self._col["e"]: self._col["e"] + E.shape[0]]
            gap = np.abs(x @ E.T - e).max(initial=0.0) / (1.0 + np.abs(e).max(initial=0.0))
            if gap > 1e-9:
                raise ConstraintError(f"e: E x = e is inconsistent (relative least-squares residual "
                                      f"{gap:.3g}); the hierarchy needs a nonempty S_0", field="e")
            res["base_violation_rel"] = float(gap)
        return HierarchyState(self, x[0] if batch is None else x, batch, res, flags, maps)

    def differentiability(self, *data: Any) -> Differentiability:
        """The verdict at the data: the levels' ranks and, with inequalities, strict
        complementarity of each level's active set (the worst batch item)."""
        st_ = self.forward(*data)
        order = {False: 0, None: 1, True: 2}
        return min((v for _, v in st_._maps), key=lambda v: (order[v.differentiable], v.margin))


class HierarchyState(LayerState):
    """A hierarchy forward solve: ``x`` and the linear map ``X`` of its piece (per item)."""

    def __init__(self, layer, x, batch, residuals, flags, maps) -> None:
        """Built by :meth:`HierarchyLayer.forward`: ``layer``, ``x``, ``batch``, ``residuals`` as in
        :class:`LayerState`; ``flags`` which data were batched; ``maps`` the ``(X, verdict)`` of
        each item (one, shared, without inequalities)."""
        self.layer, self.x, self.batch, self.residuals, self._flags = layer, x, batch, residuals, flags
        self._maps = maps

    def _map(self, i: int):
        return self._maps[0 if len(self._maps) == 1 else i]

    def vjp(self, g_x: Any) -> tuple[np.ndarray, ...]:
        """Cotangents of the data: ``X' g`` split by datum.

        Raises:
            NotDifferentiableError: a rank at a change, no strict complementarity (module docstring).
        """
        g = np.atleast_2d(self._cotangent(g_x))
        for _, verdict in self._maps:
            verdict.require()
        G = np.array([g[i] @ self._map(i)[0] for i in range(g.shape[0])])
        off = self.layer._offsets
        parts = [G[:, off[i]: off[i + 1]] for i in range(len(off) - 1)]
        if self.batch is None:
            parts = [p_[0] for p_ in parts]
        return self._reduce(parts, self._flags)

    def jvp(self, *tangents: Any) -> np.ndarray:
        """``dx = X dtheta`` for tangents of the data (``None``: zero).

        Raises:
            NotDifferentiableError: as :meth:`vjp`.
        """
        ts = self._tangents(tangents)
        for _, verdict in self._maps:
            verdict.require()
        B = 1 if self.batch is None else self.batch
        dtheta = np.concatenate([np.reshape(t, (B, -1)) for t in ts], axis=1)
        dx = np.array([self._map(i)[0] @ dtheta[i] for i in range(B)])
        return dx[0] if self.batch is None else dx


def hierarchy(program_or_scene, levels=None, *, constraints=None, inequalities=None,
              rank_tolerance: float = 1e-9, blocks: dict | None = None,
              backend: str = "proxsuite") -> HierarchyLayer:
    """The differentiable hierarchy of a :class:`~onnverify.programs.HierarchyProgram`, or of
    ``build_hierarchy(scene, levels, ...)`` when given a scene and levels.

    Args:
        program_or_scene: a built :class:`~onnverify.programs.HierarchyProgram` (e.g. from
            :func:`onnverify.programs.build_paper_hierarchy`), or a scene.
        levels: the levels, with a scene (as :func:`onnverify.programs.build_hierarchy`).
        constraints, inequalities, rank_tolerance, blocks: as in ``build_hierarchy`` (with a scene).
        backend: QP backend for the forward solve of levels with inequalities.

    Raises:
        InvalidValueError: a program together with levels, or a scene without them.
    """
    from onnverify.programs.hierarchy import HierarchyProgram, build_hierarchy

    if isinstance(program_or_scene, HierarchyProgram):
        if levels is not None or constraints is not None or inequalities is not None or blocks is not None:
            raise InvalidValueError("levels: give a HierarchyProgram alone, or a scene with levels",
                                    field="levels")
        return HierarchyLayer(program_or_scene, backend=backend)
    if levels is None:
        raise InvalidValueError("levels: expected the hierarchy's levels (or a HierarchyProgram)",
                                field="levels")
    program = build_hierarchy(program_or_scene, levels, constraints=constraints, inequalities=inequalities,
                              rank_tolerance=rank_tolerance, blocks=blocks)
    return HierarchyLayer(program, backend=backend)
