"""map_tasks on a Dask LocalCluster of two worker processes gives the rows a local run gives."""

from __future__ import annotations

import numpy as np
import pytest

from onnverify.campaign import map_tasks
from onnverify.errors import TaskFailedError

distributed = pytest.importorskip("distributed")


def _seeded_draw(seed: int) -> tuple[int, float]:
    rng = np.random.default_rng(seed)
    return seed, float(rng.standard_normal(50) @ rng.standard_normal(50))


def _fail_on_two(item: int) -> int:
    if item == 2:
        raise KeyError(f"no entry {item}")
    return item


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        silence_logs=40,
    ) as local:
        yield local


@pytest.fixture(scope="module")
def client(cluster):
    with distributed.Client(cluster, set_as_default=False) as dask_client:
        yield dask_client


def test_dask_client_gives_the_same_results_as_serial(client):
    seeds = list(range(10))
    # Equal items must stay separate tasks (pure=False), not be deduplicated.
    seeds += [3, 3]
    assert map_tasks(_seeded_draw, seeds, client=client) == map_tasks(
        _seeded_draw, seeds, max_workers=1
    )


def test_dask_scheduler_address_gives_the_same_results_as_the_pool(cluster):
    seeds = list(range(6))
    assert map_tasks(_seeded_draw, seeds, scheduler=cluster.scheduler_address) == map_tasks(
        _seeded_draw, seeds, max_workers=2
    )


def test_dask_task_error_names_the_item(client):
    with pytest.raises(TaskFailedError, match=r"task 2 \(item=2\) failed: KeyError") as info:
        map_tasks(_fail_on_two, range(4), client=client)
    assert isinstance(info.value.__cause__, KeyError)
    # The client stays usable after a failed campaign.
    assert map_tasks(_fail_on_two, [0, 1], client=client) == [0, 1]


_TIMING_FIELDS = {"setup_time_s", "solve_time_s", "overhead_s", "build_time_s", "check_time_s"}


def _without_timings(runs):
    return [
        tuple((k, _Float(v) if isinstance(v, float) else v) for k, v in vars(r).items()
              if k not in _TIMING_FIELDS and v == v)
        for r in runs
    ]


class _Float(float):
    """A float that equals another to rounding (rel 1e-12): a residual recomputed in another process
    can differ in its last bits (BLAS kernels pick their summation order by the arrays' alignment),
    and a row's floats were seen differing by ~1e-16 between the serial and the pooled run."""

    def __eq__(self, other):
        return isinstance(other, float) and abs(self - other) <= 1e-12 * max(abs(self), abs(other)) + 1e-15

    __hash__ = float.__hash__


@pytest.mark.backend("osqp")
def test_compare_rows_are_the_same_locally_on_a_pool_and_on_dask(client):
    import solvers
    from solvers.comparison import compare

    rng = np.random.default_rng(5)
    problems = {}
    for i in range(3):
        M = rng.standard_normal((10, 10))
        problems[f"p{i}"] = solvers.QP(M @ M.T + np.eye(10), rng.standard_normal(10),
                                       rng.standard_normal((3, 10)), rng.standard_normal(3))
    kwargs = {"backends": ["direct", "osqp"], "tolerance": ["default", "high"]}
    serial = compare(problems, **kwargs)
    pooled = compare(problems, max_workers=2, **kwargs)
    on_dask = compare(problems, client=client, **kwargs)
    assert _without_timings(serial.runs) == _without_timings(pooled.runs)
    assert _without_timings(serial.runs) == _without_timings(on_dask.runs)


@pytest.mark.backend("osqp")
def test_bench_cli_on_dask_writes_the_rows_of_a_local_run(cluster, tmp_path):
    from onnverify.cli import main
    from solvers.comparison import Comparison

    argv = ["bench", "--programs", "cpl", "ccl", "--sizes", "20", "40", "--backends", "direct",
            "osqp", "structured", "--repeats", "1"]
    assert main([*argv, "--workers", "1", "--report", str(tmp_path / "local")]) == 0
    assert main([*argv, "--scheduler", cluster.scheduler_address,
                 "--report", str(tmp_path / "dask")]) == 0
    local = Comparison.from_csv(tmp_path / "local" / "results.csv")
    remote = Comparison.from_csv(tmp_path / "dask" / "results.csv")
    assert len(local.runs) == 2 * 2 * 3
    assert _without_timings(local.runs) == _without_timings(remote.runs)
