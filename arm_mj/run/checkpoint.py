"""Checkpoints: written atomically, read with torch.load(weights_only=True), and
a clear error for a file that is truncated, corrupt or not ours."""

from __future__ import annotations

from pathlib import Path

import torch

from arm_mj.run.rundir import KEPT, WriteError, write_atomically, write_json  # noqa: F401 (the writers of run files)

FORMAT = "arm_mj-checkpoint-v1"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used, with what to do instead."""


def save(state: dict, path: str | Path) -> Path:
    """Write a checkpoint atomically."""

    def write(f):
        try:
            torch.save({"format": FORMAT, **state}, f)
        except RuntimeError as err:
            # torch's zip writer reports a refused write (a full disk) as RuntimeError, not OSError.
            raise WriteError(f"cannot write the checkpoint {path} (torch: {_first_line(err)}), most likely a full "
                          f"disk; {KEPT}") from None

    return write_atomically(path, write)


def _first_line(err: BaseException) -> str:
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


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
            f"{_first_line(err)}). Checkpoints are written atomically, so this "
            f"file was damaged after it was written: restore it or train again."
        ) from err
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(
            f"{path} is not an arm_mj checkpoint (format {found!r}, expected {FORMAT!r}): "
            f"pass a checkpoint.pt written by python -m arm_mj.train"
        )
    return state


def run_config(state: dict, where: str = "the checkpoint") -> dict:
    """The run's config stored in a checkpoint (older checkpoints call it 'train_config')."""
    stored = state.get("run_config", state.get("train_config"))
    if not isinstance(stored, dict):
        raise CheckpointError(f"{where} holds no run config, so it cannot say what it was trained on: pass a "
                              f"checkpoint.pt written by python -m arm_mj.train")
    return stored
