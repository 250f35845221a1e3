"""The simulation layer: arm models, physics, the kinematic oracle, the reach task,
the dm_env and Gymnasium environments, and their registration.

Imports nothing of arm_mj's render or run layers. Importing this package alone
imports neither MuJoCo nor dm_control, so `import arm_mj` stays cheap.
"""

import warnings

# dm_control's import (our physics imports it) tries its GLFW back-end when MUJOCO_GL is
# unset, and on a machine without a display the glfw package then warns
# "GLFWError: (65550) b'X11: The DISPLAY environment variable is missing'". It says
# nothing about the user's run: simulation needs no display, and off-screen frames use
# EGL or OSMesa (arm_mj.render.gl). Ignore that one warning only, by its message and
# module; its category, glfw.GLFWError, is a UserWarning (glfw is not imported here, so
# that `import arm_mj` stays cheap).
warnings.filterwarnings("ignore", message=r".*DISPLAY environment variable is missing",
                        category=UserWarning, module="glfw")
