"""A run directory: held by one process at a time, never overwritten by a new run or by
another CLI's output, and its files rewritten atomically.

The lock is an `flock` on a file in the directory, held for the run's life: the
kernel drops it when the process dies, however it dies, so a lock is never stale.
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
from pathlib import Path


class RunDirectoryError(RuntimeError):
    """A run directory that this run may not write into, with what to do instead."""


LOCK_NAME = ".lock"

RUN_FILES = ("checkpoint.pt", "config.json", "summary.json", "episodes.csv", "eval.csv", "figure5.png",
             "eval_success.png", LOCK_NAME)
"""the files a training run writes into its directory"""

RUN_FOLDERS = ("tb", "videos")
"""the folders a training run writes into its directory (TensorBoard scalars, evaluation clips)"""

RUN_PRODUCTS = ("evaluation.json",)
"""files the other CLIs write into a run directory by default"""


def run_files(out: Path) -> list[str]:
    """The names of a run's files and folders that `out` holds (a lone lock file is no run)."""
    return [name for name in (*RUN_FILES, *RUN_FOLDERS, *RUN_PRODUCTS) if name != LOCK_NAME and (out / name).exists()]


def check_fresh(out: Path) -> None:
    """A new run must not go into a directory holding a run's files: it would replace them."""
    check_not_in_use(out)
    found = run_files(Path(out))
    if not found:
        return
    if "checkpoint.pt" in found:
        raise RunDirectoryError(
            f"{out} already holds a run (checkpoint.pt); nothing was changed: continue it with "
            f"--resume {out}, or train into a fresh --out")
    raise RunDirectoryError(
        f"{out} already holds a run's files ({', '.join(found)}) but no checkpoint.pt to resume from; nothing "
        f"was changed: train into a fresh --out, or remove {out} to start it over")


def run_directory(resume: str | Path) -> Path:
    """The run directory that `--resume` names: the directory itself, or its checkpoint.pt."""
    path = Path(resume)
    if path.is_file() and path.name != "checkpoint.pt":
        raise RunDirectoryError(
            f"--resume {path}: a run resumes from its directory's checkpoint.pt, and {path.name} is another file; "
            f"pass the run directory {path.parent}, or copy {path.name} into a directory of its own as checkpoint.pt")
    return path.parent if path.name == "checkpoint.pt" and not path.is_dir() else path


def run_holding(path: str | Path) -> Path | None:
    """The run directory whose own file or folder `path` is (its checkpoint, logs, plots, tb/ or
    videos/), None where it is none: other outputs must never be written there."""
    path = Path(path).absolute()
    parent = path.parent
    if path.name in RUN_FILES and any((parent / name).exists() for name in ("checkpoint.pt", "config.json")):
        return parent
    for folder in path.parents:
        if folder.name in RUN_FOLDERS and (folder.parent / "config.json").exists():
            return folder.parent
    return None


def check_not_run_file(path: str | Path, flag: str = "--out") -> None:
    """Refuse an output path that is one of a training run's own files."""
    run = run_holding(path)
    if run is not None:
        raise RunDirectoryError(f"{flag} {path} would write over the run in {run} (its checkpoint, logs, plots, tb/ "
                                f"and videos/ belong to training): name another file")


def _take(fd: int, out: Path) -> None:
    """flock `fd` (the lock file of `out`), or raise RunDirectoryError naming the process that holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise RunDirectoryError(
            f"{out} is in use by another training process (pid {holder}); wait for it to finish, "
            f"or train into a fresh --out") from None


def check_not_in_use(out: Path) -> None:
    """Raise RunDirectoryError while another process holds `out`'s lock; changes nothing."""
    try:
        fd = os.open(Path(out) / LOCK_NAME, os.O_RDONLY)
    except OSError:
        return
    _take(fd, out)
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


class RunLock:
    """Exclusive use of a run directory; a second process gets a RunDirectoryError at once."""

    def __init__(self, out: Path):
        out.mkdir(parents=True, exist_ok=True)
        self.path = out / LOCK_NAME
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        _take(self._fd, out)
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


class WriteError(OSError):
    """A file the file system refused to write, with what to do; the old file is kept."""


def write_atomically(path: str | Path, write) -> Path:
    """Call `write(file)` on a temporary file beside `path`, fsync it and rename it over
    `path`, so that a kill at any moment leaves either the old file or the new one.

    A file system that refuses the write (full disk, read-only) raises WriteError saying so,
    the old file kept."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise WriteError(f"cannot write {path} ({err.strerror or err}): choose a writable place") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, WriteError):
            raise WriteError(f"cannot write {path} ({err.strerror or err}); {KEPT}") from None
        raise
    return path


KEPT = "nothing was replaced: free space on its file system (or make it writable) and run again"


def write_json(path: str | Path, data) -> Path:
    """JSON, written atomically."""
    text = (json.dumps(data, indent=2) + "\n").encode()
    return write_atomically(path, lambda f: f.write(text))
