"""The mapping chain of paper II-A to II-D wired together: depth frames and proprioceptive
samples in, a global multi-layer map out. Wrappers (lead's wrappers.py) sit on top of this.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import MappingConfig
from .elevation import ElevationMap, ElevationUpdateStats
from .global_map import GlobalGridMap, LayerUpdateStats
from .proprio import ProprioceptiveEstimator, ProprioSample, ProprioStep, attribute_step_window
from .traversability import geometric_traversability

# local layers merged into the global map after each depth frame
LOCAL_LAYERS = ("elevation", "traversability_geometric", "slope", "roughness")


@dataclass
class DepthUpdate:
    elevation: ElevationUpdateStats  # what happened to the frame's points
    merged: dict[str, LayerUpdateStats]  # per layer: cells merged into the global map
    local: dict[str, np.ndarray]  # local-map layers of this frame (elevation, slope, ...)


class TerrainMapper:
    """Robot-centred elevation map + geometric traversability + proprioception -> global map.

    After each depth frame, the local cells that received points are merged into the global
    map (eq. 15, one observation per frame); after each proprioceptive sample, its values go
    to the footprint cells. traversability_combined and cost_nav are refreshed where changed.
    """

    def __init__(self, extent=None, *, global_map: GlobalGridMap | None = None, config: MappingConfig = MappingConfig(),
                 center_xy=(0.0, 0.0), model_path=None):
        if abs(config.elevation.resolution - config.global_resolution) > 1e-12:
            raise ValueError(f"local resolution {config.elevation.resolution} must equal the global resolution "
                             f"{config.global_resolution}")
        if (extent is None) == (global_map is None):
            raise ValueError("give exactly one of extent=(xmin, xmax, ymin, ymax) or global_map=")
        self.config = config
        self.global_map = global_map if global_map is not None else GlobalGridMap(
            extent, resolution=config.global_resolution)
        if abs(self.global_map.resolution - config.global_resolution) > 1e-12:
            raise ValueError(f"global_map resolution {self.global_map.resolution} != config {config.global_resolution}")
        self.local = ElevationMap(config.elevation, center_xy)
        self.proprio = ProprioceptiveEstimator(config.proprio, model_path)

    def update_depth(self, points, position, rotation, robot_xy, time: float | None = None, depth=None,
                     blend: dict | None = None) -> DepthUpdate:
        """One depth frame: points (N, 3) in the frame given by position/rotation (-> world); `blend`: the frame's
        values of the local map's track_blended layers."""
        self.local.move_to(robot_xy)
        stats = self.local.update(points, position, rotation, time=time, depth=depth, blend=blend)
        return self._after_local_update(stats)

    def update_depth_world(self, points_world, depth, robot_xy, time: float | None = None) -> DepthUpdate:
        """One depth frame of world-frame points with their sensor depths (DepthSensor.capture)."""
        self.local.move_to(robot_xy)
        stats = self.local.update_world(points_world, depth, time=time)
        return self._after_local_update(stats)

    def _after_local_update(self, stats: ElevationUpdateStats) -> DepthUpdate:
        cfg = self.config.traversability
        res = self.local.resolution
        tr = geometric_traversability(self.local.elevation, res, cfg.s0, cfg.r0, config=cfg, return_normal=False)
        layers = {"elevation": self.local.elevation, "traversability_geometric": tr["traversability_geometric"],
                  "slope": tr["slope"], "roughness": tr["roughness"]}
        merged = self.global_map.merge_local(layers, self.local.origin, res, mask=self.local.touched)
        window = self.global_map.window_of_local(self.local.origin, self.local.shape)
        self.global_map.refresh_derived(self.config.fusion, window)
        return DepthUpdate(elevation=stats, merged=merged, local=tr)

    def update_proprio(self, sample) -> ProprioStep:
        """One control step of proprioception; its values go to the footprint cells."""
        s = sample if isinstance(sample, ProprioSample) else ProprioSample(**sample)
        step = self.proprio.update(s)
        _, window = attribute_step_window(self.global_map, step)
        if window is not None:  # T_c / C_nav of these cells: refreshed when the costmap is next read
            self.global_map.refresh_derived_later(self.config.fusion, window)
        return step

    def update_from_info(self, info: dict, dt: float) -> tuple[ProprioStep, DepthUpdate | None]:
        """Both updates from a ScoutLocomotion-v0 step `info` (depth only on sensor frames).

        Uses info keys qpos/qvel/qacc, joint_*, foot_*, gravity, mass, and on sensor frames
        points_body (base frame), depth, base_pos, base_quat, sim_time.
        """
        step = self.update_proprio(ProprioSample.from_info(info, dt))
        upd = None
        if info.get("sensor_frame") and "points_body" in info:
            base = np.asarray(info["base_pos"], dtype=np.float64)
            upd = self.update_depth(np.asarray(info["points_body"], dtype=np.float64), base, info["base_quat"],
                                    base[:2], time=info.get("sim_time"), depth=info["depth"])
        return step, upd
