"""arm_mj: a MuJoCo reaching benchmark for planar robot arms and spatial ones under gravity.

Importing the package registers the Gymnasium ids 'arm_mj/<Arm><Mode>-v0'
(TwoLink ... EightLink, SpatialThreeLink, SpatialFourLink, PandaLike x Kinematic /
Position / Torque). Importing it does not
import MuJoCo, so entry points can choose MUJOCO_GL first.

Layers, each importing only those before it: `arm_mj.env` (simulation,
environments) <- `arm_mj.render` (GL back-end, videos) <- `arm_mj.run`
(training, evaluation, checkpoints) <- the CLI modules (`arm_mj.train`,
`.evaluate`, `.video`, `.play`, `.generate`).
"""

from arm_mj.env.registration import env_id, register_envs

__version__ = "0.34.0"
__all__ = ["env_id", "register_envs"]

register_envs()
