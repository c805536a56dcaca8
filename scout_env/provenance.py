"""Where a run ran: the CPU and the numerical packages, recorded in each mission summary.

A legged rollout is chaotic: the same seed follows another trajectory when a floating-point kernel changes (a
CPU with other vector units, another numpy or MuJoCo build). Episodes are comparable seed by seed only within one
`runtime_environment()`; eval.report says when a report pools several.
"""
from __future__ import annotations

import copy
import importlib.metadata
import platform
from functools import lru_cache
from pathlib import Path

# the packages whose kernels a mission's numbers go through (simulation, policy, mapping, planning)
PACKAGES = ("mujoco", "numpy", "scipy", "numba", "opencv-python-headless", "torch", "pin", "scikit-image")


def cpu_description(cpuinfo: str | None = None) -> dict:
    """{'model', 'family', 'model_id', 'vector'}: the CPU as /proc/cpuinfo names it (`cpuinfo`: its text; None =
    read it), with the widest x86 vector extension it lists (avx512f / avx2 / sse4_2); {} fields where unknown."""
    if cpuinfo is None:
        path = Path("/proc/cpuinfo")
        cpuinfo = path.read_text(errors="replace") if path.exists() else ""
    first = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if first:
                break  # the first processor's block is enough
            continue
        key, _, value = line.partition(":")
        first.setdefault(key.strip(), value.strip())
    flags = set(first.get("flags", "").split())
    vector = next((f for f in ("avx512f", "avx2", "sse4_2") if f in flags), None)
    return {"model": first.get("model name") or platform.processor() or platform.machine(),
            "family": first.get("cpu family"), "model_id": first.get("model"), "vector": vector}


def runtime_environment() -> dict:
    """The CPU, Python and the versions of PACKAGES (None for one not installed); a fresh dict each call."""
    return copy.deepcopy(_runtime_environment())


@lru_cache(maxsize=1)
def _runtime_environment() -> dict:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {"cpu": cpu_description(), "python": platform.python_version(), "packages": versions}


def environment_key(env: dict | None) -> str:
    """A short label that differs where two environments can give different trajectories for one seed."""
    if not env:
        return "unrecorded"
    cpu = env.get("cpu") or {}
    pk = env.get("packages") or {}
    parts = [str(cpu.get("model")), f"family {cpu.get('family')} model {cpu.get('model_id')}", str(cpu.get("vector")),
             f"Python {env.get('python')}"]
    parts += [f"{k} {v}" for k, v in sorted(pk.items())]
    return "; ".join(parts)
