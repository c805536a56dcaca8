"""Velocity-tracking and Cost-of-Transport evaluation of a locomotion policy in CPU MuJoCo.

    python -m eval.tracking --seed N --duration S --json FILE [--gravity moon|earth] [--policy PATH]

Drives the policy (default: the shipped one for `--gravity`) on a procedural lunar DEM
(`scout_env.terrain.generate_terrain(seed)`; training used only train/terrain_tiles, so every
seed here is unseen) with piecewise-constant random commands (resampled every `--hold` s, a
share of them all-zero). Near the DEM edge the next command turns the robot back to the centre
(counted in `steered_commands`). After a fall the robot is respawned at the start and the fall counted.

Also measures straight walking at 0.5 m/s on flat ground (CoT eq. 6, normalised by m * g),
and standing still on a zero command.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from eval.cli import DefaultsFormatter, add_policy_arguments, check_policy_arguments, number, output_file
from scout_env.envs.locomotion import fall_geom_ids, fall_reason
from scout_env.locomotion import spec
from scout_env.scene import build_model, resolve_gravity
from scout_env.validation import check_choice, check_numbers

# Published CoT figure compared with. It is a *total electrical* CoT (battery power), so it includes motor
# and electronics losses that eq. 6 (mechanical |tau qdot|) leaves out; the like-for-like comparison is the
# same MJCF and metric under Earth gravity (`python -m eval.tracking --gravity earth`).
COT_REFERENCES = {
    "MIT Cheetah, total electrical CoT at 6 m/s, Earth (Seok et al., IEEE/ASME T-Mech 2015)": 0.5,
}


@dataclass(frozen=True)
class TrackingConfig:
    hold_s: float = 4.0              # s per command segment ("resampled every few s")
    zero_prob: float = 0.15          # share of zero commands, as in training
    settle_s: float = 1.0            # s after each command change excluded from the steady-state errors
    edge_margin: float = 6.0         # m from the DEM edge where commands steer back to the centre
    terrain_size: float = 48.0       # m; DEM side (0.05 m grid)
    spawn_keep_out: float = 3.0      # m crater-free radius around the start (TerrainConfig keep-out)
    cot_speed: float = 0.5           # m/s straight-walking CoT test (issue #3)
    cot_duration_s: float = 20.0
    cot_warmup_s: float = 3.0        # s excluded at the start of the CoT test
    stand_duration_s: float = 10.0
    # Which random commands: "full" = the issue's training box (vx -0.6..0.8, vy +-0.4, wz +-1 m/s, rad/s);
    # "navigation" = what the mission's regulated pure pursuit sends (scout_env.navigation.rpp_command on a
    # straight path to a carrot within its rotate-to-heading cone, the robot at a random current speed): vy = 0,
    # vx from the curvature regulation, |wz| <= wz_max; plus in-place turns at rotate_to_heading_wz. Recovery
    # spins and backups, cost and approach slow-downs are left out (rare in a mission).
    command_set: str = "full"
    turn_in_place_prob: float = 0.15  # "navigation": share of rotate-to-heading turns among non-zero commands

    def __post_init__(self):
        check_choice(self, "command_set", COMMAND_SETS)
        check_numbers(self, unit_interval=("zero_prob", "turn_in_place_prob"))


COMMAND_SETS = ("full", "navigation")
COMMANDS_HELP = ("random commands: the training box ('full') or what the mission's pure pursuit sends "
                 "('navigation': its speed law on random carrots, no sideways walking, 1 rad/s turns in place)")


def yaw_of(q) -> float:
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def cost_of_transport(energy_J: float, mass: float, gravity: float, distance: float) -> float:
    """Eq. 6: CoT = 1 / (m g d) * integral sum_k |tau_k qdot_k| dt  (energy_J is the integral)."""
    if distance <= 0:
        raise ValueError(f"distance={distance!r} m must be > 0 for a CoT")
    return energy_J / (mass * gravity * distance)


def _flat_ground(x, y) -> np.ndarray:
    """The ground plane of a rollout without terrain (z = 0)."""
    return np.zeros(np.broadcast(x, y).shape)


class Rollout:
    """Go2 in C MuJoCo with a controller at 50 Hz; records tracking errors, energy, distance, falls."""

    def __init__(self, model, controller, start_xy=(0.0, 0.0), terrain=None):
        self.m, self.ctrl = model, controller
        self.d = mujoco.MjData(model)
        self.terrain = terrain
        self.n_sub = int(round(0.02 / model.opt.timestep))
        self.mass = float(model.body_subtreemass[model.body("base").id])
        self.start_xy = start_xy
        self._fall_geoms = fall_geom_ids(model)
        self.reset()

    def ground(self, x, y) -> float:
        return 0.0 if self.terrain is None else float(self.terrain.height_at(np.array([x]), np.array([y]))[0])

    def reset(self, yaw: float = 0.0) -> None:
        m, d = self.m, self.d
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        x, y = self.start_xy
        fx = x + np.array([0.25, 0.25, -0.25, -0.25, 0.0])
        fy = y + np.array([0.15, -0.15, 0.15, -0.15, 0.0])
        g = max(self.ground(a, b) for a, b in zip(fx, fy))
        d.qpos[:3] = [x, y, g + 0.27 + 0.02]
        d.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        mujoco.mj_forward(m, d)
        if hasattr(self.ctrl, "set_ground"):  # a height-scan policy reads the ground around the base
            self.ctrl.set_ground(_flat_ground if self.terrain is None else self.terrain.height_at_clamped)
        self.ctrl.reset(m, d)

    def fall_reason(self) -> str | None:
        """ScoutLocomotion-v0's fall test (tilt > 60 deg, or trunk / head touching the ground), with the cause."""
        return fall_reason(self.m, self.d, self._fall_geoms)

    def fallen(self) -> bool:
        return self.fall_reason() is not None

    def step(self, command) -> tuple[np.ndarray, float]:
        """One 50 Hz step; returns (measured (vx, vy, wz) in the yaw frame, energy J of eq. 6)."""
        m, d = self.m, self.d
        d.ctrl[:] = self.ctrl.compute(m, d, np.asarray(command, dtype=np.float64))
        e = 0.0
        for _ in range(self.n_sub):
            mujoco.mj_step(m, d)
            e += float(np.abs(d.actuator_force * d.qvel[6:]).sum()) * m.opt.timestep
        v = spec.tracking_velocity(d.qpos[:7], d.qvel[:6], np)
        return v, e


def random_commands(rng, cfg: TrackingConfig) -> np.ndarray:
    """One command segment of cfg.command_set (zero with probability cfg.zero_prob)."""
    if rng.uniform() < cfg.zero_prob:
        return np.zeros(3)
    if cfg.command_set == "full":
        return rng.uniform(spec.COMMAND_LOW, spec.COMMAND_HIGH).astype(np.float64)
    return navigation_command(rng, cfg)


def navigation_command(rng, cfg: TrackingConfig) -> np.ndarray:
    """A command as the mission's RPP makes it: an in-place turn (cfg.turn_in_place_prob), else rpp_command with the
    robot at the origin heading +x, a current speed in [0, v_max] (it sets the lookahead) and a straight 10 m path
    whose carrot lies within +-rotate_to_heading_min_angle, at C_nav 0 (no cost slow-down)."""
    from scout_env.navigation import NavigationConfig, rpp_command
    nav = NavigationConfig()  # the mission's defaults
    if rng.uniform() < cfg.turn_in_place_prob:
        return np.array([0.0, 0.0, rng.choice((-1.0, 1.0)) * nav.rotate_to_heading_wz])
    angle = rng.uniform(-nav.rotate_to_heading_min_angle, nav.rotate_to_heading_min_angle)
    v_current = rng.uniform(0.0, nav.v_max)
    path = np.array([[0.0, 0.0], [10.0 * np.cos(angle), 10.0 * np.sin(angle)]])
    cmd, _ = rpp_command((0.0, 0.0, 0.0), path, v_current, 0.0, nav)
    return cmd


def steer_home(pos_xy, yaw) -> np.ndarray:
    """A forward command turning towards the DEM centre."""
    want = np.arctan2(-pos_xy[1], -pos_xy[0])
    err = (want - yaw + np.pi) % (2 * np.pi) - np.pi
    return np.array([0.4, 0.0, float(np.clip(1.5 * err, spec.COMMAND_LOW[2], spec.COMMAND_HIGH[2]))])


def _fall_site(terrain, xy, t, cmd) -> dict:
    """Where a fall happened: time, place, command, nearest rock and the local relief within 0.5 m."""
    x, y = float(xy[0]), float(xy[1])
    g = np.linspace(-0.5, 0.5, 11)
    X, Y = np.meshgrid(x + g, y + g)
    h = terrain.height_at(X.ravel(), Y.ravel())
    rock = min(terrain.rocks, key=lambda r: np.hypot(r.x - x, r.y - y), default=None)
    return {"t": round(t, 2), "x": round(x, 2), "y": round(y, 2), "command": [round(c, 2) for c in cmd],
            "relief_0.5m": round(float(np.ptp(h)), 3),
            "slope_deg": round(float(np.rad2deg(terrain.slope_at(np.array([x]), np.array([y]))[0])), 1),
            "nearest_rock": None if rock is None else {
                "dist_m": round(float(np.hypot(rock.x - x, rock.y - y)), 2),
                "height_m": round(float(getattr(rock, "height", np.nan)), 2),
                "diameter_m": round(float(rock.diameter), 2)}}


def run_tracking(controller, gravity: float, seed: int, duration: float, cfg: TrackingConfig, watch=None) -> dict:
    """300 s (`duration`) of random commands on a seeded terrain; falls are counted and the robot respawned.
    `watch(rollout, fall_reason)`, if given, is called after every control step (fall_reason None unless it fell),
    before a respawn: for checks that read the state (e.g. eval.body_probes)."""
    from scout_env.terrain import TerrainConfig, generate_terrain
    t_cfg = TerrainConfig(size=cfg.terrain_size, keep_out_points=((0.0, 0.0),), crater_free_radius=cfg.spawn_keep_out)
    terrain = generate_terrain(seed, t_cfg)
    model = build_model(terrain, gravity)
    ro = Rollout(model, controller, terrain=terrain)
    rng = np.random.default_rng(seed)
    # "full" draws commands and respawn yaws from one stream (as the reported runs did); "navigation" keeps its
    # commands apart, so every policy on a seed gets the same sequence whatever its falls
    cmd_rng = rng if cfg.command_set == "full" else np.random.default_rng([seed, 1])
    steps = int(round(duration / 0.02))
    hold = int(round(cfg.hold_s / 0.02))
    settle = int(round(cfg.settle_s / 0.02))
    half = terrain.size / 2
    err_v, err_w, steady = [], [], []
    energy, dist, falls, steered = 0.0, 0.0, 0, 0
    fall_sites = []
    cmd = np.zeros(3)
    since = 0
    for k in range(steps):
        if k % hold == 0:
            pos = ro.d.qpos[:2]
            if np.max(np.abs(pos)) > half - cfg.edge_margin:
                cmd = steer_home(pos, yaw_of(ro.d.qpos[3:7]))
                steered += 1
            else:
                cmd = random_commands(cmd_rng, cfg)
            since = 0
        xy0 = ro.d.qpos[:2].copy()
        v, e = ro.step(cmd)
        energy += e
        dist += float(np.hypot(*(ro.d.qpos[:2] - xy0)))
        ev, ew = float(np.hypot(*(v[:2] - cmd[:2]))), float(abs(v[2] - cmd[2]))
        err_v.append(ev)
        err_w.append(ew)
        steady.append(since >= settle)
        since += 1
        why = ro.fall_reason()
        if watch is not None:
            watch(ro, why)
        if why is not None:
            falls += 1
            fall_sites.append({"reason": why, **_fall_site(terrain, ro.d.qpos[:2], k * 0.02, cmd)})
            ro.reset(yaw=float(rng.uniform(-np.pi, np.pi)))
    err_v, err_w, steady = np.array(err_v), np.array(err_w), np.array(steady, dtype=bool)
    return {
        "mean_abs_err_v": float(err_v.mean()), "mean_abs_err_wz": float(err_w.mean()),
        # None when no step was past the settling time (a run shorter than cfg.settle_s after each change)
        "steady_err_v": float(err_v[steady].mean()) if steady.any() else None,
        "steady_err_wz": float(err_w[steady].mean()) if steady.any() else None, "steady_steps": int(steady.sum()),
        "falls": falls, "cot": cost_of_transport(energy, ro.mass, gravity, dist) if dist > 0 else None,
        "distance_m": dist, "energy_J": energy, "steered_commands": steered, "fall_sites": fall_sites,
        "terrain": {"seed": seed, "size_m": terrain.size, "resolution_m": terrain.resolution,
                    "craters": len(terrain.craters), "rocks": len(terrain.rocks)},
    }


def walk_straight(ro: Rollout, speed: float, duration_s: float, warmup_s: float, stop_on_fall: bool = False):
    """Hold (speed, 0, 0) for `duration_s`: (energy J of eq. 6, plan-view distance m, forward speeds) over the steps
    after `warmup_s`, the number of steps spent fallen and the first fall's reason (or None); with `stop_on_fall`
    the walk ends at the first fallen step."""
    cmd = np.array([speed, 0.0, 0.0])
    energy, dist, speeds, fallen_steps, first_fall = 0.0, 0.0, [], 0, None
    for k in range(int(round(duration_s / 0.02))):
        xy0 = ro.d.qpos[:2].copy()
        v, e = ro.step(cmd)
        if k * 0.02 >= warmup_s:
            energy += e
            dist += float(np.hypot(*(ro.d.qpos[:2] - xy0)))
            speeds.append(v[0])
        if (why := ro.fall_reason()) is not None:
            fallen_steps += 1
            first_fall = first_fall or why
            if stop_on_fall:
                break
    return energy, dist, speeds, fallen_steps, first_fall


def run_straight_cot(controller, gravity: float, cfg: TrackingConfig) -> dict:
    """CoT (eq. 6) of straight walking at cfg.cot_speed on flat ground, normalised by m * g."""
    from scout_env.terrain import flat_terrain
    terrain = flat_terrain(size=2 * cfg.cot_speed * cfg.cot_duration_s + 8.0)
    model = build_model(terrain, gravity)
    ro = Rollout(model, controller, start_xy=(-cfg.cot_speed * cfg.cot_duration_s / 2, 0.0), terrain=terrain)
    energy, dist, speeds, falls, _ = walk_straight(ro, cfg.cot_speed, cfg.cot_duration_s, cfg.cot_warmup_s)
    return {"speed_cmd": cfg.cot_speed, "speed_mean": float(np.mean(speeds)), "distance_m": dist,
            "energy_J": energy, "mass_kg": ro.mass, "gravity": gravity,
            "cot": cost_of_transport(energy, ro.mass, gravity, dist) if dist > 0 else None,
            "cot_earth_g": cost_of_transport(energy, ro.mass, 9.81, dist) if dist > 0 else None,
            "falls": int(falls), "compared_to": COT_REFERENCES}


def run_stand(controller, gravity: float, cfg: TrackingConfig) -> dict:
    """Zero command on flat ground: base drift and joint motion."""
    model = build_model(None, gravity)
    ro = Rollout(model, controller)
    xy0 = ro.d.qpos[:2].copy()
    speeds = []
    for _ in range(int(round(cfg.stand_duration_s / 0.02))):
        v, _ = ro.step(np.zeros(3))
        speeds.append(np.hypot(*v[:2]))
    return {"drift_m": float(np.hypot(*(ro.d.qpos[:2] - xy0))), "mean_speed": float(np.mean(speeds[50:])),
            "joint_speed_rms": float(np.sqrt(np.mean(ro.d.qvel[6:] ** 2))), "fallen": ro.fallen()}


def _terrain_from_heights(heights: np.ndarray, resolution: float):
    import dataclasses
    from scout_env.terrain import flat_terrain
    n = heights.shape[0]
    base = flat_terrain(size=(n - 1) * resolution, resolution=resolution)
    return dataclasses.replace(base, heights=heights.astype(np.float32))


def slope_terrain(slope_deg: float, size: float = 20.0, resolution: float = 0.05, start_x: float = 1.0):
    """Flat ground, then an incline rising along +x from `start_x` at `slope_deg`."""
    n = int(round(size / resolution)) + 1
    x = -size / 2 + resolution * np.arange(n)
    h = np.tan(np.deg2rad(slope_deg)) * np.clip(x - start_x, 0.0, None)
    return _terrain_from_heights(np.tile(h, (n, 1)), resolution)


def rock_terrain(height: float, diameter: float, x: float = 1.2, y: float = 0.0, size: float = 12.0,
                 resolution: float = 0.05):
    """Flat ground with one half-ellipsoid rock of `height` and footprint `diameter` at (x, y)."""
    n = int(round(size / resolution)) + 1
    c = -size / 2 + resolution * np.arange(n)
    X, Y = np.meshgrid(c, c, indexing="xy")
    r2 = ((X - x) ** 2 + (Y - y) ** 2) / (diameter / 2) ** 2
    return _terrain_from_heights(height * np.sqrt(np.clip(1.0 - r2, 0.0, None)), resolution)


def run_obstacle(controller, gravity: float, terrain, command, seconds: float, goal_x: float) -> dict:
    """Walk with a constant command from (-1, 0); success = base passes goal_x without a fall."""
    model = build_model(terrain, gravity)
    ro = Rollout(model, controller, start_xy=(-1.0, 0.0), terrain=terrain)
    falls = 0
    for _ in range(int(round(seconds / 0.02))):
        ro.step(command)
        if ro.fallen():
            falls += 1
            break
    x = float(ro.d.qpos[0])
    return {"final_x": x, "goal_x": goal_x, "fell": bool(falls), "success": bool(x > goal_x and not falls)}


def run_obstacles(controller, gravity: float) -> dict:
    """Issue #3 targets: climb 20 deg slopes, step over 0.15 m rocks (also 25 deg, and downhill)."""
    fwd = np.array([0.5, 0.0, 0.0])
    out = {}
    for deg in (10.0, 20.0, 25.0):
        out[f"slope_up_{deg:.0f}deg"] = run_obstacle(controller, gravity, slope_terrain(deg), fwd, 16.0, goal_x=4.0)
        out[f"slope_down_{deg:.0f}deg"] = run_obstacle(controller, gravity, slope_terrain(-deg), fwd, 16.0, goal_x=4.0)
    for h, y in ((0.10, 0.0), (0.15, 0.0), (0.15, 0.1), (0.20, 0.0)):
        out[f"rock_{h:.2f}m_y{y:+.1f}"] = run_obstacle(controller, gravity, rock_terrain(h, 0.4, y=y),
                                                       np.array([0.4, 0.0, 0.0]), 12.0, goal_x=2.5)
    return out


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.tracking", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsFormatter)
    p.add_argument("--seed", type=number(int, 0, True, "terrain seed"), required=True,
                   help="terrain seed of the random-command run (101-112 are the reported unseen seeds)")
    p.add_argument("--duration", type=number(float, 0.02, True, "s of random commands"), required=True,
                   help="s of random commands (>= one 0.02 s control step)")
    p.add_argument("--json", type=output_file, required=True,
                   help="output file (the metrics, fall sites, settings); missing folders are created")
    add_policy_arguments(p)
    p.add_argument("--hold", type=number(float, 0.02, True, "s each random command is held"),
                   default=TrackingConfig.hold_s, help="s each random command is held (default %(default)s)")
    p.add_argument("--commands", choices=COMMAND_SETS, default=TrackingConfig.command_set, help=COMMANDS_HELP)
    p.add_argument("--skip-cot", action="store_true",
                   help="only the random-command run: skip the flat-ground CoT, stand, slope and rock tests")
    p.add_argument("--blind-scan", action="store_true",
                   help="ablation for a height-scan policy (trained with --height-scan): its scan reads level ground "
                        "(zeros) everywhere, to see which results need it")
    return check_policy_arguments(p, p.parse_args(argv))


def main(argv=None) -> int:
    from scout_env.locomotion.policy import load_policy
    a = parse_args(argv)
    cfg = TrackingConfig(hold_s=a.hold, command_set=a.commands)
    g = resolve_gravity(a.gravity)
    ctrl = load_policy(a.policy, gravity=a.gravity)
    if a.blind_scan:
        if not getattr(ctrl, "height_scan", False):
            raise SystemExit(f"--blind-scan: the policy {a.policy or 'shipped'} reads no height scan (48 inputs)")
        ctrl.blind_scan = True
    t0 = time.time()
    out = run_tracking(ctrl, g, a.seed, a.duration, cfg)
    out.update({"commands": {"set": cfg.command_set, "hold_s": cfg.hold_s, "zero_prob": cfg.zero_prob,
                             **({"low": spec.COMMAND_LOW.tolist(), "high": spec.COMMAND_HIGH.tolist()}
                                if cfg.command_set == "full" else {"turn_in_place_prob": cfg.turn_in_place_prob})},
                "sim_s": a.duration, "gravity": a.gravity, "policy": str(a.policy or f"shipped ({a.gravity})"),
                "blind_scan": bool(a.blind_scan)})
    if not a.skip_cot:
        out["straight_walk"] = run_straight_cot(ctrl, g, cfg)
        out["stand"] = run_stand(ctrl, g, cfg)
        out["obstacles"] = run_obstacles(ctrl, g)
    out["wall_s"] = time.time() - t0
    a.json.parent.mkdir(parents=True, exist_ok=True)
    from eval.outputs import json_clean  # matplotlib / scipy.stats behind it: only when writing
    a.json.write_text(json.dumps(json_clean(out), indent=1, allow_nan=False))
    print(summary_lines(out, a.json))
    return 0


def _fmt(x, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def summary_lines(out: dict, path) -> str:
    """What a person reads after a run: the random-command errors and CoT, and the straight-walk CoT apart."""
    kind = "" if (out.get("commands") or {}).get("set", "full") == "full" else out["commands"]["set"] + " "
    lines = [f"random {kind}commands, {out['sim_s']:g} s: err_v {_fmt(out['mean_abs_err_v'], '.3f')} m/s "
             f"(steady {_fmt(out['steady_err_v'], '.3f')}), err_wz {_fmt(out['mean_abs_err_wz'], '.3f')} rad/s "
             f"(steady {_fmt(out['steady_err_wz'], '.3f')}), falls {out['falls']}, "
             f"CoT over the run {_fmt(out['cot'], '.2f')} (json 'cot')"]
    if "straight_walk" in out:
        w = out["straight_walk"]
        lines.append(f"straight walk on flat ground at {w['speed_cmd']:g} m/s: {w['speed_mean']:.2f} m/s, "
                     f"CoT {_fmt(w['cot'], '.2f')} (m g normalised; json 'straight_walk.cot'), falls {w['falls']}")
    lines.append(f"{out['wall_s']:.1f} s wall -> {path}")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
