"""Theorem 1's claims (T1.*) on their sparse route: the same verdicts as the dense route, and the
cost of ``certify`` at the scale of a scene graph.

    python benchmarks/bench_t1_sparse.py [--compare-edges 1000] [--sizes 3000 10000] [--json OUT.json]

1. On one medium scene (``--compare-edges``) each T1 claim runs twice in this process: the dense
   route (``SPARSE_ABOVE`` raised) and the sparse one (certified Lanczos + Cholesky enclosures,
   ``SPARSE_ABOVE`` lowered). Printed: both verdicts and rigors and the time ratio dense/sparse
   measured in the same run.
2. At each of ``--sizes`` edges (``bench_certify_scale.geometric_scene``) ``certify`` runs the six
   claims alone (``claims=[T1.*]``, one worker, 2 GiB): per claim the verdict, wall and CPU
   seconds and the peak private / RSS memory of its process, as ``certify`` records them.

BLAS threads are pinned to 1 (on a loaded 2-core machine two BLAS threads make a vector norm of
1e4 entries 1000x slower). Times on a shared machine are noisy: compare the ratios.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

T1 = ("T1.fixed_point", "T1.averaged", "T1.averaged.corrected", "T1.rate", "T1.rate.corrected", "T1.step_range")


def compare(edges: int) -> list[dict]:
    import certificates
    from bench_certify_scale import geometric_scene
    from certificates.catalog import _onn_consensus_common as cc

    scene = geometric_scene(edges)
    saved = cc.SPARSE_ABOVE
    rows = []
    try:
        for cid in T1:
            inp = certificates.claim(cid).from_user(scene=scene)
            out = {}
            for route, threshold in (("dense", 10**9), ("sparse", 0)):
                cc.SPARSE_ABOVE = threshold
                start = time.perf_counter()
                cert = certificates.check(cid, inp)
                out[route] = (cert, time.perf_counter() - start)
            (d, td), (s, ts) = out["dense"], out["sparse"]
            rows.append({"claim": cid, "edges": scene.n_edges, "dense": f"{d.verdict} ({d.rigor})",
                         "sparse": f"{s.verdict} ({s.rigor})", "same_verdict": d.verdict is s.verdict,
                         "dense_s": td, "sparse_s": ts, "ratio_dense_over_sparse": td / ts})
    finally:
        cc.SPARSE_ABOVE = saved
    return rows


def scale(sizes: list[int]) -> list[dict]:
    from bench_certify_scale import geometric_scene
    from certificates.certification import certify

    rows = []
    for edges in sizes:
        scene = geometric_scene(edges)
        cset = certify(scene, claims=list(T1), max_workers=1, progress=False, max_memory_gb=2.0)
        for cert in cset:
            cost = cert.cost or {}
            rows.append({"claim": cert.claim, "edges": scene.n_edges, "verdict": f"{cert.verdict} ({cert.rigor})",
                         "wall_s": cost.get("wall_s"), "cpu_s": cost.get("cpu_s"),
                         "peak_private_mb": cost.get("peak_private_mb"), "peak_rss_mb": cost.get("peak_rss_mb"),
                         "estimate_mb": (cost.get("estimate") or {}).get("memory_mb")})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--compare-edges", type=int, default=1000, help="medium scene for dense vs sparse (0: skip)")
    parser.add_argument("--sizes", type=int, nargs="*", default=[3000, 10000])
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    result = {"compare": compare(args.compare_edges) if args.compare_edges else [], "scale": scale(args.sizes)}
    for r in result["compare"]:
        print(f"{r['claim']:24s} m={r['edges']:6d}  dense {r['dense']:28s} sparse {r['sparse']:28s} "
              f"same={r['same_verdict']}  dense/sparse time {r['ratio_dense_over_sparse']:.2f}")
    for r in result["scale"]:
        print(f"{r['claim']:24s} m={r['edges']:6d}  {r['verdict']:28s} wall {r['wall_s']:.2f} s  cpu "
              f"{(r['cpu_s'] or float('nan')):.2f} s  private {r['peak_private_mb']} MB  rss {r['peak_rss_mb']} MB "
              f"(estimate {r['estimate_mb']} MB)")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=str))


if __name__ == "__main__":
    main()
