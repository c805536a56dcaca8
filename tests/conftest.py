"""Session-wide test set-up."""
import os
import tempfile
from pathlib import Path

# offscreen rendering without a display (tests/test_render.py): Mesa's EGL; mujoco reads this at import
os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_configure(config):
    # One JAX compilation cache for the whole run, shared by the xdist workers and the trainer subprocesses the
    # tests start: the MJX trainer tests (one xdist group, run one after the other) then compile the tiny-terrain
    # env's step once instead of once per process (~50 s each on a 2-core CPU). Compiled code only, never results.
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        cache = getattr(config, "cache", None)
        path = cache.mkdir("jax_compilation_cache") if cache is not None else \
            Path(tempfile.gettempdir()) / f"scout_env_jax_cache_{os.getuid()}"
        os.environ["JAX_COMPILATION_CACHE_DIR"] = str(path)
