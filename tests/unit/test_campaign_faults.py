"""Campaign faults: no orphan workers after the parent is killed; every network wait is bounded."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from onnverify.campaign import map_tasks
from onnverify.errors import SchedulerError, TaskFailedError

ROOT = Path(__file__).resolve().parents[2]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purpose
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_pool_workers_die_with_their_killed_parent(tmp_path):
    pids = tmp_path / "pids"
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from onnverify.campaign import map_tasks

        def task(i):
            with open({str(pids)!r}, "a") as fh:
                fh.write(f"{{os.getpid()}}\\n")
            time.sleep(120)

        if __name__ == "__main__":
            map_tasks(task, [0, 1], max_workers=2)
    """))
    parent = subprocess.Popen([sys.executable, str(script)])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not pids.exists() or len(pids.read_text().split()) < 2):
        time.sleep(0.1)
    workers = [int(p) for p in pids.read_text().split()]
    assert len(workers) == 2 and all(_alive(p) for p in workers)
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    alive = [p for p in workers if _alive(p)]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived their killed parent"


def _server(reply: bytes | None) -> tuple[socket.socket, int]:
    """A loopback TCP server that is not Dask: silent (reply None) or sending a banner."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    server.settimeout(30)

    def serve() -> None:
        conns = []
        try:
            for _ in range(4):
                conn, _ = server.accept()
                conns.append(conn)
                if reply is not None:
                    conn.sendall(reply)
        except OSError:
            pass
        time.sleep(15)
        for c in conns:
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


@pytest.mark.parametrize("reply", [None, b"SSH-2.0-OpenSSH_9.2\r\n" * 4], ids=["silent", "banner"])
def test_a_server_that_is_not_dask_fails_fast_with_a_named_error(reply):
    server, port = _server(reply)
    start = time.monotonic()
    try:
        with pytest.raises(SchedulerError, match=f"scheduler='tcp://127.0.0.1:{port}'"):
            map_tasks(abs, [1, 2], scheduler=f"tcp://127.0.0.1:{port}", connect_timeout_s=2.0)
    finally:
        server.close()
    assert time.monotonic() - start < 2.0 + 5.0 + 10.0  # the timeout, the bound's slack, and a loaded CI


def test_a_failed_task_names_a_huge_item_briefly():
    big = {"nodes": list(range(10**6))}
    err = TaskFailedError(3, big, ValueError("boom"))
    assert "task 3" in str(err) and "boom" in str(err) and len(str(err)) < 400
