"""One frozen config for the mapping subsystem (paper sections II-A to II-D).

Values the paper states are used as given (0.1 m cells, s0 = r0 = 0.5). Every other value is a
choice the paper leaves open; the comment beside it says why it was picked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from scout_env.validation import check_bools, check_integers, check_numbers

from .gait_margin import GaitMarginReference


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Depth-noise model sigma(d) = sigma0 + k * d**2 (stereo error grows with depth squared)."""

    # Near-range floor: about the D455's depth quantisation at 0.5-1 m (a few mm).
    sigma0: float = 0.002
    # Intel's D455 datasheet bounds RMS depth error by 2 % at 4 m: sigma(4 m) ~= 0.08 m
    # -> k ~= 0.005 1/m (conservative: the stereo formula gives ~0.002); the same figures as
    # scout_env.sensors.DepthSensorConfig, so the map's model matches the simulated noise.
    k: float = 0.005

    def __post_init__(self):
        if not self.sigma0 >= 0.0:
            raise ValueError(f"sigma0 must be >= 0, got {self.sigma0}")
        if not self.k >= 0.0:
            raise ValueError(f"k must be >= 0, got {self.k}")


@dataclass(frozen=True)
class ElevationConfig:
    """2.5D robot-centred local elevation map fused with eq. 1."""

    resolution: float = 0.1  # paper II-A: 0.1 m x 0.1 m cells in every mapping stage
    # 8 m square: 4 m ahead of the robot, where the D455 height error (~8 cm) already reaches
    # the smallest rock size (0.1 m); farther points add more noise than information.
    size_m: float = 8.0
    # Mahalanobis gate on (z_p - h) / sqrt(sigma_m^2 + sigma_p^2): 3 sigma keeps 99.7 % of
    # consistent Gaussian measurements and rejects the rest as outliers.
    mahalanobis_gate: float = 3.0
    # Process noise: cell variance grows by this per second (m^2/s), so an old estimate slowly
    # loses confidence and a changed or wrong cell can be corrected. 1e-4 m^2/s = (1 cm)^2 per s.
    variance_growth_per_s: float = 1.0e-4
    # Sub-cell height spread added to the gate only (not to the fused variance): points land
    # anywhere in a 0.1 m cell, and a 20 deg slope spans 3.6 cm across it (std ~1 cm), so
    # (1 cm)^2; without it a well-observed cell would gate out points from its other corners.
    gate_cell_variance: float = 1.0e-4
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)

    def __post_init__(self):
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0, got {self.resolution}")
        n = self.size_m / self.resolution
        if not (self.size_m > 0 and abs(n - round(n)) < 1e-6 and round(n) >= 2):
            raise ValueError(
                f"size_m must be a positive whole number (>= 2) of cells of {self.resolution} m, "
                f"got {self.size_m}")
        if not self.mahalanobis_gate > 0:
            raise ValueError(f"mahalanobis_gate must be > 0, got {self.mahalanobis_gate}")
        if not self.variance_growth_per_s >= 0:
            raise ValueError(f"variance_growth_per_s must be >= 0, got {self.variance_growth_per_s}")
        if not self.gate_cell_variance >= 0:
            raise ValueError(f"gate_cell_variance must be >= 0, got {self.gate_cell_variance}")


@dataclass(frozen=True)
class TraversabilityConfig:
    """Geometric traversability filters (eqs. 2-4)."""

    s0: float = 0.5  # paper II-A: slope sensitivity (rad)
    r0: float = 0.5  # paper II-A: roughness sensitivity (m)
    # Mean filter of h_sm: 3x3 cells = 0.3 m, about one Go2 foot step; smaller rocks (0.1-0.6 m)
    # then stand out against it as roughness.
    smoothing_kernel: int = 3
    # Fill unobserved cells only within 0.5 m (5 cells) of an observed cell: a sensor shadow
    # behind a rock is a few cells wide; farther than that an interpolated height is a guess.
    max_inpaint_radius_m: float = 0.5
    # "harmonic": Laplace interpolation in float64 by SOR (exact on planes up to ~1e-10 m);
    # "ns": cv2.inpaint Navier-Stokes on float32 metres (float-safe, not exact on planes).
    inpaint_method: str = "harmonic"

    def __post_init__(self):
        if not self.s0 > 0 or not self.r0 > 0:
            raise ValueError(f"s0 and r0 must be > 0, got s0={self.s0}, r0={self.r0}")
        if self.smoothing_kernel < 1 or self.smoothing_kernel % 2 != 1:
            raise ValueError(f"smoothing_kernel must be an odd integer >= 1, got {self.smoothing_kernel}")
        if not self.max_inpaint_radius_m >= 0:
            raise ValueError(f"max_inpaint_radius_m must be >= 0, got {self.max_inpaint_radius_m}")
        if self.inpaint_method not in ("harmonic", "ns"):
            raise ValueError(f"inpaint_method must be 'harmonic' or 'ns', got {self.inpaint_method!r}")


@dataclass(frozen=True)
class ProprioConfig:
    """Proprioceptive metrics (eqs. 5-8)."""

    # Slip (eq. 5). Desired stance-foot motion is zero in the world frame, so
    # Delta V_f = |v_foot| / slip_v_ref and Delta P_f = |p_foot - p_touchdown|.
    slip_v_ref: float = 0.5  # m/s: the Go2's nominal walking speed normalises the foot speed
    eps_v: float = 0.1  # 10 % of walking speed (0.05 m/s): above contact-detection jitter
    eps_p: float = 0.02  # m: about the foot radius (0.022 m); less is rolling on the sphere
    # Stability: feet seen in contact within this window form the support polygon, so a trot
    # (2 feet down at a time) still has a 4-foot polygon. 0.5 s ~ one trot cycle at 2 Hz.
    support_window_s: float = 0.5
    # GIA (eq. 7) from the "estimated" CoM acceleration: a first-order low-pass of Pinocchio's instantaneous
    # value with this time constant (0 = raw). The raw 500 Hz value carries foot-impact spikes and the
    # trot's sway, which on the Moon (g = 1.62) tilt the GIA by ~25 deg and swamp the terrain's effect: on
    # flat ground at 0.5 m/s gamma_bar has a median of 0.28 raw against 0.65 at 0.25 s, while 20 deg downhill
    # gives 0.07 (inclined planes, eval/NOTES.md). 0.25 s ~ half a trot cycle, and the base crosses
    # about one 0.1 m cell in that time, so the filter does not smear terrain across cells.
    com_acc_filter_s: float = 0.25
    # gamma_bar = clip(margin / margin_ref, 0, 1). 0.14 m = half the shorter side of the Go2's
    # home-pose foot rectangle (0.387 m x 0.284 m), so standing still on flat ground gives ~1.
    margin_ref: float = 0.14
    # None: the margin of the eq. 7 GIA over the fixed margin_ref. A GaitMarginReference (the policy's own flat-ground
    # margin per commanded motion, scout_env.mapping.gait_margin): over the margin the same motion keeps on
    # flat ground, so gamma_bar reads the terrain, not the manoeuvre. Samples must then carry the command.
    gait_margin: GaitMarginReference | None = None
    # Eq. 8 weights, equal like the paper's s0 = r0 choice (w_s + w_g = 1 is checked).
    w_s: float = 0.5
    w_g: float = 0.5
    # CoT over a sliding window (eq. 6 per window); below min distance CoT is undefined (NaN).
    cot_window_s: float = 2.0  # ~4 gait cycles: averages out the within-stride power swings
    cot_min_distance: float = 0.05  # m: half a cell; standing still makes CoT blow up
    # "absolute": eq. 6 as written (|tau*qdot|); "positive": max(tau*qdot, 0).
    cot_power: str = "absolute"
    # Beyond the paper: also credit each step's values to every map cell within this radius of the base, so what
    # one trail learns (a slip) covers the ground around it, not only the ~0.4 m band under the feet. 0 = the
    # paper's footprint cells only (eq. 15 over the base and stance-foot cells).
    spread_radius_m: float = 0.0

    def __post_init__(self):
        if abs(self.w_s + self.w_g - 1.0) > 1e-9 or self.w_s < 0 or self.w_g < 0:
            raise ValueError(f"w_s and w_g must be >= 0 with w_s + w_g = 1, got {self.w_s} + {self.w_g}")
        for name in ("slip_v_ref", "margin_ref", "support_window_s", "cot_window_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("eps_v", "eps_p", "cot_min_distance", "com_acc_filter_s", "spread_radius_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.cot_power not in ("absolute", "positive"):
            raise ValueError(f"cot_power must be 'absolute' or 'positive', got {self.cot_power!r}")
        if self.gait_margin is not None and not isinstance(self.gait_margin, GaitMarginReference):
            raise ValueError(f"gait_margin must be None or a GaitMarginReference, got {type(self.gait_margin).__name__}")


@dataclass(frozen=True)
class FusionConfig:
    """Exteroceptive-proprioceptive combination (eqs. 9-11)."""

    # Neutral T_p: nominal flat-ground walking has no slip and the GIA point halfway to the
    # polygon edge (gamma_bar = 0.5): T_p = 0.5 * 1 + 0.5 * 0.5 = 0.75.
    t_p0: float = 0.75
    # Risk-averse gains: bad experience lowers T_c more than good experience raises it.
    beta_plus: float = 0.25  # best case (T_p = 1) raises T_c by 0.0625
    beta_minus: float = 1.0  # worst case (T_p = 0) lowers T_c by 0.75

    def __post_init__(self):
        check_numbers(self, unit_interval=("t_p0",), non_negative=("beta_plus", "beta_minus"))


# RegistrationConfig's options that need another one on, in chain order: (option, the option it needs, why). One
# table for the three places that check it (RegistrationConfig, MissionConfig's pose_registration* fields, the
# command lines), so a new option is added once.
REGISTRATION_NEEDS = (
    ("estimate_yaw", "enabled", "the yaw is a fourth parameter of the registration"),
    ("estimate_gyro_bias", "estimate_yaw", "the bias is measured by the frames' yaw matches"),
    ("gyro_bias_blended_map_time", "estimate_gyro_bias", "it is how the bias estimate dates the ground"),
)
REGISTRATION_OPTIONS = ("enabled",) + tuple(option for option, _, _ in REGISTRATION_NEEDS)


def registration_needs_error(flags: dict, names: dict, owner: str = "", on: str = "") -> str | None:
    """Why a set of registration options cannot run (one is on without the one it needs; REGISTRATION_NEEDS),
    else None. `flags` maps RegistrationConfig option -> bool (a missing one is off); `names` maps it to the
    caller's name for it (a CLI flag, a MissionConfig field), `owner` prefixes the bad option's name and `on` follows
    both (e.g. "=True")."""
    for option, needed, why in REGISTRATION_NEEDS:
        if flags.get(option) and not flags.get(needed):
            return f"{owner}{names[option]}{on} needs {names[needed]}{on} ({why})"
    return None


@dataclass(frozen=True)
class RegistrationConfig:
    """Scan-to-map registration of each depth frame against the global elevation layer (beyond the paper,
    which maps with ground-truth poses; the remedy measured in the pose-noise ablation, eval/NOTES.md)."""

    enabled: bool = False
    # Gauss-Newton steps per frame: the per-frame error is a few cm (pose noise) plus mm of drift, well inside
    # one cell, where the bilinear surface is smooth; 6 reach < 1 mm on the analytic test surfaces.
    iterations: int = 6
    # Points are weighted by 1 / s^2 with s^2 = sigma(d)^2 (the depth-noise model, ElevationConfig.depth_noise)
    # + map_sigma_m^2: near points are mm-precise, the map they are matched to is not (its cells average a
    # 0.1 m footprint of frames with their own pose errors); 0.01 m, about the fused cells' spread on flat
    # ground in the mission runs.
    map_sigma_m: float = 0.01
    # Huber scale of the normalised residual r / s: 2 sigma, so rock edges and occlusion shadows seen from a
    # new angle do not drag the match.
    huber_k: float = 2.0
    # residuals beyond this get no weight at all (Huber alone still lets a fifth of the points on unseen rocks
    # drag the height by ~1 cm): above the largest true residual left by a 0.15 m correction on the 20-25 deg
    # ground the scout walks (0.15 * tan 25 deg = 0.07 m) plus the noise of a 4 m return (0.08 m)
    reject_m: float = 0.15
    # map cells a point is matched against need this many fused frames (a cell seen once is still noisy). Known
    # weakness: a cell fused from a few frames carries their own height errors, and where neighbouring cells were
    # first seen by different frames the map holds height steps, which the fit reads partly as a sideways shift.
    # With white frame jitter alone and the kinematic scout circling over the same ground, the correction wanders
    # to 0.5 m with 3 (mean mapped-pose error 0.23 m against 0.065 m as posed), not with 10 (< 0.1 m;
    # tests/test_registration.py). In the missions 3 is what was measured (eval/NOTES.md, session 25); 10 on two
    # of their seeds did no better (6: CoT 4.65 vs 2.28 exploring, 19: the same), so the default stays 3.
    min_count: int = 3
    min_points: int = 300  # ~10 % of a 64 x 48 frame on settled ground; fewer and the frame is mapped as posed
    # The horizontal offset is estimated only where the ground shows it: its predicted std, 1 / sqrt of the
    # smallest eigenvalue of the horizontal block of J^T W J (Schur complement of z; W = 1 / s^2), must be at
    # most this. On flat or one-way sloped ground (a sideways shift invisible) only the height is corrected.
    # 0.02 m: a fifth of a cell per frame, which the gain below averages down further.
    max_horizontal_std_m: float = 0.02
    # a frame whose match moves it farther than this is not trusted (a wrong basin) and is mapped as posed
    max_correction_m: float = 0.15
    # share of each frame's match taken into the persistent correction (the frame itself is mapped fully
    # corrected): white pose noise averages out, drift (mm per frame) is followed with a lag of a few frames
    gain: float = 0.3
    # Heading too (session 28): the frame's yaw about its base position, a fourth Gauss-Newton parameter. An
    # IMU's roll and pitch are observable from gravity, its yaw is not: a gyro bias drifts it
    # (PoseNoiseConfig.yaw_drift_rad_per_s). Off by default, so translation-only results stay as measured.
    estimate_yaw: bool = False
    # the yaw is estimated only where the frame's texture pins it: predicted std (as max_horizontal_std_m, from
    # the Schur complement of z) at most 0.01 rad, 5 cm of lever at the 5 m a frame's far points lie, in line
    # with max_horizontal_std_m; the gain averages it down. On the kinematic test route of
    # tests/test_registration.py at 0.5 deg/s of drift (session 28) a frame's yaw std was 0.004-0.011 rad: 0.005
    # matched 10 of 61 frames and left a mean heading error of 0.045 rad (0.052 unregistered), 0.01 matched 51
    # and left 0.019.
    max_yaw_std_rad: float = 0.01
    # a larger yaw match is not trusted (a wrong basin, or ground mapped under another heading): the frame gets
    # the translation-only fit. 0.05 rad (2.9 deg) moves a 5 m point 0.25 m, about max_correction_m; a gyro bias
    # of degrees per minute drifts ~1e-4 rad per 5 Hz frame. (Clamping such matches instead, session 28, let the
    # correction run away on RoI-A seed 20: frames matched at the clamp again and again, to 61 deg of error.)
    max_yaw_correction_rad: float = 0.05
    # share of each frame's yaw match taken into the persistent heading correction: a gyro bias moves the heading
    # ~1e-4 rad per frame, so a slow follower suffices and averages the frames' yaw scatter (~0.01 rad) down
    # further than the translation's gain; 0.1 follows a 1 deg/min drift with a lag of ~10 frames (2 s)
    yaw_gain: float = 0.1
    # share of a frame's own yaw match applied when that frame is fused (its translation match is applied in
    # full). 1 = the frame mapped at its matched heading. Session 30 (RoI-C seed 1, every frame logged): the
    # frames' yaw matches scatter by 0.5-2 deg against a predicted 0.2-0.3 deg, so a frame fused at its own match
    # turns the map under the scout by that scatter, and the next frame's match follows the turned map. Standing
    # still at the start of re-navigation, re-fusing the same ground at 5 Hz, the heading error went from 4.0 to
    # 8.7 deg in 10 s that way. 0 fuses the frame at the filtered heading: at 1 deg/min no RoI-C seed of 10 runs
    # away (heading error 2.4 vs 6.2 deg mean, 7.0 vs 20.4 max) and RoI-A's halves (1.0 vs 2.1 deg, 20 seeds).
    # Its cost is the heading gain's lag behind a fast bias (~2 s: 0.03 deg at 1 deg/min).
    frame_yaw_share: float = 0.0
    # Gyro-bias estimation (session 33, scout_env/mapping/heading_bias.py): each yaw match against ground of known
    # map time and heading correction is one observation of the bias, which is then subtracted from the gyro rate.
    # Off by default, so earlier results stay as measured; needs estimate_yaw.
    estimate_gyro_bias: bool = False
    # the prior's std: 3 deg/min (8.7e-4 rad/s), the largest bias the ablation simulates and the scale of an
    # uncalibrated MEMS gyro's run-to-run bias; the prior only matters before the first minute of matches
    gyro_bias_prior_std_rad_per_s: float = math.radians(3.0) / 60.0
    # a frame's yaw-match std as the bias sees it: its predicted std, but at least this. One frame's match scatters
    # by ~1 deg (session 30: 0.5-2 deg against a predicted 0.2-0.3), but the ~25 frames (5 s at 5 Hz) that see the
    # same ground share its map error, so they are worth ~one: 1 deg x sqrt(25) = 5 deg. (With 1 deg the estimate
    # grew ~25x over-confident: on RoI-C seed 10 at 3 deg/min it locked at -4.1 deg/min within 5 minutes, and
    # its gate then turned away the older ground that would have corrected it; session 33.)
    gyro_bias_match_std_rad: float = math.radians(5.0)
    # ground mapped less than this long ago says little of the bias (3 deg/min turns 1e-3 rad in 1 s, a tenth of
    # a match's scatter) and is the same few frames seen again: not used
    gyro_bias_min_age_s: float = 5.0
    # when a cell was mapped (and under which heading correction): the latest frame's time (False, session 33), or
    # the mean over the frames whose heights the local map blended into the height it merged (True, session 34: the
    # local map's eq. 1 keeps earlier frames' share, so the frame time makes old ground look younger than it is).
    # Off by default until measured on missions.
    gyro_bias_blended_map_time: bool = False

    def __post_init__(self):
        check_bools(self, "enabled", "estimate_yaw", "estimate_gyro_bias", "gyro_bias_blended_map_time")
        check_integers(self, {"iterations": 1, "min_count": 1, "min_points": 3})
        check_numbers(self, positive=("map_sigma_m", "huber_k", "reject_m", "max_horizontal_std_m", "max_correction_m",
                                      "max_yaw_std_rad", "max_yaw_correction_rad", "gyro_bias_prior_std_rad_per_s",
                                      "gyro_bias_match_std_rad"),
                      non_negative=("gyro_bias_min_age_s",),
                      unit_interval=("gain", "yaw_gain", "frame_yaw_share"))
        if self.gain == 0.0:
            raise ValueError("RegistrationConfig.gain=0.0: must be in (0, 1] (0 never corrects the pose)")
        if self.yaw_gain == 0.0:
            raise ValueError("RegistrationConfig.yaw_gain=0.0: must be in (0, 1] (0 never corrects the heading)")
        if why := registration_needs_error({name: getattr(self, name) for name in REGISTRATION_OPTIONS},
                                           {name: name for name in REGISTRATION_OPTIONS},
                                           owner="RegistrationConfig.", on="=True"):
            raise ValueError(why)

    def translation_only(self) -> "RegistrationConfig":
        """This config without the heading parameter and every option that needs it (REGISTRATION_NEEDS)."""
        return replace(self, **{name: False for name in REGISTRATION_OPTIONS[1:]})


@dataclass(frozen=True)
class MappingConfig:
    """All mapping parameters; nested per stage."""

    elevation: ElevationConfig = field(default_factory=ElevationConfig)
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    proprio: ProprioConfig = field(default_factory=ProprioConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)  # off: the paper's ground truth
    # Paper III-C: every layer of the global gridmap at 0.1 m.
    global_resolution: float = 0.1

    def __post_init__(self):
        check_numbers(self, positive=("global_resolution",))
