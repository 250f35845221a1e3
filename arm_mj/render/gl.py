"""The choice of OpenGL back-end for off-screen rendering, for entry points.

Entry points call `choose_gl_backend` before MuJoCo is imported (MuJoCo reads
MUJOCO_GL once, at import); library code never sets it.
"""

from __future__ import annotations

import os
import subprocess
import sys

from arm_mj.env.frames import GL_FIX, RenderError

BACKENDS = ("egl", "osmesa")
_PROBE = (
    "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); "
    "r.render(); r.close()"
)


def probe(backend: str) -> str | None:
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


def choose_gl_backend(announce=print, probe=probe) -> str:
    """For entry points: keep MUJOCO_GL if set, else pick EGL, then OSMesa.

    Sets MUJOCO_GL (and PYOPENGL_PLATFORM) in this process and says what it
    chose. Raises RenderError naming each back-end's failure and the fix.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        # A broken back-end fails inside `import mujoco` itself, deep in PyOpenGL: find out first.
        why = probe(chosen)
        if why is not None:
            raise RenderError(f"cannot start off-screen rendering with MUJOCO_GL={chosen} ({why}). {GL_FIX}")
        announce(f"rendering with MUJOCO_GL={chosen} (set in the environment)")
        return chosen
    failures = []
    for backend in BACKENDS:
        why = probe(backend)
        if why is None:
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            announce(f"rendering with MUJOCO_GL={backend} (MUJOCO_GL was unset; set it to choose)")
            return backend
        failures.append(f"{backend}: {why}")
    raise RenderError("no working OpenGL back-end for off-screen rendering (" + "; ".join(failures) + "). " + GL_FIX)


