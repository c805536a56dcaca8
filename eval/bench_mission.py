"""Benchmark of a mission slice on one core: per-control-step time of each component.

    python -m eval.bench_mission [--roi A] [--seed 0] [--sim-s 60] [--repeats 3] [--policy torch,numpy]
                                 [--calls] [--profile N]

Runs the mission protocol (approach, then exploration with a `--sim-s` budget, no
re-navigation) in full physics, once per policy backend and repeat, interleaved so that a
loaded CPU hurts every variant alike. Plain runs give the real-time factor (best of the
repeats; it includes run_mission's fixed costs, ~0.5 s: the explore env and the result maps);
one extra run per backend with component timers gives the breakdown. A component's
time is exclusive: a timed call made inside another timed call counts for the inner one only
(e.g. the T_c / C_nav refresh after a proprioceptive update counts as "global map + costmap").
`--calls` adds how often each timed callable ran per control step; `--profile N` prints
cProfile's top N functions of one run instead of the timers.
"""
from __future__ import annotations

import argparse
import collections
import cProfile
import importlib
import os
import pstats
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from eval.cli import number  # noqa: E402

# component -> the callables it covers, as "module:attribute path"; targets missing from the
# checkout are skipped (the same script times older commits too)
COMPONENTS = {
    "physics (mj_step)": ["mujoco:mj_step"],
    "policy": ["scout_env.locomotion.policy:PolicyController.compute",
               "scout_env.locomotion.policy:NumpyActor.__call__"],
    "proprio read-out": ["scout_env.sensors.proprio:ProprioSensors.read"],
    "proprio mapping": ["scout_env.mapping.pipeline:TerrainMapper.update_proprio"],
    "depth ray-cast": ["scout_env.sensors.depth:DepthSensor.capture"],
    "elevation fusion": ["scout_env.mapping.elevation:ElevationMap.update",
                         "scout_env.mapping.elevation:ElevationMap.move_to"],
    "local T_g (inpainting)": ["scout_env.mapping.pipeline:geometric_traversability"],
    "global map + costmap": ["scout_env.mapping.global_map:GlobalGridMap.merge_local",
                             "scout_env.mapping.global_map:GlobalGridMap.refresh_derived",
                             "scout_env.mapping.global_map:GlobalGridMap.cost_nav_uint8",
                             "scout_env.envs.explore:ScoutExploreEnv.costmap"],
    "planning (navigator)": ["scout_env.navigation.navigator:Navigator.step",
                             "scout_env.navigation.navigator:Navigator.set_goal"],
    "exploration": ["scout_env.exploration.explorer:FrontierExplorer.decide",
                    "scout_env.envs.explore:ScoutExploreEnv._unknown_near",
                    "scout_env.envs.explore:ScoutExploreEnv.coverage_pct"],
    "locomotion env (info, obs, fall)": ["scout_env.envs.locomotion:ScoutLocomotionEnv.step"],
    "other (wrappers, recorder, loop)": ["scout_env.envs.explore:ScoutExploreEnv.reset",
                                         "scout_env.envs.explore:ScoutExploreEnv.step"],
}
STEP_COUNTER = "scout_env.envs.locomotion:ScoutLocomotionEnv.step"


def _resolve(spec: str):
    """(owner, attribute name, current value) of 'module:Attr.path', or None if absent."""
    module_name, _, path = spec.partition(":")
    try:
        owner = importlib.import_module(module_name)
    except ImportError:
        return None
    *parents, name = path.split(".")
    for p in parents:
        owner = getattr(owner, p, None)
        if owner is None:
            return None
    # the class's own attribute (not an inherited one), so restoring puts back exactly what was there
    value = owner.__dict__.get(name) if isinstance(owner, type) else getattr(owner, name, None)
    return None if value is None else (owner, name, value)


class ComponentTimers:
    """Patches the COMPONENTS' callables with exclusive-time accumulators (context manager)."""

    def __init__(self, components=COMPONENTS):
        self.components = components
        self.seconds = collections.defaultdict(float)
        self.calls = collections.Counter()
        self.missing = []
        self._stack = []  # child time of each open timed call
        self._patched = []

    def _wrap(self, component, spec, fn):
        clock = time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            self._stack.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                self.seconds[component] += dt - self._stack.pop()
                self.calls[spec] += 1
                if self._stack:
                    self._stack[-1] += dt
        return timed

    def __enter__(self):
        for component, specs in self.components.items():
            for spec in specs:
                found = _resolve(spec)
                if found is None:
                    self.missing.append(spec)
                    continue
                owner, name, fn = found
                self._patched.append((owner, name, fn))
                setattr(owner, name, self._wrap(component, spec, fn))
        return self

    def __exit__(self, *exc):
        for owner, name, fn in reversed(self._patched):
            setattr(owner, name, fn)
        self._patched.clear()


def run_slice(roi: str, seed: int, sim_s: float, backend: str):
    """One mission slice (approach + `sim_s` s of exploration); returns its MissionResult."""
    from scout_env.envs.locomotion import ScoutLocomotionEnv
    from scout_env.locomotion.policy import load_policy
    from scout_env.mission import MissionConfig, run_mission
    from scout_env.terrain import generate_terrain

    try:
        controller = load_policy(backend=backend)
    except TypeError:  # a checkout without policy backends: its only one is torch
        if backend != "torch":
            raise
        controller = load_policy()
    base = ScoutLocomotionEnv(terrain=generate_terrain(seed), controller=controller)
    config = MissionConfig(roi=roi, seed=seed, time_budget_s=sim_s, renavigate=False)
    # the terrain and the MuJoCo model are built here, outside run_mission's wall clock
    return run_mission(config, progress=False, base_env=base)


def table(rows, header) -> str:
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    fmt = lambda r: "  ".join(str(v).ljust(w) if i == 0 else str(v).rjust(w) for i, (v, w) in enumerate(zip(r, widths)))
    return "\n".join([fmt(header), "  ".join("-" * w for w in widths)] + [fmt(r) for r in rows])


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m eval.bench_mission", description=__doc__.splitlines()[0])
    ap.add_argument("--roi", default="A", choices=("A", "B", "C"))
    ap.add_argument("--seed", type=number(int, 0, True, "terrain seed"), default=0)
    ap.add_argument("--sim-s", type=number(float, 0.0, False, "s simulated"), default=60.0,
                    help="exploration budget of the slice [s simulated]")
    ap.add_argument("--repeats", type=number(int, 1, True, "runs per backend"), default=3,
                    help="plain runs per backend for the real-time factor")
    ap.add_argument("--policy", default="torch,numpy", help="comma-separated policy backends to compare")
    ap.add_argument("--profile", type=number(int, 0, True, "functions listed"), default=0, metavar="N",
                    help="cProfile top N functions instead")
    ap.add_argument("--calls", action="store_true", help="also print how often each timed callable ran")
    args = ap.parse_args(argv)
    backends = [b.strip() for b in args.policy.split(",") if b.strip()]

    import torch
    torch.set_num_threads(1)
    run_slice(args.roi, args.seed, 5.0, backends[0])  # warm-up: numba caches, imports

    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        run_slice(args.roi, args.seed, args.sim_s, backends[0])
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.profile)
        return

    rt = collections.defaultdict(list)
    summary = {}
    for _ in range(args.repeats):
        for b in backends:
            res = run_slice(args.roi, args.seed, args.sim_s, b)
            rt[b].append(res.summary["realtime_factor"])
            summary[b] = res.summary
    timers, steps = {}, {}
    for b in backends:
        with ComponentTimers() as t:
            run_slice(args.roi, args.seed, args.sim_s, b)
        timers[b] = t
        steps[b] = t.calls[STEP_COUNTER]
        if t.missing:
            print(f"[{b}] not in this checkout, not timed: {', '.join(t.missing)}")

    print(f"\nRoI-{args.roi} seed {args.seed}: approach + {args.sim_s:.0f} s exploration slice, "
          f"{steps[backends[0]]} control steps of {summary[backends[0]]['sim_s'] / max(steps[backends[0]], 1) * 1e3:.0f} ms\n")
    header = ["component [ms per control step]"] + backends
    rows = []
    for comp in COMPONENTS:
        rows.append([comp] + [f"{timers[b].seconds[comp] / max(steps[b], 1) * 1e3:.3f}" for b in backends])
    rows.append(["total (timers on)"] + [f"{sum(timers[b].seconds.values()) / max(steps[b], 1) * 1e3:.3f}"
                                         for b in backends])
    rows.append(["real-time factor (best plain run)"] + [f"{max(rt[b]):.2f}" for b in backends])
    rows.append(["real-time factor (median)"] + [f"{np.median(rt[b]):.2f}" for b in backends])
    rows.append(["coverage of the slice [%]"] + [f"{summary[b]['coverage_pct']:.3f}" for b in backends])
    rows.append(["falls"] + [str(summary[b]["falls"]) for b in backends])
    print(table(rows, header))
    if args.calls:
        specs = [s for specs in COMPONENTS.values() for s in specs]
        print("\n" + table([[s] + [f"{timers[b].calls[s] / max(steps[b], 1):.4f}" for b in backends] for s in specs],
                            ["calls per control step"] + backends))


if __name__ == "__main__":
    main()
