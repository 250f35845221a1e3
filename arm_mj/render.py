"""Off-screen frames of an arm, and the choice of OpenGL back-end.

Library code never sets MUJOCO_GL: `choose_gl_backend` is for entry points,
which call it before MuJoCo is imported (MuJoCo reads the variable once, at
import).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

GOAL_RGBA = np.array([0.9, 0.15, 0.15, 0.7], dtype=np.float32)
ON_GOAL_RGBA = np.array([0.15, 0.85, 0.25, 0.8], dtype=np.float32)
_BACKENDS = ("egl", "osmesa")
_FIX = (
    "Off-screen rendering needs EGL or OSMesa. On Debian/Ubuntu: `apt-get install libegl1 libgl1` "
    "(EGL through Mesa works without a GPU) and MUJOCO_GL=egl, or `apt-get install libosmesa6` "
    "with MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa."
)
_PROBE = (
    "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); "
    "r.render(); r.close()"
)


class RenderError(RuntimeError):
    """No OpenGL context could be made for off-screen rendering."""


def _probe(backend: str) -> str | None:
    """None when `backend` renders a frame in a fresh interpreter, else why not."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        result = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "timed out"
    if result.returncode == 0:
        return None
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {result.returncode}"


def choose_gl_backend(announce=print, probe=_probe) -> str:
    """For entry points: keep MUJOCO_GL if set, else pick EGL, then OSMesa.

    Sets MUJOCO_GL (and PYOPENGL_PLATFORM) in this process and says what it
    chose. Raises RenderError naming each back-end's failure and the fix.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        # A broken back-end fails inside `import mujoco` itself, deep in PyOpenGL: find out first.
        why = probe(chosen)
        if why is not None:
            raise RenderError(f"cannot start off-screen rendering with MUJOCO_GL={chosen} ({why}). {_FIX}")
        announce(f"rendering with MUJOCO_GL={chosen} (set in the environment)")
        return chosen
    failures = []
    for backend in _BACKENDS:
        why = probe(backend)
        if why is None:
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            announce(f"rendering with MUJOCO_GL={backend} (MUJOCO_GL was unset; set it to choose)")
            return backend
        failures.append(f"{backend}: {why}")
    raise RenderError("no working OpenGL back-end for off-screen rendering (" + "; ".join(failures) + "). " + _FIX)


class FrameRenderer:
    """RGB frames of a physics from one of its named cameras.

    The goal square is drawn green while the finger is on it. Close it (or use
    it as a context manager): a renderer left to the garbage collector can
    raise at interpreter exit under OSMesa.
    """

    def __init__(self, model, width: int = 320, height: int = 240, camera: str = "top"):
        import mujoco

        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"no camera named '{camera}' in the model; it has: {', '.join(names) or 'none'}")
        self.camera = camera
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:
            backend = os.environ.get("MUJOCO_GL", "unset (MuJoCo then tries GLFW, which needs a display)")
            raise RenderError(f"cannot start off-screen rendering with MUJOCO_GL={backend}: {err}. {_FIX}") from err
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
