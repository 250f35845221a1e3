"""arm_mj: a MuJoCo reaching benchmark for planar robot arms.

Importing the package registers the Gymnasium ids 'arm_mj/<Arm><Mode>-v0'
(TwoLink / ThreeLink x Kinematic / Position / Torque). Importing it does not
import MuJoCo, so entry points can choose MUJOCO_GL first.
"""

from arm_mj.registration import env_id, register_envs

__version__ = "0.1.0"
__all__ = ["env_id", "register_envs"]

register_envs()
