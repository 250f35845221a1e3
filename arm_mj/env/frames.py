"""Off-screen RGB frames of an arm, as `render_mode="rgb_array"` gives them.

In the env layer because Gymnasium's `render()` is part of the env's contract;
choosing an OpenGL back-end and writing videos are the render layer's
(arm_mj.render). Library code never sets MUJOCO_GL.
"""

from __future__ import annotations

import numbers
import os

import numpy as np

GOAL_RGBA = np.array([0.9, 0.15, 0.15, 0.7], dtype=np.float32)
ON_GOAL_RGBA = np.array([0.15, 0.85, 0.25, 0.8], dtype=np.float32)
GL_FIX = (
    "Off-screen rendering needs EGL or OSMesa. On Debian/Ubuntu: `apt-get install libegl1 libgl1` "
    "(EGL through Mesa works without a GPU) and MUJOCO_GL=egl, or `apt-get install libosmesa6` "
    "with MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa."
)
class RenderError(RuntimeError):
    """No OpenGL context could be made for off-screen rendering."""


def check_frame_settings(model, width, height, camera: str) -> None:
    """Raise ValueError unless `model` (a mujoco.MjModel) can render `width` x `height`
    frames from `camera`: positive integer sizes within its off-screen buffer, a camera it has.

    Checked before a renderer is made, so that a size or camera mistake is never
    reported as a missing OpenGL library.
    """
    import mujoco

    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"frame {name} must be a positive integer number of pixels, got {value!r}")
    offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
    if width > offwidth or height > offheight:
        raise ValueError(
            f"frame size {width}x{height} is larger than the model's off-screen buffer {offwidth}x{offheight}: "
            f"lower the size, or raise <visual><global offwidth=\"{max(width, offwidth)}\" "
            f"offheight=\"{max(height, offheight)}\"/></visual> in the model"
        )
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"no camera named '{camera}' in the model; it has: {', '.join(names) or 'none'}")


class FrameRenderer:
    """RGB frames of a physics from one of its named cameras.

    The goal square is drawn green while the finger is on it. Close it (or use
    it as a context manager): a renderer left to the garbage collector can
    raise at interpreter exit under OSMesa.
    """

    def __init__(self, model, width: int = 320, height: int = 240, camera: str = "top"):
        import mujoco

        check_frame_settings(model, width, height, camera)
        self.camera = camera
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except (ValueError, TypeError):
            raise  # arguments MuJoCo refused, not a missing GL library
        except Exception as err:
            backend = os.environ.get("MUJOCO_GL", "unset (MuJoCo then tries GLFW, which needs a display)")
            raise RenderError(f"cannot start off-screen rendering with MUJOCO_GL={backend}: {err}. {GL_FIX}") from err
        self._target_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "target")
        self._geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)

    def render(self, data, on_goal: bool = False) -> np.ndarray:
        """(height, width, 3) uint8 frame of `data` (a mujoco.MjData)."""
        self._renderer.update_scene(data, camera=self.camera)
        if self._target_geom >= 0:
            scene = self._renderer.scene
            for i in range(scene.ngeom):
                geom = scene.geoms[i]
                if geom.objtype == self._geom_type and geom.objid == self._target_geom:
                    geom.rgba[:] = ON_GOAL_RGBA if on_goal else GOAL_RGBA
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
