"""What a run's numbers depend on besides its seed and config: the device, and on a CPU its model
and the instruction set torch's kernels were dispatched for, and the versions of the libraries
that compute them.

On one machine the same seed gives the same curve (tested). Another CPU can give another: MKL,
which torch calls for its fp32 matrix products and for some elementwise math (tanh), picks its
kernels by the CPU's instruction set. A run records where it computed, and a resume elsewhere says so.
"""
from __future__ import annotations

import os
import platform

import mujoco
import numpy as np
import torch


MKL_KERNEL_SETTINGS = ("MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS")
"""environment variables with which MKL picks other kernels than the CPU's own (recorded where set)"""


def cpu_model() -> str:
    """The CPU's model name as /proc/cpuinfo gives it (platform.processor() where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            line = next((line for line in f if line.startswith("model name")), "")
    except OSError:
        line = ""
    return line.partition(":")[2].strip() or platform.processor() or platform.machine()


def describe(device: torch.device) -> dict[str, str]:
    """The machine a learner on `device` computes on, as plain strings (a checkpoint and summary.json keep it)."""
    where = {"device": device.type}
    if device.type == "cuda":
        where["gpu"] = torch.cuda.get_device_name(device)
        where["cuda"] = str(torch.version.cuda)
    else:
        where["cpu"] = cpu_model()
        where["cpu_capability"] = str(torch.backends.cpu.get_cpu_capability())
        where.update({name.lower(): os.environ[name] for name in MKL_KERNEL_SETTINGS if os.environ.get(name)})
    # str(): torch's version is a str subclass, which torch.load(weights_only=True) refuses.
    return {**where, "torch": str(torch.__version__), "numpy": str(np.__version__), "mujoco": str(mujoco.__version__)}


def differences(trained: dict | None, now: dict) -> list[str]:
    """The fields in which the machine `now` differs from the one a run `trained` on (None: a
    checkpoint that does not record it, which can say nothing)."""
    if not trained:
        return []
    return [k for k in sorted(set(trained) | set(now)) if trained.get(k) != now.get(k)]
