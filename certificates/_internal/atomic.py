"""One report directory written as one atomic set: never a mix of two runs, never a truncated file.

The files are written into a fresh temporary directory beside the target (same filesystem), each
fsync'ed, and the directory is then swapped into place: ``renameat2(RENAME_EXCHANGE)`` on Linux
exchanges the old and the new directory in one step (the previous report stays whole until that
instant), elsewhere two renames under the lock. A ``filelock`` lock beside the target serializes
concurrent writers. The target is refused when it is a symbolic link, holds a link among the
report files (always), or holds files that are not an onnverify report (unless ``force``): a
report never deletes a user's own files by surprise. A previous onnverify report in the target is replaced, and its run id
is returned so the caller can say so.

When writing fails after the computation (a full disk, a file in the way, data that cannot be
serialized), the JSON is saved to a fallback file in the system temporary directory and the
:class:`~certificates.errors.ReportError` names it, so no result is lost.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from certificates.errors import ReportError

__all__ = ["REPORT_FILES", "Streamed", "write_atomic_set"]

#: The files of a report directory, by format.
REPORT_FILES: Mapping[str, str] = {"json": "report.json", "md": "report.md", "html": "report.html"}
_LOCK_TIMEOUT_S = 120.0
_RENAME_EXCHANGE = 2


class Streamed:
    """A file's text that ``write(fh)`` writes piece by piece into the open text file ``fh``,
    instead of a function returning it whole (a large report.json); it is written straight into
    the staging directory, so a failure midway still leaves the target as it was."""

    def __init__(self, write: Callable[[Any], None]) -> None:
        self.write = write


_SERIALIZING = (ValueError, TypeError, RecursionError, OverflowError)


class _Discard:
    """A text sink that keeps nothing (the dry run of a :class:`Streamed` text)."""

    def write(self, text: str) -> int:
        return len(text)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two directories (Linux renameat2); ``False`` where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def _previous_run(target: Path, *, force: bool) -> str | None:
    """Check ``target`` may be replaced; return the run id of the report it holds (or None)."""
    if target.is_symlink():
        raise ReportError(f"directory={str(target)!r}: is a symbolic link; refusing to write through it", field="directory")
    if not target.exists():
        return None
    if not target.is_dir():
        raise ReportError(f"directory={str(target)!r}: exists and is not a directory", field="directory")
    entries = list(target.iterdir())
    for entry in entries:
        if entry.is_symlink():
            raise ReportError(f"directory={str(target)!r}: {entry.name} is a symbolic link; refusing to follow it "
                              "out of the report directory", field="directory")
    foreign = sorted(e.name for e in entries if e.name not in REPORT_FILES.values())
    if foreign and not force:
        raise ReportError(f"directory={str(target)!r}: holds files that are not an onnverify report ({', '.join(foreign[:5])}); "
                          "choose another directory or pass force=True (--force) to replace it", field="directory")
    try:
        data = json.loads((target / REPORT_FILES["json"]).read_text(encoding="utf-8"))
        return str((data.get("provenance") or {}).get("run_id") or "unknown")
    except (OSError, ValueError, AttributeError):
        return "unknown" if entries else None


def _fallback(rendered: Mapping[str, str], run_id: str, streamed: Mapping[str, Streamed] | None = None) -> str | None:
    """Save what was rendered (JSON first) where it can still go; the path, or None."""
    streamed = streamed or {}
    for key in ("json", "md", "html"):
        if key not in rendered and key not in streamed:
            continue
        path = None
        try:
            fd, path = tempfile.mkstemp(prefix=f"onnverify-report-{run_id}-", suffix=f".{key}")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                if key in rendered:
                    fh.write(rendered[key])
                else:
                    streamed[key].write(fh)
            return path
        except (OSError, *_SERIALIZING):
            if path is not None:
                with contextlib.suppress(OSError):
                    os.unlink(path)
            continue
    return None


def _render(texts: Mapping[str, Callable[[], str] | Streamed], run_id: str) -> dict[str, str]:
    """Every text rendered before anything is written (a failure here writes nothing); a
    :class:`Streamed` one is checked by a dry run here and written later, into the staging
    directory."""
    rendered: dict[str, str] = {}
    for key in REPORT_FILES:
        try:
            if isinstance(texts[key], Streamed):
                texts[key].write(_Discard())  # a dry run: it fails here, in file order, or not at all
            else:
                rendered[key] = texts[key]()  # type: ignore[operator]
        except _SERIALIZING as err:
            saved = _fallback(rendered, run_id) if rendered else None
            where = f"; what could be rendered was saved to {saved}" if saved else ""
            raise ReportError(f"report.{key}: the results cannot be serialized ({type(err).__name__}: "
                              f"{str(err)[:200]}){where}", field=f"report.{key}") from err
    return rendered


def write_atomic_set(directory: str | os.PathLike, texts: Mapping[str, Callable[[], str] | Streamed], *, run_id: str,
                     force: bool = False) -> tuple[dict[str, Path], str | None]:
    """Write ``texts`` (format -> a function returning the file's text, or a :class:`Streamed`
    writer of it) as ``directory`` in one atomic step; returns the paths by format and the run
    id of the report it replaced (or None)."""
    if not str(directory).strip():
        raise ReportError("directory='': give the directory to write the report into", field="directory")
    target = Path(directory).absolute()
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportError(f"directory={str(directory)!r}: cannot create its parent ({err})", field="directory") from err
    import filelock

    rendered = _render(texts, run_id)
    streamed = {key: value for key, value in texts.items() if isinstance(value, Streamed)}
    lock = filelock.FileLock(str(parent / f".{target.name}.lock"), timeout=_LOCK_TIMEOUT_S)
    staging: Path | None = None
    try:
        with lock:
            # staging left by a writer that was killed: under the lock no other writer is active
            for stale in [*parent.glob(f".{target.name}.tmp-*"), *parent.glob(f".{target.name}.old-*")]:
                shutil.rmtree(stale, ignore_errors=True)
            replaced = _previous_run(target, force=force)
            staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=parent))
            for key, name in REPORT_FILES.items():
                with open(staging / name, "w", encoding="utf-8") as fh:
                    if key in streamed:
                        try:
                            streamed[key].write(fh)
                        except _SERIALIZING as err:
                            saved = _fallback(rendered, run_id)
                            where = f"; what could be rendered was saved to {saved}" if saved else ""
                            raise ReportError(f"report.{key}: the results cannot be serialized ({type(err).__name__}: "
                                              f"{str(err)[:200]}){where}", field=f"report.{key}") from err
                    else:
                        fh.write(rendered[key])
                    fh.flush()
                    os.fsync(fh.fileno())
            os.chmod(staging, 0o755)
            if target.exists():
                if not _exchange(staging, target):
                    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
                    os.rmdir(old)
                    os.rename(target, old)
                    os.rename(staging, target)
                    staging = old
                shutil.rmtree(staging, ignore_errors=True)  # now the previous report
            else:
                os.rename(staging, target)
            staging = None
    except filelock.Timeout as err:
        raise ReportError(f"directory={str(directory)!r}: another writer holds {lock.lock_file} for over "
                          f"{_LOCK_TIMEOUT_S:g} s", field="directory") from err
    except ReportError:
        raise
    except OSError as err:
        saved = _fallback(rendered, run_id, streamed)
        where = f"; the results were saved to {saved}" if saved else "; the results could not be saved anywhere"
        raise ReportError(f"directory={str(directory)!r}: writing the report failed ({type(err).__name__}: {err}){where}",
                          field="directory") from err
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    return {key: target / name for key, name in REPORT_FILES.items()}, replaced
