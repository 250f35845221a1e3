"""The choice of OpenGL back-end for off-screen rendering, for entry points.

Entry points that render call `choose_gl_backend` before MuJoCo is imported
(MuJoCo reads MUJOCO_GL once, at import); entry points that never render call
`ignore_gl_setting` instead. Library code never sets MUJOCO_GL.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys

from arm_mj.env.frames import GL_FIX, RenderError

BACKENDS = ("egl", "osmesa")
RENDERING_BACKENDS = ("egl", "osmesa", "glfw")
"""the MUJOCO_GL values an entry point that renders accepts: exactly what MuJoCo and dm_control both read as
a back-end (dm_control compares the value case-sensitively, MuJoCo lower-cases it)"""
DM_CONTROL_GL_VALUES = ("", "0", "1", "disable", "disabled", "egl", "enable", "enabled", "false", "glfw",
                        "off", "on", "osmesa", "true")
"""every MUJOCO_GL value `import dm_control.mujoco` accepts (dm_control._render.constants), exactly as written"""
_MUJOCO_GL_VALUES = ("disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true", "1", "glfw", "")
"""the MUJOCO_GL values `import mujoco` accepts on every platform, after lower-casing and stripping"""
_MUJOCO_GL_PLATFORM_VALUES = {"Linux": ("glx", "egl", "osmesa"), "Windows": ("wgl",), "Darwin": ("cgl",)}

_PROBE = (
    "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); "
    "r.render(); r.close()"
)


def probe(backend: str) -> str | None:
    """None when `backend` renders a frame in a fresh interpreter, else why not."""
    # As the entry point will run: its own PYOPENGL_PLATFORM if set (MuJoCo's EGL refuses another one).
    env = dict(os.environ, MUJOCO_GL=backend)
    env["PYOPENGL_PLATFORM"] = env.get("PYOPENGL_PLATFORM") or backend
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
    chose. Raises RenderError naming each back-end's failure and the fix, or,
    for a MUJOCO_GL set to anything but egl, osmesa or glfw, the value to set.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen and chosen not in RENDERING_BACKENDS:
        # MuJoCo lower-cases the value, dm_control does not: MUJOCO_GL=EGL passes the probe below and then
        # fails in dm_control's import. Values that disable rendering (off, 0) cannot render either.
        fix = chosen.strip().lower() if chosen.strip().lower() in RENDERING_BACKENDS else "egl"
        raise RenderError(
            f"MUJOCO_GL={chosen} is not one of {', '.join(RENDERING_BACKENDS)} (lower case): set "
            f"MUJOCO_GL={fix}, or unset it to let arm_mj choose a working back-end"
        )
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


def mujoco_gl_accepted(value: str) -> bool:
    """Whether both `import mujoco` and `import dm_control.mujoco` accept MUJOCO_GL=`value`."""
    lowered = value.lower().strip()
    mujoco_ok = lowered in _MUJOCO_GL_VALUES + _MUJOCO_GL_PLATFORM_VALUES.get(platform.system(), ())
    return mujoco_ok and value in DM_CONTROL_GL_VALUES


def ignore_gl_setting(environ=os.environ) -> str | None:
    """For entry points that never render (training without videos, evaluation).

    A MUJOCO_GL that `import mujoco` or `import dm_control.mujoco` would reject
    (`bogus`, `EGL`) makes those imports raise, although such an entry point
    never opens a GL context. Remove it from this process's environment and
    return the value removed (None when it was unset or accepted). Call it
    before MuJoCo or dm_control is imported: both read MUJOCO_GL once, at import.
    """
    value = environ.get("MUJOCO_GL")
    if value is None or mujoco_gl_accepted(value):
        return None
    del environ["MUJOCO_GL"]
    return value
