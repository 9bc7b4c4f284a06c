"""The project's own bad-input and fault corpus (issue 14), and the command behind the README's
"Reliability" table.

Run from the repository root::

    python -m benchmarks.reliability --out reliability-out            # every case (~650), minutes
    python -m benchmarks.reliability --quick --out /tmp/rel          # a few per class, under a minute
    python -m benchmarks.reliability --list                          # what there is
    python -m benchmarks.reliability --only report/SIGKILL qp/liar   # cases whose id starts so
    python benchmarks/reliability/run.py --out DIR                   # the same, as a script

Each case runs in a fresh process (``python -m onnverify ...``, or a Python snippet through
:data:`harness.PROBE`) in its own directory under a time limit, and is classified by the checker
written for it against the truth it carries (:class:`harness.Outcome`): ``OK`` (a correct result,
or a named error from ``onnverify.errors``/``solvers.errors``/``certificates.errors`` that names
the field; exit 2 for CLI usage errors), ``TRACEBACK``, ``SILENT_WRONG``, ``LOST_REPORT``,
``HUNG``, ``NOISY`` (a warning or a native solver's log on the console) and ``UNCLEAR`` (a named
error that does not name the field, or the wrong exit code).

The classes follow the issue: ``silent_wrong`` (:mod:`cases_qp` problems with a closed-form
truth, lying backends, :mod:`cases_inject` Markdown/HTML injection), ``lost_data``
(:mod:`cases_reports`: signals at each stage of a report write, concurrent writers, full disks,
orphan workers), ``unbounded`` (:mod:`cases_unbounded`) and ``tracebacks`` (:mod:`cases_files`:
the bundled example files mutated with a fixed seed, and the issue's own inputs; the QP API's
malformed data). Output: ``DIR/results.json`` (every case: truth, outcome, detail, command,
output when it failed) and ``DIR/reliability.md`` (the table per class, the failing cases, the
machine and the command); ``--readme FILE`` also writes the proposed README section. Exit 1 when
a case is not OK. ``tests/integration/test_reliability_corpus.py`` runs ``--quick`` in CI.
"""
