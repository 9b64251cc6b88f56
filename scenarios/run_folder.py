"""Run folders on disk: what counts as one, claiming one with a lock, the atomic swap into place,
and the metrics stream that survives a kill.

A run is written into ``<out>.tmp`` while ``<out>.lock`` is held (``fcntl.flock``, so a crashed
writer never leaves a stale lock) and swapped into ``<out>`` at the end with one atomic
``renameat2(RENAME_EXCHANGE)``: there is no moment at which neither the old nor the new result is
in place. ``is_run_folder`` is the one rule readers (``seeker report``, ``--resume``) apply:
a folder whose name has none of the ``LEFTOVER_SUFFIXES`` and which holds a readable
``summary.json`` with a ``status``.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from scenarios.summary import SUMMARY_FILE, RunStatus, RunSummary, write_summary

METRICS_FILE = "metrics.parquet"
# Metrics chunks of a run in progress: each a complete Parquet file, so a killed run still leaves
# a readable partial series (``pandas.read_parquet(<out>.tmp/metrics_chunks)``).
CHUNKS_DIR = "metrics_chunks"
LEFTOVER_SUFFIXES = (".tmp", ".old", ".part", ".lock")  # never a run folder
ERROR_FILE = "error.json"
_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


class RunFolderError(ValueError):
    """An output folder that must not be written (not a run folder, an earlier run without
    ``--overwrite``, or another writer holding it); the message names the folder."""


def is_run_folder(path: str | Path) -> bool:
    """True for a finished or marked run folder: no leftover suffix, a summary.json with a status."""
    p = Path(path)
    if p.name.endswith(LEFTOVER_SUFFIXES) or not p.is_dir():
        return False
    try:
        summary = json.loads((p / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and "status" in summary


def run_status(run_dir: Path) -> RunStatus | None:
    """The status recorded in a run folder's summary.json; None when it is not a run folder or
    the status is not a ``RunStatus``."""
    if not is_run_folder(run_dir):
        return None
    status = json.loads((run_dir / SUMMARY_FILE).read_text())["status"]
    return RunStatus(status) if status in tuple(RunStatus) else None


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a ``.part`` file and a rename (never half a file)."""
    part = path.with_name(path.name + ".part")
    part.write_text(text)
    os.replace(part, path)


def write_error_json(folder: Path, error: BaseException, tb: str) -> None:
    """``folder/error.json``: the exception's type, message and traceback."""
    err = {"type": type(error).__name__, "message": str(error), "traceback": tb}
    atomic_write(folder / ERROR_FILE, json.dumps(err, indent=2))


def write_error_run(out_dir: str | Path, error: BaseException, tb: str = "", run_id: str | None = None,
                    identity: dict | None = None) -> Path:
    """A run folder for a run that failed before it ran: ``error.json`` and a summary with status
    "error", ``run_id`` and ``identity`` (``RunSummary`` fields: scenario, model, ..., overrides).
    Replaces an earlier run there (a sweep's own folder); raises ``RunFolderError`` when the folder
    is locked by another writer or holds something that is not a run."""
    out = Path(out_dir)
    with folder_lock(out, "run"):
        check_out_dir(out, overwrite=True)
        tmp = fresh_tmp(out)
        write_error_json(tmp, error, tb)
        write_summary(tmp, RunSummary(status=RunStatus.error, error=f"{type(error).__name__}: {error}", run_id=run_id,
                                      **(identity or {})))
        swap_into_place(tmp, out)
    return out


def lock_path(folder: Path) -> Path:
    """The lock file of a run or sweep folder: ``<folder>.lock`` beside it (the folder itself is swapped)."""
    return folder.with_name(folder.name + ".lock")


@contextmanager
def folder_lock(folder: str | Path, what: str = "run") -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` for the block; raises ``RunFolderError`` at once when
    another process holds it. The lock file is removed on exit."""
    folder = Path(folder)
    path = lock_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            raise RunFolderError(f"{folder}: another {what} is writing it (lock {path} held{holder}); "
                                 "wait for it or choose another --out") from None
        # A holder that just finished may have unlinked the file we opened: lock the live one.
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield path
    finally:
        try:
            os.unlink(path)
        finally:
            os.close(fd)


def _read_pid(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
    except OSError:
        return ""
    return f" by pid {text}" if text.isdigit() else ""


def check_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse an ``out`` that holds something other than an earlier run, or an earlier run without
    ``overwrite``; an empty folder is fine (nothing of the user's is lost)."""
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir() or out.is_symlink():
        raise RunFolderError(f"--out {out}: exists and is not a folder; choose another --out")
    if is_run_folder(out):
        if not overwrite:
            raise RunFolderError(f"--out {out}: holds an earlier run; pass --overwrite to replace it or choose another --out")
        return
    if any(out.iterdir()):
        raise RunFolderError(f"--out {out}: exists and is not a run folder (no {SUMMARY_FILE}); "
                             "nothing there is touched; choose another --out")


def fresh_tmp(out: Path) -> Path:
    """An empty ``<out>.tmp`` (a leftover of an earlier, killed writer is removed; the caller holds the lock)."""
    tmp = out.with_name(out.name + ".tmp")
    if tmp.is_dir() and not tmp.is_symlink():
        shutil.rmtree(tmp)
    elif tmp.exists() or tmp.is_symlink():
        tmp.unlink()
    tmp.mkdir(parents=True)
    return tmp


def swap_into_place(tmp: Path, out: Path) -> None:
    """Make the finished ``tmp`` the folder ``out``: an atomic exchange when ``out`` exists (the old
    content ends in ``tmp`` and is removed), a plain rename otherwise."""
    if not out.exists():
        os.replace(tmp, out)
        return
    if _exchange(tmp, out):
        shutil.rmtree(tmp)
        return
    # No renameat2 (not Linux, or a filesystem without it): a window remains between the renames,
    # in which the new result sits complete in ``<out>.tmp`` and the old one in ``<out>.old``.
    old = out.with_name(out.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def _exchange(a: Path, b: Path) -> bool:
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


class MetricsStream:
    """Writes the metrics time series as it grows: a chunk (one Parquet file) every ``period_s``
    of sim time into ``<tmp>/metrics_chunks``; ``close`` joins them into ``metrics.parquet``
    (one row group per chunk) and removes the chunks."""

    def __init__(self, folder: Path, period_s: float = 5.0):
        self._dir = folder / CHUNKS_DIR
        self._dir.mkdir()
        self._folder = folder
        self._period_s = float(period_s)
        self._next_t = self._period_s
        self._written = 0  # rows already in chunks
        self._chunks: list[Path] = []

    def maybe_flush(self, recorder, time_s: float) -> None:
        """Write the rows recorded since the last chunk when ``period_s`` of sim time has passed."""
        if time_s >= self._next_t:
            self._next_t = time_s + self._period_s
            self.flush(recorder)

    def flush(self, recorder) -> None:
        """Write the rows recorded since the last chunk (none: nothing)."""
        frame = recorder.frame(start=self._written)
        if frame.empty:
            return
        path = self._dir / f"chunk-{len(self._chunks):06d}.parquet"
        part = self._dir / f"_{path.name}.part"  # "_" prefix: dataset readers skip it
        frame.to_parquet(part, index=False)
        os.replace(part, path)
        self._chunks.append(path)
        self._written += len(frame)

    def close(self, recorder) -> Path:
        """Flush the rest and join the chunks into ``metrics.parquet``; returns its path."""
        import pyarrow.parquet as pq

        self.flush(recorder)
        dest = self._folder / METRICS_FILE
        part = self._folder / f"{METRICS_FILE}.part"
        if not self._chunks:
            recorder.frame().to_parquet(part, index=False)
        else:
            tables = [pq.read_table(c) for c in self._chunks]
            with pq.ParquetWriter(part, tables[0].schema) as writer:
                for table in tables:
                    writer.write_table(table)
        os.replace(part, dest)
        shutil.rmtree(self._dir)
        return dest


def read_partial_metrics(tmp: str | Path) -> pd.DataFrame:
    """The metrics a killed run left in ``<out>.tmp`` (its chunks), in time order."""
    return pd.read_parquet(Path(tmp) / CHUNKS_DIR).sort_values("time_s", ignore_index=True)
