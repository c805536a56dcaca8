"""Terrain mapping (paper II-A to II-D): elevation map, traversability, proprioception, fusion, global map.

Typical use (the whole chain, see TerrainMapper)::

    mapper = TerrainMapper(extent=(-20, 20, -20, 20))           # global map, 0.1 m cells
    step, depth_update = mapper.update_from_info(info, dt=0.02)  # one ScoutLocomotion-v0 step
    mapper.global_map.save("map.npz"); mapper.global_map.to_netcdf("map.nc")

or the pieces: ElevationMap (eq. 1), geometric_traversability (eqs. 2-4),
ProprioceptiveEstimator (eqs. 5-8), combined_traversability / cost_from_traversability
(eqs. 9-12), GlobalGridMap (eqs. 13-15), and beyond the paper register_to_elevation (scan-to-map
registration of a depth frame under pose noise). All parameters live in MappingConfig.
"""

from types import ModuleType as _ModuleType

from .config import (DepthNoiseConfig, ElevationConfig, FusionConfig, MappingConfig, ProprioConfig,
                     RegistrationConfig, TraversabilityConfig)
from .elevation import (ElevationMap, ElevationUpdateStats, as_rotation, depth_noise_std, fuse_batch_numpy,
                        fuse_height, measurement_variance, quat_wxyz_to_matrix, transform_points)
from .fusion import (COST_MAX_VALID, COST_UNKNOWN, combined_traversability, cost_from_traversability,
                     proprio_penalty, proprio_reward)
from .gait_margin import GaitMarginReference
from .global_map import (DERIVED_LAYERS, LAYERS, GlobalGridMap, LayerUpdateStats, grid_index, incremental_mean,
                         local_to_global, pose_to_transform)
from .pipeline import LOCAL_LAYERS, DepthUpdate, TerrainMapper
from .proprio import (ProprioceptiveEstimator, ProprioSample, ProprioStep, attribute_step, com_state,
                      convex_hull_2d, cost_of_transport, gravito_inertial_acceleration, joint_power,
                      load_pinocchio_model, mujoco_to_pinocchio_state, normalized_stability,
                      proprio_traversability, signed_distance_to_polygon, slip_deviation, slip_events, slip_ratio,
                      stability_margin, stability_margin_numpy)
from .registration import RegistrationResult, register_to_elevation
from .traversability import (disk_kernel, geometric_traversability, geometric_traversability_numpy,
                             inpaint_elevation, inpaint_harmonic, inpaint_harmonic_sor, inpaint_mask, inpaint_ns,
                             mean_filter, normals_from_gradient, roughness, slope_from_normal,
                             traversability_from_slope_roughness)

__all__ = sorted(n for n, v in dict(globals()).items() if not n.startswith("_") and not isinstance(v, _ModuleType))
