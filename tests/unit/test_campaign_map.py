"""map_tasks: input order, serial/pool equivalence, errors that name the item, bad arguments."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from onnverify.campaign import default_workers, map_tasks
from onnverify.errors import InvalidValueError, SchedulerError, TaskFailedError


def _seeded_draw(seed: int) -> tuple[int, float]:
    # Deterministic in its input, so every executor must return the same value.
    rng = np.random.default_rng(seed)
    return seed, float(rng.standard_normal(50) @ rng.standard_normal(50))


def _slow_first(item: int) -> int:
    # Item 0 finishes last: results must still come back in input order.
    time.sleep(0.2 if item == 0 else 0.0)
    return item * item


def _fail_on_three(item: int) -> int:
    if item == 3:
        raise ValueError(f"item {item} is bad")
    return item


def test_serial_returns_results_in_input_order():
    assert map_tasks(_slow_first, range(5), max_workers=1) == [0, 1, 4, 9, 16]


def test_pool_returns_results_in_input_order():
    assert map_tasks(_slow_first, range(5), max_workers=2) == [0, 1, 4, 9, 16]


def test_pool_and_serial_give_identical_results():
    seeds = list(range(8))
    assert map_tasks(_seeded_draw, seeds, max_workers=2) == map_tasks(
        _seeded_draw, seeds, max_workers=1
    )


def test_empty_and_single_item_run_serially():
    assert map_tasks(_slow_first, [], max_workers=4) == []
    # A lambda is not picklable: one item must not need a pool at all.
    assert map_tasks(lambda x: x + 1, [41]) == [42]


@pytest.mark.parametrize("workers", [1, 2])
def test_task_error_names_the_item_and_chains_the_cause(workers):
    with pytest.raises(TaskFailedError, match=r"task 3 \(item=3\) failed: ValueError: item 3 is bad") as info:
        map_tasks(_fail_on_three, range(6), max_workers=workers)
    assert info.value.index == 3
    assert isinstance(info.value.__cause__, ValueError)


def test_default_workers_is_positive():
    assert default_workers() >= 1


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"max_workers": 0}, InvalidValueError, r"max_workers=0: expected a positive integer"),
        ({"max_workers": 1.5}, InvalidValueError, r"max_workers=1.5"),
        ({"max_workers": True}, InvalidValueError, r"max_workers=True"),
        ({"scheduler": "localhost:8786"}, SchedulerError, r"expected an address 'tcp://HOST:PORT'"),
        ({"scheduler": "tcp://localhost"}, SchedulerError, r"expected an address"),
        ({"scheduler": "tcp://localhost:99999"}, SchedulerError, r"expected a port in 1..65535"),
        ({"scheduler": "tcp://a:1", "client": object()}, InvalidValueError, r"client= and scheduler="),
        ({"connect_timeout_s": 0}, InvalidValueError, r"connect_timeout_s=0"),
    ],
)
def test_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        map_tasks(_slow_first, [1, 2], **kwargs)


def test_fn_must_be_callable():
    with pytest.raises(InvalidValueError, match=r"fn: expected a callable, got int"):
        map_tasks(3, [1])


def test_unreachable_scheduler_fails_within_the_timeout():
    address = f"tcp://127.0.0.1:{_closed_port()}"
    start = time.perf_counter()
    with pytest.raises(SchedulerError, match=rf"scheduler='{address}': could not connect within 1 s"):
        map_tasks(_slow_first, [1, 2], scheduler=address, connect_timeout_s=1.0)
    assert time.perf_counter() - start < 15.0


def test_progress_is_silent_when_stderr_is_not_a_terminal(capsys):
    assert map_tasks(_slow_first, range(3), max_workers=1, progress="squares") == [0, 1, 4]
    assert capsys.readouterr().err == ""
