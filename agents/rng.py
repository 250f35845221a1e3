"""numpy generator state <-> plain python, so checkpoints load with weights_only=True.

Both kinds are handled: `np.random.Generator` (ours) and the legacy
`np.random.RandomState` (dm_control's tasks draw from one).
"""
from __future__ import annotations

import copy

import numpy as np


def get_rng_state(rng: np.random.Generator | np.random.RandomState) -> dict:
    if isinstance(rng, np.random.RandomState):
        return _to_python(rng.get_state(legacy=False))
    # bit_generator.state is already dicts/str/int for PCG64 (the default); deepcopy
    # so later draws cannot mutate a saved checkpoint dict.
    state = copy.deepcopy(rng.bit_generator.state)
    return _to_python(state)


def set_rng_state(rng: np.random.Generator | np.random.RandomState, state: dict) -> None:
    if isinstance(rng, np.random.RandomState):
        rng.set_state(copy.deepcopy(state))
        return
    if state["bit_generator"] != type(rng.bit_generator).__name__:
        raise ValueError(f"rng state is for {state['bit_generator']}, "
                         f"generator is {type(rng.bit_generator).__name__}")
    rng.bit_generator.state = copy.deepcopy(state)


def _to_python(x):
    # Other bit generators (e.g. MT19937) keep numpy arrays/ints in their state.
    if isinstance(x, dict):
        return {k: _to_python(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x
