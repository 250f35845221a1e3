"""Test-wide setup: off-screen rendering through EGL (Mesa works without a GPU).

MuJoCo reads MUJOCO_GL once, at import, so this runs before any test imports it.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import itertools  # noqa: E402

import pytest  # noqa: E402
import torch  # noqa: E402

# The tests' networks are tiny: a second thread gains them nothing, and torch's default of one per
# core runs several times slower when anything else is busy on the machine (a CI neighbour, a
# training run). A test about thread counts sets its own and restores this one.
torch.set_num_threads(1)

ARM_MODES = list(itertools.product(("two_link", "three_link"), ("kinematic", "position", "torque")))


@pytest.fixture(params=ARM_MODES, ids=[f"{m}-{a}" for m, a in ARM_MODES])
def arm_mode(request):
    """Every bundled arm in every actuator mode."""
    return request.param
