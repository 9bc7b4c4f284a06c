"""The paper audited: every registered claim certified on its canonical input.

A claim's ``canonical_input()`` is the paper's own numeric example where the paper gives one
(``P.delay_example`` uses ``ln(2.5)/(1.2 x 0.8)``), otherwise a small input of the kind the
claim is about. Every registered id appears in the audit: a claim whose canonical input cannot
be built, or whose computation crashes, gets an INCONCLUSIVE certificate saying why.
"""

from __future__ import annotations

import datetime as _dt
import time
from collections.abc import Iterable
from typing import Any

from certificates.certify import CertificateSet, _selected, run_tasks

__all__ = ["audit"]


def audit(
    *,
    claims: Iterable[str] | None = None,
    backend: str = "direct",
    tolerance: Any = "default",
    max_workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: bool = True,
) -> CertificateSet:
    """Certify each claim (default: every registered one) on its ``canonical_input()``.

    ``claims`` selects claim ids (default: all). ``backend``, ``tolerance``, ``max_workers``,
    ``scheduler``, ``client`` and ``progress`` mean what they mean in
    :func:`certificates.certify`: the QP backend and tolerance tier of every solve, the size
    of the local process pool, a Dask scheduler address or client to run on instead, and
    whether to show a progress bar. The canonical inputs are built inside the tasks, so that
    building them runs in parallel too.

    Returns:
        A :class:`CertificateSet` of kind ``"audit"`` with exactly one certificate per claim id.
    """
    from certificates._internal.tasks import CertifyTask, run_audit_task
    from certificates.claim import tolerance_value

    tolerance_value(tolerance)
    start = time.perf_counter()
    selected = _selected(claims)
    tasks = [CertifyTask(c.id, None, backend, tolerance) for c in selected]
    done = run_tasks(
        run_audit_task,
        tasks,
        description="audit",
        max_workers=max_workers,
        scheduler=scheduler,
        client=client,
        progress=progress,
    )
    provenance = {
        "scene_file": None,
        "design_file": None,
        "inputs": "canonical_input() of each claim",
        "backend": backend,
        "tolerance": tolerance if isinstance(tolerance, (str, int, float)) else repr(tolerance),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    return CertificateSet(
        certificates=tuple(sorted(done, key=lambda c: c.claim)),
        kind="audit",
        provenance=provenance,
        elapsed_s=time.perf_counter() - start,
    )
