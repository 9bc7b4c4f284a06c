"""Global initialization of eq:fusion_obj: label-consistent RANSAC over point triplets.

A triplet ``(i, j, k)`` of map A (``j, k`` among the nearest neighbours of ``i`` farther than
``2 tol`` from it, so that the triplet is likely to lie in the overlap and fixes a rotation) is matched to every triplet ``(p, q, r)`` of map B
with the same labels and the same side lengths (within ``tol``; for a similarity the sides
agree up to one common scale in ``scale_range``). Each such pair of triangles fixes a
rotation by the Umeyama fit; fits with a residual above ``tol`` (mirror images among them,
since reflections are excluded) are dropped. Hypotheses are scored by how many objects of a
subset of A land within ``eps`` of a B object of the same label, all hypotheses at once in
one k-d tree query. The best few are returned for refinement by the alternating solver.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from onnverify.fusion.transform import RigidTransform, _fit_batch


def _triangles(A: np.ndarray, tree_a: cKDTree, rng: np.random.Generator, n_samples: int, neighbours: int, tol: float):
    n = A.shape[0]
    # Look further than `neighbours` so that dense maps still offer partners farther than 2 tol.
    dist, nbr = tree_a.query(A, k=min(4 * neighbours + 1, n))
    far = dist > 2 * tol
    tris = []
    for _ in range(20 * n_samples):
        if len(tris) == n_samples:
            break
        i = int(rng.integers(n))
        cand = nbr[i][far[i]][:neighbours]
        if cand.size < 2:
            continue
        j, m = rng.choice(cand, size=2, replace=False)
        a, b, c = A[i], A[j], A[m]
        ab, ac = b - a, c - a
        sides = np.array([np.linalg.norm(ab), np.linalg.norm(ac), np.linalg.norm(c - b)])
        if sides.min() <= 2 * tol:
            continue
        # Height of c over the line ab: a thin triangle fixes the rotation badly.
        height = np.sqrt(max(sides[1] ** 2 - (ab @ ac / sides[0]) ** 2, 0.0))
        if height <= 2 * tol:
            continue
        tris.append((i, int(j), int(m), sides))
    return tris


def ransac_hypotheses(
    A: np.ndarray,
    codes_a: np.ndarray,
    B: np.ndarray,
    codes_b: np.ndarray,
    tree_b: cKDTree,
    *,
    eps: float,
    scale: bool,
    scale_range: tuple[float, float],
    rng: np.random.Generator,
    n_samples: int,
    neighbours: int,
    max_hypotheses: int,
    n_best: int,
) -> tuple[list[RigidTransform], int, str]:
    """Best ``n_best`` transforms (best first), the number of hypotheses scored, and why none (if so)."""
    tol = 2.0 * eps  # two points each within eps of their true place change a distance by < 2 eps
    tris = _triangles(A, cKDTree(A), rng, n_samples, neighbours, tol)
    if not tris:
        return [], 0, (
            f"map_a has no well-spread triplet of neighbouring objects (sides and height > 4*eps = {2 * tol:g}); "
            "the objects are nearly collinear or too close together"
        )
    none = "no label-consistent triplet of map_a matches a triplet of map_b within 2*eps"
    smin, smax = scale_range if scale else (1.0, 1.0)
    radius = max(t[3].max() for t in tris) * smax + tol
    pairs = tree_b.query_pairs(radius, output_type="ndarray")
    if pairs.size == 0:
        return [], 0, none
    u = np.concatenate([pairs[:, 0], pairs[:, 1]])
    v = np.concatenate([pairs[:, 1], pairs[:, 0]])
    duv = np.linalg.norm(B[u] - B[v], axis=1)
    order = np.argsort(u, kind="stable")
    u, v, duv = u[order], v[order], duv[order]
    hyp_src, hyp_dst = [], []
    for i, j, m, (dij, dim_, djm) in tris:
        e1 = np.flatnonzero((codes_b[u] == codes_a[i]) & (codes_b[v] == codes_a[j]))
        e2 = np.flatnonzero((codes_b[u] == codes_a[i]) & (codes_b[v] == codes_a[m]))
        if scale:
            s1 = duv[e1] / dij
            e1 = e1[(s1 >= smin) & (s1 <= smax)]
        else:
            e1 = e1[np.abs(duv[e1] - dij) < tol]
            e2 = e2[np.abs(duv[e2] - dim_) < tol]
        if e1.size == 0 or e2.size == 0:
            continue
        # Join e1 = (p, q) and e2 = (p, r) on the shared vertex p (both sorted by u).
        lo = np.searchsorted(u[e2], u[e1], side="left")
        hi = np.searchsorted(u[e2], u[e1], side="right")
        cnt = hi - lo
        if cnt.sum() == 0:
            continue
        first = np.repeat(e1, cnt)
        second = e2[np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])]
        p, q, r = u[first], v[first], v[second]
        s = duv[first] / dij if scale else np.ones(first.size)
        d_pr = duv[second]
        d_qr = np.linalg.norm(B[q] - B[r], axis=1)
        ok = (q != r) & (np.abs(d_pr - s * dim_) < tol) & (np.abs(d_qr - s * djm) < tol)
        if not ok.any():
            continue
        hyp_src.append(np.broadcast_to(A[[i, j, m]], (int(ok.sum()), 3, A.shape[1])))
        hyp_dst.append(np.stack([B[p[ok]], B[q[ok]], B[r[ok]]], axis=1))
    if not hyp_src:
        return [], 0, none
    src = np.concatenate(hyp_src)
    dst = np.concatenate(hyp_dst)
    if src.shape[0] > max_hypotheses:
        keep = rng.choice(src.shape[0], size=max_hypotheses, replace=False)
        src, dst = src[keep], dst[keep]
    R, t, s = _fit_batch(src, dst, scale)
    fit = s[:, None, None] * np.einsum("hij,hkj->hki", R, src) + t[:, None, :]
    good = np.max(np.linalg.norm(fit - dst, axis=2), axis=1) < tol
    R, t, s = R[good], t[good], s[good]
    if R.shape[0] == 0:
        return [], 0, none
    subset = rng.choice(A.shape[0], size=min(A.shape[0], 128), replace=False)
    S = A[subset]
    moved = s[:, None, None] * np.einsum("hij,kj->hki", R, S) + t[:, None, :]
    d, idx = tree_b.query(moved.reshape(-1, A.shape[1]), k=1, distance_upper_bound=eps)
    hit = np.isfinite(d)
    same = np.zeros_like(hit)
    same[hit] = codes_b[idx[hit]] == np.tile(codes_a[subset], R.shape[0])[hit]
    # Score: inliers first, then smaller residual among inliers (ties are common on grids).
    score = same.reshape(R.shape[0], -1).sum(axis=1) - np.where(same, d, 0.0).reshape(R.shape[0], -1).sum(axis=1) / (
        eps * (S.shape[0] + 1)
    )
    best = np.argsort(-score, kind="stable")[:n_best]
    return [RigidTransform(R[h], t[h], float(s[h])) for h in best], int(R.shape[0]), ""
