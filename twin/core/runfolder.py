"""The run-folder contract: a run is never lost, mixed or written outside where the user asked.

- A run writes into a fresh temporary sibling ``.<name>.tmp-<pid>`` and moves it into place when it ends,
  whether it finished, was interrupted or failed (its summary says which).
- An existing run folder is never modified: it is refused unless ``overwrite``, which replaces it whole
  (renamed aside, the new folder moved in, the old one removed).
- A lock (``flock`` on ``.<name>.lock`` beside it) refuses a second concurrent run of the same folder; a run
  killed outright (SIGKILL) loses its lock with its process and leaves only its temporary sibling, which the
  next run of that folder removes.
- Names derived from product names are one sanitised path component (:func:`safe_name`); ``--out`` is the
  only way to write elsewhere.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

from twin.errors import UserError

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")
MAX_NAME = 120
DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


class RunFolderError(UserError):
    """A run folder that exists, is locked by another run, or cannot be written."""


class DiskFull(UserError):
    """The disk filled up while a run was recording; what was written stays readable."""


def is_disk_full(exc: BaseException) -> bool:
    """An OSError (or one in its chain) for a full disk or quota."""
    while exc is not None:
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while files are closed or moved; a signal that came meanwhile is delivered
    (as KeyboardInterrupt) when the block ends, so the files are never left half-moved."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # Python-level handlers, not pthread_sigmask: a mask holds only the calling thread, and with the bus and
    # recorder threads running the kernel hands the signal to one of them, which still interrupts this one.
    pending: list[int] = []
    old = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if pending:
            h = old[pending[0]]
            if callable(h):
                h(pending[0], None)  # an enclosing block's recorder, or the handler that raises KeyboardInterrupt
            elif h == signal.SIG_DFL:
                raise KeyboardInterrupt


def _raise_interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt, like Ctrl-C, for the duration of the block (main thread only)."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def safe_name(text: str, default: str = "run") -> str:
    """One path component from any text: no separators, no ``..``, no leading dot, at most 120 characters.

    ``../../escaped`` -> ``escaped``; ``/etc/passwd`` -> ``etc_passwd``; ``a b/c`` -> ``a_b_c``.
    """
    out = _UNSAFE.sub("_", str(text)).strip("._-")
    out = re.sub(r"\.{2,}", ".", out)[:MAX_NAME].strip("._-")
    return out or default


def is_run_folder(path: Path) -> bool:
    """A folder a run wrote: its ``summary.json`` is a run's (a JSON object with ``run_id`` and ``end_reason``),
    even the placeholder an interrupted or killed run leaves."""
    try:
        data = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "run_id" in data and "end_reason" in data


class RunFolder:
    """``with RunFolder(final, overwrite) as rf:`` write into ``rf.tmp``; ``rf.commit()`` moves it into place.

    Leaving the block without ``commit()`` (an exception before the run started) removes the temporary
    folder and leaves any existing folder as it was.
    """

    def __init__(self, final: str | Path, *, overwrite: bool = False):
        self.final = Path(final)
        self.overwrite = overwrite
        self.parent = self.final.parent
        self.tmp = self.parent / f".{self.final.name}.tmp-{os.getpid()}"
        self.lock_path = self.parent / f".{self.final.name}.lock"
        self._fd: int | None = None
        self.committed = False

    # -- lifetime ---------------------------------------------------------------------------
    def __enter__(self) -> RunFolder:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> Path:
        if self.final.name in ("", ".", ".."):
            raise RunFolderError(f"{self.final}: not a folder name for a run")
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(f"{self.parent}: cannot create the folder ({exc.strerror or exc})") from None
        self._lock()
        try:
            if self.final.exists() and not self.final.is_dir():
                raise RunFolderError(f"{self.final}: exists and is not a folder")
            if self.final.exists():
                run = is_run_folder(self.final)
                if not run and (not self.overwrite or any(self.final.iterdir())):
                    raise RunFolderError(f"{self.final}: exists and is not a run folder (no run's summary.json); "
                                         "--overwrite replaces run folders only; choose another --out")
                if run and not self.overwrite:
                    raise RunFolderError(f"{self.final}: a run folder already exists; pass --overwrite to replace "
                                         "it whole, or --out for another folder")
            for stale in self.parent.glob(f".{self.final.name}.tmp-*"):  # runs killed outright; we hold the lock
                shutil.rmtree(stale, ignore_errors=True)
            for stale in self.parent.glob(f".{self.final.name}.old-*"):
                shutil.rmtree(stale, ignore_errors=True)
            try:
                self.tmp.mkdir()
            except OSError as exc:
                raise RunFolderError(f"{self.parent}: cannot write here ({exc.strerror or exc})") from None
        except BaseException:
            self._unlock()
            raise
        return self.tmp

    def commit(self) -> Path:
        """Move the temporary folder into place (replacing an existing one only with ``overwrite``)."""
        if self.committed:
            return self.final
        old = None
        if self.final.exists():
            if not self.overwrite:  # appeared meanwhile without the lock: never touch it
                raise RunFolderError(f"{self.final}: appeared while the run was writing; the run is in {self.tmp}")
            old = self.parent / f".{self.final.name}.old-{os.getpid()}"
            os.replace(self.final, old)
        os.replace(self.tmp, self.final)
        self.committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.final

    def release(self) -> None:
        if not self.committed and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        self._unlock()

    # -- the lock ---------------------------------------------------------------------------
    def _lock(self) -> None:
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunFolderError(f"{self.final}: another run is writing this folder now (lock "
                                     f"{self.lock_path}); wait for it, or use --out for another folder") from None
            # The holder before us may have unlinked the file after we opened it: lock the file that is there.
            try:
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return
            os.close(fd)

    def _unlock(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.lock_path)
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None
