"""Files written whole or not at all (a reader, or a killed writer, never sees half a file); one owner of
an output folder at a time (:class:`FolderLock`); records written whole through a second Ctrl-C
(:func:`signals_deferred`); the checks before a command replaces a file or writes into a folder."""

from __future__ import annotations

import os
import signal
import socket
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def write_atomic(path: str | Path, data: str | bytes, mode: int = 0o644) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` through a temporary file in the same folder and an
    atomic rename; the folder is created. Returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


class FolderLock:
    """One owner of an output folder at a time: ``FOLDER/.lock``, held with ``flock`` while a command
    writes into the folder and holding the owner's pid, host and start time for the message a second
    process gets. The kernel releases the lock when its owner dies however it dies (SIGKILL too), so a
    stale lock file is simply taken over. (On a network filesystem this relies on its ``flock`` support.)

    Args:
        folder: the folder to own (it must exist).
        what: the folder's name in the refusal ("results folder", "output folder").
        advice: the end of the refusal: what the second process can do.
    """

    def __init__(self, folder: str | Path, what: str = "output folder",
                 advice: str = "wait for that run to end (or stop it), or choose another --out"):
        self.path = Path(folder) / ".lock"
        self.what, self.advice = what, advice
        self._fd: int | None = None

    def __enter__(self) -> "FolderLock":
        import fcntl
        import json

        from drake_bpo.errors import DrakeBpoError

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:  # a folder or a file not ours in its place, a read-only folder
            raise DrakeBpoError(f"{self.path}: cannot take the {self.what}'s lock: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                owner = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
            except (ValueError, OSError):
                owner = {}
            os.close(fd)
            who = (f"pid {owner.get('pid')} on {owner.get('host')} since {owner.get('started')}" if owner
                   else "another process")
            raise DrakeBpoError(f"{self.path.parent}: the {self.what} is in use by {who}; {self.advice}") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                  "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.close(self._fd)  # releases the flock
            self._fd = None


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while the block runs (a record being written must not be cut short
    by a second Ctrl-C); a signal that came meanwhile is delivered when the block ends. Only in the main
    thread (elsewhere, and where ``pthread_sigmask`` is missing, the block just runs)."""
    held = {signal.SIGINT, signal.SIGTERM}
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def replace_problem(path: str | Path, flag: str, overwrite: bool) -> str:
    """'' when a command may write the file ``path``: it does not exist yet, or ``overwrite``
    (``--overwrite``) lets it replace it; else why not, naming the command-line ``flag``: a folder
    there, or a file the command did not write."""
    p = Path(path)
    if p.is_dir():
        return f"{flag} {p}: is a folder, not a file"
    if p.exists() and not overwrite:
        return f"{flag} {p}: exists; choose another file or add --overwrite"
    return ""


def folder_problem(path: str | Path, flag: str = "--out") -> str:
    """'' when ``path`` can be an output folder (a folder, or nothing yet); else why not (a file there)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        return f"{flag} {p}: is a file, not a folder"
    return ""
