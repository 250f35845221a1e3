"""A run directory held by one process at a time, and never overwritten by a new run.

The lock is an `flock` on a file in the directory, held for the run's life: the
kernel drops it when the process dies, however it dies, so a lock is never stale.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class RunDirectoryError(RuntimeError):
    """A run directory that this run may not write into, with what to do instead."""


LOCK_NAME = ".lock"


def check_fresh(out: Path) -> None:
    """A new run must not go into a directory holding one: it would replace its files."""
    if (out / "checkpoint.pt").exists():
        raise RunDirectoryError(
            f"{out} already holds a run (checkpoint.pt); nothing was changed: continue it with "
            f"--resume {out}, or train into a fresh --out")


class RunLock:
    """Exclusive use of a run directory; a second process gets a RunDirectoryError at once."""

    def __init__(self, out: Path):
        out.mkdir(parents=True, exist_ok=True)
        self.path = out / LOCK_NAME
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(self._fd)
            raise RunDirectoryError(
                f"{out} is in use by another training process (pid {holder}); wait for it to finish, "
                f"or train into a fresh --out") from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, str(os.getpid()).encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc_info) -> None:
        self.release()
