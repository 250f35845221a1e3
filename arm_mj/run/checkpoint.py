"""Checkpoints: written atomically, read with torch.load(weights_only=True), and
a clear error for a file that is truncated, corrupt or not ours."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import torch

FORMAT = "arm_mj-checkpoint-v1"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used, with what to do instead."""


def write_atomically(path: str | Path, write) -> Path:
    """Call `write(file)` on a temporary file beside `path`, fsync it and rename it over
    `path`, so that a kill at any moment leaves either the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, data) -> Path:
    """JSON, written atomically."""
    text = (json.dumps(data, indent=2) + "\n").encode()
    return write_atomically(path, lambda f: f.write(text))


def save(state: dict, path: str | Path) -> Path:
    """Write a checkpoint atomically."""
    return write_atomically(path, lambda f: torch.save({"format": FORMAT, **state}, f))


def load(path: str | Path, map_location="cpu") -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}: pass a run directory or its checkpoint.pt")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:
        raise CheckpointError(
            f"checkpoint {path} is truncated or corrupt and cannot be read ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else ''}). Checkpoints are written atomically, so this "
            f"file was damaged after it was written: restore it or train again."
        ) from err
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(
            f"{path} is not an arm_mj checkpoint (format {found!r}, expected {FORMAT!r}): "
            f"pass a checkpoint.pt written by python -m arm_mj.train"
        )
    return state


def run_config(state: dict) -> dict:
    """The run's config stored in a checkpoint (as 'train_config' before 0.2)."""
    return state["run_config"] if "run_config" in state else state["train_config"]
