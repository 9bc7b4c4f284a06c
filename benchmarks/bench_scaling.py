"""Time and memory against edges for the main operations on a scene, and the docs page of them (issue 17).

    python benchmarks/bench_scaling.py --sizes 1000 3000 10000 30000 100000 300000 1000000
        [--certify-sizes 300 1000 3000 10000] [--out docs] [--op-time-limit-s 120]
        [--op-memory-gb 4] [--repeats 3]
    python benchmarks/bench_scaling.py --from-json docs/data/scaling.json [--out docs]

Scenes: for each size a random geometric graph in the unit square (``geometric_edges`` of
``bench_scale_core.py``: mean degree about 10, largest component), with states ``S`` (3-d),
weights, ``x_hat``, ``tau`` and offsets drawn as ``geometric_scene`` of ``bench_certify_scale.py``
draws them. The arrays are made once per size, outside every timing.

Operations, each at each size in a fresh child process of its own (so that its memory is its own,
not the previous operation's; imports and a warm-up on a 6 x 6 grid happen before the timing):

* ``scene``: ``Scene(...)`` and its cycle matrix ``C`` (checked: ``m - n + 1`` rows, ``C B1 = 0``);
* ``cpl``: ``solve(build_projection(scene), backend="structured")`` (``accurate`` recorded, and
  the KKT residuals recomputed here from the scene and the returned multipliers);
* ``consensus``: ``solve(build_consensus(scene), backend="structured")``;
* ``ccl``: ``solve(build_connection(scene), backend="structured")``, gauge anchored by the default
  anchor (node 0 pinned);
* ``fr``: ``topology.forman_ricci(scene)`` (checked against the per-edge sums of eq:forman_ricci
  on 200 sampled edges);
* ``ph``: ``topology.diagrams(scene)``: H0 and H1 of the filtration ``f_t`` (eq:filtration_function,
  alpha = beta = 1) on the graph, what a user runs on a scene and what the context claims compare
  (checked: ``n`` H0 bars whose finite deaths are the minimum spanning tree's values, ``m - n + 1``
  infinite H1 bars);
* ``ph_clique``: ``topology.diagrams(edge_filtration(scene), complex="clique", max_dim=1)``
  (gudhi; the clique complex the topology claims use; its size budget may refuse it);
* ``certify``: ``certificates.certification.certify(scene, max_workers=2, ...)`` at
  ``--certify-sizes`` (checked: every registered claim in the set, a verdict, INCONCLUSIVE or not
  applicable).

Memory, per operation: ``rss_rise_mb`` (the peak resident set during the operation, ``VmHWM``
after resetting it through ``/proc/self/clear_refs``, minus the resident set at its start:
includes what C libraries allocate, misses memory the allocator reuses from freed heap) and
``traced_peak_mb`` (the ``tracemalloc`` peak over a second, untimed run, made where the first took
under 10 s: every NumPy array, none of the C libraries' own buffers); both are lower bounds, and
the figure plots their maximum (``op_mb``). ``child_peak_rss_mb`` is the ``ru_maxrss`` of the
whole child (interpreter, imports, scene, operation). For ``certify``, ``op_mb`` is the larger of
the parent's rise and the largest claim process's peak RSS (``RUSAGE_CHILDREN``).

An operation that passes ``--op-time-limit-s`` (``--certify-time-limit-s`` for certify) or whose
process tree passes ``--op-memory-gb`` (sampled every 50 ms) is killed and recorded as such, and
its larger sizes are recorded as skipped; a run whose check fails is recorded as inaccurate. The
machine (CPU, cores, RAM, versions, the factorization, the commit) and the 1-min load before and
after every operation are recorded; single-threaded BLAS. Wall seconds on a shared machine are
noisy: read the fitted exponents, and regenerate the page on a quiet machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import datetime  # noqa: E402
import functools  # noqa: E402
import importlib.metadata  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import queue  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections.abc import Mapping  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve()
ROOT = HERE.parents[1]

OPS: dict[str, str] = {
    "scene": "scene build (Scene + C)",
    "cpl": "CPL (build_projection + solve)",
    "consensus": "consensus (build_consensus + solve)",
    "ccl": "CCL (build_connection + solve)",
    "fr": "Forman-Ricci",
    "ph": "PH, graph (diagrams(scene))",
    "ph_clique": "PH, clique complex (gudhi)",
    "certify": "certify (2 workers)",
}
SCENE_OPS = [op for op in OPS if op != "certify"]
LOAD_WARN = 1.2
_MB = 1024.0 * 1024.0


@functools.lru_cache(maxsize=None)
def _load_bench(name: str) -> Any:
    """Import ``benchmarks/<name>.py`` by path (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location(f"_onnverify_bench_{name}", HERE.parent / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------------
# the scene arrays (parent)


def make_arrays(m_target: int, path: Path) -> dict[str, int]:
    """Draw one scene of about ``m_target`` edges and save its arrays to ``path`` (``.npz``)."""
    E = _load_bench("bench_scale_core").geometric_edges(m_target, seed=m_target)
    n, m = int(E.max()) + 1, int(E.shape[0])
    q = m - n + 1  # the largest component only: connected
    rng = np.random.default_rng((0, m_target))
    # as bench_certify_scale.geometric_scene draws them
    np.savez(path, edges=E, states=rng.standard_normal((n, 3)), w=rng.uniform(0.5, 2.0, m),
             x_hat=rng.standard_normal(m), tau=0.1 * rng.standard_normal(q),
             offsets=0.1 * rng.standard_normal((m, 3)))
    return {"target": m_target, "edges": m, "nodes": n, "cycles": q}


# --------------------------------------------------------------------------------------------
# one operation (child)


def _status_kb(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return float(line.split()[1])
    return float("nan")


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM (Linux >= 4.0)
        return True
    except OSError:
        return False


def _scene(d: dict, name: str = "scaling") -> Any:
    from onnverify.scene import Scene

    n = d["states"].shape[0]
    return Scene(node_ids=d["ids"] if "ids" in d else tuple(map(str, range(n))), edges=d["edges"],
                 states=d["states"], edge_weights=d["w"], x_hat=d["x_hat"], tau=d["tau"],
                 offsets=d["offsets"], name=name)


def _grid(k: int = 6) -> dict:
    E = np.array([(i * k + j, i * k + j + 1) for i in range(k) for j in range(k - 1)]
                 + [(i * k + j, (i + 1) * k + j) for i in range(k - 1) for j in range(k)])
    n, m = k * k, len(E)
    rng = np.random.default_rng(1)
    return {"edges": E, "states": rng.standard_normal((n, 3)), "w": rng.uniform(0.5, 2.0, m),
            "x_hat": rng.standard_normal(m), "tau": 0.1 * rng.standard_normal(m - n + 1),
            "offsets": 0.1 * rng.standard_normal((m, 3))}


def _run_op(op: str, d: dict, scene: Any, task: dict) -> Any:
    """The timed operation itself."""
    if op == "scene":
        s = _scene(d)
        s.C  # noqa: B018 - the cycle matrix is part of what a user pays for a scene
        return s
    if op in ("cpl", "consensus", "ccl"):
        import onnverify as ov

        build = {"cpl": ov.build_projection, "consensus": ov.build_consensus, "ccl": ov.build_connection}[op]
        return ov.solve(build(scene), backend="structured")
    if op == "fr":
        from onnverify.topology import forman_ricci

        return forman_ricci(scene)
    if op == "ph":
        from onnverify.topology import diagrams

        return diagrams(scene)
    if op == "ph_clique":
        from onnverify.topology import diagrams, edge_filtration

        return diagrams(edge_filtration(scene), complex="clique", max_dim=1)
    if op == "certify":
        from certificates.certification import certify

        return certify(scene, max_workers=task["workers"], progress=False, max_memory_gb=task["certify_memory_gb"],
                       time_limit_s=task["claim_time_limit_s"])
    raise ValueError(f"op={op!r}: expected one of {sorted(OPS)}")


def _kkt(op: str, out: Any) -> tuple[float, float]:
    """Relative KKT residuals of a solve, recomputed here: ``||A z - b||`` and ``||grad + A'y||``
    (infinity norms, over ``1 +`` the largest term), with the result's multipliers ``y``."""
    program = out.program
    scene = program.scene
    if op == "ccl":
        z = np.asarray(out.f, dtype=float).ravel()
        grad = program.L_conn @ z - program.b
        A, b = scene.anchors
    else:
        z = np.asarray(out.x, dtype=float)
        if op == "cpl":  # 1/2 ||x - x_hat||_W^2, W = diag(edge_weights), from the scene alone
            grad = np.asarray(scene.edge_weights, dtype=float) * (z - np.asarray(scene.x_hat, dtype=float))
        else:
            grad = program.qp.P @ z + program.qp.q
        A, b = scene.C, scene.tau
    b = np.asarray(b, dtype=float)
    Az, Aty = A @ z, A.T @ np.asarray(out.multipliers, dtype=float)
    primal = float(np.max(np.abs(Az - b), initial=0.0)) / (1.0 + float(np.max(np.abs(b), initial=0.0)))
    scale = 1.0 + max(float(np.max(np.abs(grad), initial=0.0)), float(np.max(np.abs(Aty), initial=0.0)))
    return primal, float(np.max(np.abs(grad + Aty), initial=0.0)) / scale


def _check(op: str, out: Any, d: dict) -> tuple[bool, str, dict]:
    """Judge the operation's result independently of the code that made it: (accurate, what, details)."""
    import scipy.sparse as sp

    E = d["edges"]
    n, m = d["states"].shape[0], E.shape[0]
    if op == "scene":
        B = sp.csr_array((np.r_[-np.ones(m), np.ones(m)], (np.r_[np.arange(m), np.arange(m)], np.r_[E[:, 0], E[:, 1]])),
                         shape=(m, n))
        C = sp.csr_array(out.C)
        CB = C @ B
        ok = C.shape == (m - n + 1, m) and (CB.nnz == 0 or float(abs(CB).max()) == 0.0)
        return ok, f"C is {C.shape[0]} x {C.shape[1]} (m - n + 1 = {m - n + 1}), max |C B1| = " + (
            f"{float(abs(CB).max()) if CB.nnz else 0.0:g}"), {"nnz_C": int(C.nnz)}
    if op in ("cpl", "consensus", "ccl"):
        primal, stationarity = _kkt(op, out)
        tol = getattr(out.tolerance, "primal", 1e-6)
        ok = bool(out.accurate) and primal <= tol and stationarity <= getattr(out.tolerance, "dual", 1e-6)
        det = out.details if isinstance(out.details, dict) else {}
        info = {k: v for k, v in det.items() if isinstance(v, (str, int, float, bool))}
        res = out.residuals
        if dataclasses.is_dataclass(res):
            res = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
        res = {str(k): float(v) for k, v in res.items() if isinstance(v, (int, float))} \
            if isinstance(res, Mapping) else {}
        return ok, (f"accurate={bool(out.accurate)}; KKT from the scene: primal {primal:.1e}, "
                    f"stationarity {stationarity:.1e} (relative)"), {
            "backend": str(out.backend), **info, "residuals": res, "kkt_primal": primal,
            "kkt_stationarity": stationarity}
    if op == "fr":
        # eq:forman_ricci as written: sums over the other edges at each end (unit node weights)
        w = d["w"]
        inc = sp.csr_array((np.ones(2 * m), (np.r_[E[:, 0], E[:, 1]], np.r_[np.arange(m), np.arange(m)])), shape=(n, m))
        rng = np.random.default_rng(0)
        worst = 0.0
        for e in rng.choice(m, size=min(200, m), replace=False):
            total = 2.0 / w[e]
            for v in E[e]:
                others = inc.indices[inc.indptr[v]:inc.indptr[v + 1]]
                others = others[others != e]
                total -= float(np.sum(1.0 / np.sqrt(w[e] * w[others])))
            ref = w[e] * total
            worst = max(worst, abs(ref - float(out[e])) / max(1.0, abs(ref)))
        ok = out.shape == (m,) and bool(np.all(np.isfinite(out))) and worst < 1e-9
        return ok, f"max relative error against the per-edge sums on 200 edges: {worst:.1e}", {}
    if op in ("ph", "ph_clique"):
        from scipy.sparse.csgraph import minimum_spanning_tree

        from onnverify.topology import edge_filtration

        f = edge_filtration(_scene(d, "check")).values
        mst = minimum_spanning_tree(sp.coo_array((f, (E[:, 0], E[:, 1])), shape=(n, n)))
        h0 = np.sort(out[0][np.isfinite(out[0][:, 1]), 1])
        ok_h0 = len(out[0]) == n and h0.size == n - 1 and np.allclose(h0, np.sort(mst.data), rtol=1e-12, atol=0.0)
        h1 = out[1]
        if op == "ph":
            ok = ok_h0 and len(h1) == m - n + 1 and bool(np.all(np.isinf(h1[:, 1])))
            what = (f"H0: {len(out[0])} bars (n = {n}), finite deaths = MST values: {ok_h0}; "
                    f"H1: {len(h1)} infinite bars (m - n + 1 = {m - n + 1})")
        else:
            ok = ok_h0 and len(h1) <= m - n + 1
            what = f"H0 = the graph's (MST values): {ok_h0}; H1: {len(h1)} bars <= m - n + 1 = {m - n + 1}"
        return ok, what, {"method": out.method, "bars": [len(x) for x in out]}
    if op == "certify":
        from certificates.registry import claims

        reported = {c.claim for c in out} | set(out.not_applicable)
        missing = sorted({c.id for c in claims()} - reported)
        inconclusive = {c.claim: c.reason[:120] for c in out if c.verdict.value.upper() == "INCONCLUSIVE"}
        return not missing, f"every registered claim reported: {not missing}" + (
            f" (missing: {', '.join(missing)})" if missing else ""), {
            "summary": {str(k): v for k, v in out.summary.items()}, "inconclusive": inconclusive,
            "not_applicable": len(out.not_applicable)}
    raise ValueError(op)


def child(task: dict) -> dict:
    """Set up, say READY, run one operation (timed, then traced), check it; return the record."""
    from onnverify.errors import OverBudgetError

    op = task["op"]
    raw = np.load(task["data"])
    d = {k: raw[k] for k in raw.files}
    d["ids"] = tuple(map(str, range(d["states"].shape[0])))
    if op != "certify":
        # imports and first-call costs stay out of the timing
        g = _grid()
        _run_op(op, g, _scene(g, "warm-up"), task)
    else:
        import certificates.certification  # noqa: F401
    scene = None
    if op != "scene":
        scene = _scene(d)
        scene.C, scene.forest, scene.B1  # noqa: B018 - cached, as for any scene in use
    print("READY", flush=True)
    out: dict = {}
    rss0 = _status_kb("VmRSS")
    reset = _reset_peak()
    cpu0, t0 = time.process_time(), time.perf_counter()
    try:
        result = _run_op(op, d, scene, task)
    except OverBudgetError as err:  # the library's own size budget (the clique expansion): recorded
        return {"refused": str(err), "wall_s_to_refusal": time.perf_counter() - t0}
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    hwm = _status_kb("VmHWM")
    out["rss_rise_mb"] = max(0.0, hwm - rss0) / 1024.0 if reset else None
    walls, cpus = [wall], [cpu]
    # repeats only where one run is short (a median of short runs; long runs are timed once)
    while op != "certify" and len(walls) < task["repeats"] and sum(walls) < 1.0:
        cpu0, t0 = time.process_time(), time.perf_counter()
        _run_op(op, d, scene, task)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - cpu0)
    out.update(wall_s=statistics.median(walls), cpu_s=statistics.median(cpus), repeats=len(walls))
    if op == "certify":
        children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        out["largest_claim_process_mb"] = children
        out["traced_peak_mb"] = None
        out["op_mb"] = max(out["rss_rise_mb"] or 0.0, children)
    elif wall < task["trace_below_s"]:
        import tracemalloc

        del result
        was_tracing = tracemalloc.is_tracing()
        if not was_tracing:
            tracemalloc.start()
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        result = _run_op(op, d, scene, task)
        out["traced_peak_mb"] = (tracemalloc.get_traced_memory()[1] - base) / _MB
        if not was_tracing:
            tracemalloc.stop()
        out["op_mb"] = max(out["rss_rise_mb"] or 0.0, out["traced_peak_mb"])
    else:
        out["traced_peak_mb"] = None
        out["op_mb"] = out["rss_rise_mb"]
    ok, what, details = _check(op, result, d)
    out.update(accurate=bool(ok), check=what, details=details,
               child_peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return out


# --------------------------------------------------------------------------------------------
# running a child under the limits (parent)


def _tree_rss_mb(pid: int) -> float:
    """Resident set of ``pid`` and its descendants, in MB (0 once gone)."""
    total, todo, seen = 0.0, [pid], set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += float(line.split()[1]) / 1024.0
                    break
            for task_dir in Path(f"/proc/{p}/task").iterdir():
                todo.extend(int(c) for c in (task_dir / "children").read_text().split())
        except (OSError, ValueError):
            continue
    return total


def run_child(task: dict, *, time_limit_s: float, memory_gb: float, setup_limit_s: float) -> dict:
    """Run one operation in a child; kill it past its time limit (from READY) or the memory budget."""
    cmd = [sys.executable, str(HERE), "--child", json.dumps(task)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    with tempfile.TemporaryFile(mode="w+") as err:
        proc = subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.PIPE, stderr=err,
                                text=True, start_new_session=True)
        lines: queue.Queue = queue.Queue()
        reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True)
        reader.start()
        start, ready_at, peak, status, result = time.perf_counter(), None, 0.0, None, None
        while True:
            try:
                line = lines.get(timeout=0.05)
                if line.startswith("READY"):
                    ready_at = time.perf_counter()
                elif line.startswith("RESULT "):
                    result = json.loads(line[len("RESULT "):])
            except queue.Empty:
                pass
            peak = max(peak, _tree_rss_mb(proc.pid))
            now = time.perf_counter()
            if proc.poll() is not None and lines.empty() and not reader.is_alive():
                break
            if peak > 1024.0 * memory_gb:
                status = "memory budget" + ("" if ready_at else " (in setup)")
            elif ready_at is None and now - start > setup_limit_s:
                status = "setup time limit"
            elif ready_at is not None and result is None and now - ready_at > time_limit_s:
                status = "time limit"
            if status:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)  # the child's own session: only what it started
                except ProcessLookupError:
                    pass
                proc.wait()
                break
        err.seek(0)
        stderr = err.read()[-1500:]
    rec = {"tree_peak_mb": peak, "elapsed_s": time.perf_counter() - start}
    if status:
        return {**rec, "status": status, "limit": time_limit_s if "time" in status else memory_gb}
    if result is None or proc.returncode != 0:
        return {**rec, "status": "failed", "returncode": proc.returncode, "stderr": stderr}
    return {**rec, **classify(result)}


def classify(result: dict) -> dict:
    """A child's result with its ``status``: ``ok``, ``inaccurate`` (the check failed) or ``refused``."""
    if "refused" in result:
        return {**result, "status": "refused", "reason": result["refused"][:300]}
    return {**result, "status": "ok" if result["accurate"] else "inaccurate"}


# --------------------------------------------------------------------------------------------
# machine and measurement


def _cmd_out(cmd: list[str]) -> str:
    try:
        return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return ""


def machine() -> dict:
    """CPU, cores, RAM, versions, the factorization available, and the commit of this tree."""
    import scipy

    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor() or "unknown")
    mem_kb = next((float(ln.split()[1]) for ln in Path("/proc/meminfo").read_text().splitlines()
                   if ln.startswith("MemTotal:")), float("nan"))
    try:
        import sksparse.cholmod  # noqa: F401

        fact = "cholmod"
    except ImportError:
        fact = "qdldl"
    versions = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}
    for dist in ("gudhi", "qdldl", "scikit-sparse"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    commit = _cmd_out(["git", "rev-parse", "--short=10", "HEAD"]) or "unknown"
    dirty = bool(_cmd_out(["git", "status", "--porcelain", "--untracked-files=no"]))
    return {"cpu": cpu, "cores": os.cpu_count(), "cores_usable": len(os.sched_getaffinity(0)),
            "ram_gib": round(mem_kb / 1024.0 ** 2, 1), "os": platform.platform(), **versions,
            "factorization": fact, "commit": commit + ("+dirty" if dirty else ""),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}


def measure(args: argparse.Namespace, runner: Any = None) -> dict:
    """Run every operation at every size and return the raw results.

    Args:
        args: from :func:`parse_args`.
        runner: ``runner(task, time_limit_s=, memory_gb=, setup_limit_s=) -> dict``; default
            :func:`run_child` (a child process per operation and size).
    """
    runner = run_child if runner is None else runner
    t_start = time.perf_counter()
    data: dict = {"machine": machine(), "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec="seconds"), "settings": {
        "sizes": args.sizes, "certify_sizes": args.certify_sizes, "op_time_limit_s": args.op_time_limit_s,
        "certify_time_limit_s": args.certify_time_limit_s, "op_memory_gb": args.op_memory_gb,
        "certify_workers": args.certify_workers, "certify_memory_gb": args.certify_memory_gb,
        "repeats": args.repeats, "ops": list(args.ops)}, "sizes": {}, "runs": []}
    plan = [(op, m) for m in args.sizes for op in SCENE_OPS if op in args.ops] + [
        ("certify", m) for m in args.certify_sizes if "certify" in args.ops]
    over: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for op, m in plan:
            if m not in data["sizes"]:
                data["sizes"][m] = make_arrays(m, Path(tmp) / f"scene_{m}.npz")
            size = data["sizes"][m]
            rec = {"op": op, "target": m, "edges": size["edges"], "nodes": size["nodes"]}
            if op in over:
                data["runs"].append({**rec, "status": "skipped", "reason": over[op]})
                print(f"{op:>10} m={size['edges']:>8}: skipped ({over[op]})", flush=True)
                continue
            certify_op = op == "certify"
            limit = args.certify_time_limit_s if certify_op else args.op_time_limit_s
            task = {"op": op, "data": str(Path(tmp) / f"scene_{m}.npz"), "repeats": args.repeats,
                    "workers": args.certify_workers, "certify_memory_gb": args.certify_memory_gb,
                    "claim_time_limit_s": args.op_time_limit_s,
                    # the traced second run only where it is cheap (the RSS rise covers large arrays)
                    "trace_below_s": min(limit / 3.0, 10.0)}
            load_before = os.getloadavg()[0]
            res = runner(task, time_limit_s=limit, memory_gb=args.op_memory_gb,
                            setup_limit_s=args.setup_time_limit_s)
            rec.update(res, load_before=load_before, load_after=os.getloadavg()[0])
            data["runs"].append(rec)
            if rec["status"] not in ("ok", "inaccurate"):
                over[op] = f"{rec['status']} at {size['edges']} edges"
            shown = f"{rec['wall_s']:.4g} s, {rec['op_mb']:.4g} MB" if "wall_s" in rec else rec["status"]
            print(f"{op:>10} m={size['edges']:>8}: {shown} [{rec['status']}] load {load_before:.2f}"
                  f"->{rec['load_after']:.2f}", flush=True)
    data["sizes"] = {str(k): v for k, v in data["sizes"].items()}
    data["wall_s"] = time.perf_counter() - t_start
    return data


# --------------------------------------------------------------------------------------------
# the page


def _ran(data: dict, op: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = [(r["edges"], r[key]) for r in data["runs"]
           if r["op"] == op and r["status"] == "ok" and r.get(key) is not None and r[key] > 0]
    if not pts:
        return np.zeros(0), np.zeros(0)
    x, y = np.array(pts, dtype=float).T
    return x, y


def slope(x: np.ndarray, y: np.ndarray) -> float | None:
    """Least-squares slope of ``log10 y`` against ``log10 x`` (None below two distinct sizes)."""
    if len(x) < 2 or np.ptp(np.log10(x)) == 0:
        return None
    return float(np.polyfit(np.log10(x), np.log10(y), 1)[0])


def slopes(data: dict) -> dict[str, dict]:
    """Per operation: fitted time and memory exponents over the sizes that ran (and over m >= 1e4)."""
    out = {}
    for op in OPS:
        x, t = _ran(data, op, "wall_s")
        xm, mem = _ran(data, op, "op_mb")
        xc, cpu = _ran(data, op, "cpu_s")
        big = x >= 1e4
        out[op] = {"sizes": len(x), "time": slope(x, t), "cpu": None if op == "certify" else slope(xc, cpu),
                   "time_large": slope(x[big], t[big]) if big.sum() >= 2 else None, "memory": slope(xm, mem)}
    return out


def figures(data: dict, fig_dir: Path) -> dict[str, Path]:
    """Write the two log-log figures (time and memory against edges)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    markers = "osD^vP*X"
    for key, name, ylabel in (("wall_s", "scaling_time.png", "wall time of the operation [s]"),
                              ("op_mb", "scaling_memory.png", "peak memory of the operation [MB]")):
        fig, ax = plt.subplots(figsize=(9.5, 5.0), dpi=110)
        xs_all, ys_all = [], []
        for k, op in enumerate(OPS):
            x, y = _ran(data, op, key)
            if len(x):
                ax.loglog(x, y, marker=markers[k % len(markers)], label=OPS[op])
                xs_all += list(x)
                ys_all += list(y)
            stopped = [r for r in data["runs"] if r["op"] == op and r["status"] in ("time limit", "memory budget")]
            for r in stopped:  # a black x at the limit it passed
                at = {("wall_s", True): r["limit"], ("op_mb", False): 1024.0 * r["limit"]}.get(
                    (key, "time" in r["status"]), np.nan)
                ax.loglog([r["edges"]], [at], marker="x", color="k", linestyle="none")
        if xs_all:
            x0, x1 = min(xs_all), max(xs_all)
            y0 = float(np.exp(np.median(np.log(ys_all))))
            xm = float(np.exp(np.median(np.log(xs_all))))
            ax.loglog([x0, x1], [y0 * x0 / xm, y0 * x1 / xm], "k--", linewidth=1, label="slope 1 (linear)")
        ax.set_xlabel("edges m of the scene [-]")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        m = data["machine"]
        loads = [r["load_before"] for r in data["runs"] if "load_before" in r]
        ax.set_title(f"{m['cpu']} ({m['cores']} cores), commit {m['commit']}, {data['started_utc'][:10]}"
                     + (f", 1-min load {min(loads):.1f} to {max(loads):.1f}" if loads else ""), fontsize=8)
        fig.tight_layout()
        paths[key] = fig_dir / name
        fig.savefig(paths[key])
        plt.close(fig)
    return paths


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "-" if v is None else format(v, spec)


def page(data: dict) -> str:
    """The Markdown of docs/scaling.md."""
    m, st = data["machine"], data["settings"]
    sl = slopes(data)
    runs = data["runs"]
    loads = [r[k] for r in runs for k in ("load_before", "load_after") if k in r]
    loads_scene = [r["load_before"] for r in runs if "load_before" in r and r["op"] != "certify"]
    sizes_cmd = " ".join(map(str, st["sizes"]))
    cert_cmd = " ".join(map(str, st["certify_sizes"]))
    if st.get("ops") and list(st["ops"]) != list(OPS):
        cert_cmd += " --ops " + " ".join(st["ops"])
    lines = [
        "# Scaling",
        "",
        "Time and memory of the main operations against the number of edges `m` of a scene, from",
        "`benchmarks/bench_scaling.py`. Scenes are random geometric graphs in the unit square (mean",
        "degree about 10, largest component, `n` about `m / 4.8` nodes, `m - n + 1` cycles) with 3-d",
        "states, weights, `x_hat`, `tau` and offsets drawn at random. Each operation runs at each size in",
        "a fresh process of its own, after its imports and a warm-up on a 6 x 6 grid; operations under",
        "one second are timed as the median of up to "
        f"{st['repeats']} runs. Every result is checked independently of the code that made it",
        "(column *check*): the solves' `accurate` flag (the library's own recomputed residuals) and",
        "their KKT residuals recomputed here from the scene and the returned multipliers, against",
        "the same tolerance; `C` has `m - n + 1` rows and `C B1 = 0`; Forman-Ricci against the per-edge sums",
        "of eq:forman_ricci; the H0 deaths against scipy's minimum spanning tree; every claim present",
        "in the certificate set.",
        "",
        "## Machine and load",
        "",
        "| | |",
        "|---|---|",
        f"| CPU | {m['cpu']} ({m['cores']} cores, {m['cores_usable']} usable) |",
        f"| RAM | {m['ram_gib']} GiB |",
        f"| software | Python {m['python']}, NumPy {m['numpy']}, SciPy {m['scipy']}, gudhi {m['gudhi']}, "
        f"qdldl {m['qdldl']}, scikit-sparse {m.get('scikit-sparse', '-')}; BLAS threads {m['blas_threads']} |",
        f"| factorization available | {m['factorization']} "
        f"(used by the structured solves: {', '.join(sorted(_used_solvers(data))) or '-'}) |",
        f"| commit | `{m['commit']}` |",
        f"| run | {data['started_utc']}, {data['wall_s'] / 60:.1f} min |",
        f"| limits | {st['op_time_limit_s']:g} s per operation ({st['certify_time_limit_s']:g} s for certify), "
        f"{st['op_memory_gb']:g} GB per process tree; certify with {st['certify_workers']} workers, "
        f"`max_memory_gb={st['certify_memory_gb']:g}`, `time_limit_s={st['op_time_limit_s']:g}` per claim |",
        f"| 1-min load | {min(loads):.2f} to {max(loads):.2f} over the run (before and after each operation; "
        "the running operation itself counts about 1) |" if loads else "| 1-min load | - |",
        "",
    ]
    if loads_scene and max(loads_scene) > LOAD_WARN:
        lines += ["!!! warning \"The machine was loaded\"",
                  f"    The 1-min load average before an operation reached {max(loads_scene):.2f} (above "
                  f"{LOAD_WARN}: other jobs shared the machine), so the wall times are inflated and noisy.",
                  "    Read the exponents and the ratios, and regenerate the page on a quiet machine.", ""]
    lines += [
        "## Time",
        "",
        "![wall time against edges, log-log](figures/scaling_time.png)",
        "",
        "## Memory",
        "",
        "![peak memory against edges, log-log](figures/scaling_memory.png)",
        "",
        "Memory is the operation's own, a lower bound: the larger of the rise of the resident set over",
        "the timed run (`VmHWM` reset at its start, minus the resident set then; counts what C libraries",
        "allocate, misses heap the allocator reuses) and the `tracemalloc` peak of a second, untimed run",
        "where the first took under 10 s (every NumPy array, none of the C libraries' own buffers).",
        "For certify it is the larger of the parent's rise and the largest claim process's peak RSS.",
        "The table also gives the whole process's peak RSS (`ru_maxrss`: interpreter, imports, scene",
        "and operation). A black x marks a size stopped at a limit.",
        "",
        "## Fitted exponents",
        "",
        "Slope of `log10` wall time (memory) against `log10 m`, least squares over the sizes that ran",
        "(`np.polyfit`); at small sizes fixed costs flatten it, so the slope over `m >= 10^4` is given",
        "beside it, and the slope of the CPU time, which the load of other jobs inflates less (for",
        "certify the CPU column is the parent's only, its claims run in worker processes). Certify's",
        "exponents mix different work: at larger sizes more claims stop at their budget (INCONCLUSIVE,",
        "counted in its check column) instead of running.",
        "",
        "The last column compares each operation with the CPL measured in the same run at the largest",
        "size where both ran (a ratio, less sensitive to the load than seconds).",
        "",
        "| operation | sizes | time exponent | time exponent, m >= 10^4 | CPU time exponent | memory exponent "
        "| stopped at | wall / CPL's |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for op, label in OPS.items():
        stop = next((f"{r['status']} at {r['edges']}" for r in runs if r["op"] == op
                     and r["status"] not in ("ok", "inaccurate", "skipped")), "")
        s = sl[op]
        lines.append(f"| {label} | {s['sizes']} | {_fmt(s['time'], '.2f')} | {_fmt(s['time_large'], '.2f')} | "
                     f"{_fmt(s.get('cpu'), '.2f')} | {_fmt(s['memory'], '.2f')} | {stop} | {_vs_cpl(data, op)} |")
    lines += [
        "",
        "## Numbers",
        "",
        "| operation | m | n | status | wall [s] | CPU [s] | op memory [MB] (RSS rise / traced) "
        "| process peak RSS [MB] | check | load before -> after |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for op in OPS:
        for r in (r for r in runs if r["op"] == op):
            if "wall_s" in r:
                mem = f"{_fmt(r.get('op_mb'))} ({_fmt(r.get('rss_rise_mb'))} / {_fmt(r.get('traced_peak_mb'))})"
                if op == "certify":
                    mem = f"{_fmt(r.get('op_mb'))} (parent {_fmt(r.get('rss_rise_mb'))} / largest claim " \
                          f"{_fmt(r.get('largest_claim_process_mb'))})"
                check = r["check"].replace("|", "/")
                if op == "certify":
                    summ = ", ".join(f"{v} {k.lower()}" for k, v in r["details"]["summary"].items() if v)
                    check += f"; {summ}; {r['details']['not_applicable']} not applicable"
                lines.append(f"| {OPS[op]} | {r['edges']} | {r['nodes']} | {r['status']} | {r['wall_s']:.4g} | "
                             f"{r['cpu_s']:.4g} | {mem} | {r['child_peak_rss_mb']:.0f} | {check} | "
                             f"{r['load_before']:.2f} -> {r['load_after']:.2f} |")
            else:
                why = r.get("reason") or (f"limit {r['limit']:g}" if "limit" in r else r.get("stderr", "")[-160:])
                why = " ".join(str(why).split()).replace("|", "/")
                lb = f"{r['load_before']:.2f} -> {r['load_after']:.2f}" if "load_before" in r else "-"
                lines.append(f"| {OPS[op]} | {r['edges']} | {r['nodes']} | {r['status']} | - | - | "
                             f"{_fmt(r.get('tree_peak_mb'), '.0f')} (sampled tree) | - | {why} | {lb} |")
    lines += [
        "",
        "## Regenerate",
        "",
        "```bash",
        f"python benchmarks/bench_scaling.py --sizes {sizes_cmd} --certify-sizes {cert_cmd} \\",
        f"    --op-time-limit-s {st['op_time_limit_s']:g} --certify-time-limit-s {st['certify_time_limit_s']:g} "
        f"--op-memory-gb {st['op_memory_gb']:g} --out docs",
        "python benchmarks/bench_scaling.py --from-json docs/data/scaling.json --out docs   # re-render only",
        "```",
        "",
        "The raw results are in [data/scaling.json](data/scaling.json). The per-claim costs of certify",
        "and their exponents are measured by `benchmarks/bench_certify_scale.py`; the solvers against",
        "their peers at these sizes by `benchmarks/bench_scale_core.py` ([Benchmarks](benchmarks.md)).",
        "",
    ]
    return "\n".join(lines)


def _vs_cpl(data: dict, op: str) -> str:
    """``t_op / t_CPL`` at the largest size where both ran to the end."""
    x, t = _ran(data, op, "wall_s")
    xc, tc = _ran(data, "cpl", "wall_s")
    common = sorted(set(x) & set(xc))
    if op == "cpl" or not common:
        return "-"
    m = common[-1]
    return f"{float(t[x == m][0] / tc[xc == m][0]):.3g}x at m = {int(m)}"


def _used_solvers(data: dict) -> set[str]:
    return {str(r["details"]["laplacian_solver"]) for r in data["runs"]
            if isinstance(r.get("details"), dict) and "laplacian_solver" in r["details"]}


def render(data: dict, out: Path) -> dict[str, Path]:
    """Write ``out/data/scaling.json``, ``out/figures/scaling_*.png`` and ``out/scaling.md``."""
    (out / "data").mkdir(parents=True, exist_ok=True)
    data = {**data, "slopes": slopes(data)}
    json_path = out / "data" / "scaling.json"
    json_path.write_text(json.dumps(data, indent=1) + "\n")
    paths = figures(data, out / "figures")
    page_path = out / "scaling.md"
    page_path.write_text(page(data))
    return {"json": json_path, "page": page_path, **paths}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000, 300000, 1000000])
    ap.add_argument("--certify-sizes", type=int, nargs="*", default=[300, 1000, 3000, 10000])
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="docs directory to write into")
    ap.add_argument("--op-time-limit-s", type=float, default=120.0, help="per operation (and per claim of certify)")
    ap.add_argument("--certify-time-limit-s", type=float, default=600.0, help="one whole certify run")
    ap.add_argument("--setup-time-limit-s", type=float, default=600.0, help="a child's setup, before READY")
    ap.add_argument("--op-memory-gb", type=float, default=4.0, help="per process tree (child and its workers)")
    ap.add_argument("--certify-workers", type=int, default=2)
    ap.add_argument("--certify-memory-gb", type=float, default=2.0, help="certify's own max_memory_gb")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of an operation under 1 s (median)")
    ap.add_argument("--ops", nargs="+", choices=list(OPS), default=list(OPS), help="a subset of the operations")
    ap.add_argument("--from-json", type=Path, default=None, help="re-render the page from this file, no measuring")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv: list[str] | None = None, runner: Any = None) -> dict:
    """Measure (or load ``--from-json``) and render; returns the paths written (``runner``: see :func:`measure`)."""
    args = parse_args(argv)
    if args.child is not None:
        print("RESULT " + json.dumps(child(json.loads(args.child))), flush=True)
        return {}
    if args.from_json is not None:
        data = json.loads(args.from_json.read_text())
    else:
        data = measure(args, runner)
    paths = render(data, args.out)
    for op, s in slopes(data).items():
        print(f"{op:>10}: time exponent {_fmt(s['time'], '.2f')} (m >= 1e4: {_fmt(s['time_large'], '.2f')}), "
              f"memory exponent {_fmt(s['memory'], '.2f')} over {s['sizes']} sizes")
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return paths


if __name__ == "__main__":
    main()
