"""Session-wide test set-up."""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

_GL_PROBE = ("import os; os.environ['MUJOCO_GL'] = 'egl'; import mujoco; m = mujoco.MjModel.from_xml_string("
             "'<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>'); mujoco.Renderer(m, 8, 8).render()")


def _offscreen_gl():
    # tests/test_render.py draws offscreen. Without a display that needs Mesa's EGL, and mujoco picks its GL
    # backend at import, so MUJOCO_GL is set before any test imports it, and only where a child process showed
    # that EGL renders (a broken EGL must not break `import mujoco` for the whole suite). xdist workers inherit it.
    if "MUJOCO_GL" in os.environ:
        return
    try:
        ok = subprocess.run([sys.executable, "-c", _GL_PROBE], capture_output=True, timeout=120).returncode == 0
    except (subprocess.TimeoutExpired, OSError):  # a hanging or missing EGL: render tests skip, the rest run
        ok = False
    if ok:
        os.environ["MUJOCO_GL"] = "egl"


def pytest_configure(config):
    _offscreen_gl()
    # One JAX compilation cache for the whole run, shared by the xdist workers and the trainer subprocesses the
    # tests start: the MJX trainer tests (one xdist group, run one after the other) then compile the tiny-terrain
    # env's step once instead of once per process (~50 s each on a 2-core CPU). Compiled code only, never results.
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        cache = getattr(config, "cache", None)
        path = cache.mkdir("jax_compilation_cache") if cache is not None else \
            Path(tempfile.gettempdir()) / f"scout_env_jax_cache_{os.getuid()}"
        os.environ["JAX_COMPILATION_CACHE_DIR"] = str(path)
