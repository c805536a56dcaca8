"""Training recipe of the locomotion policy: every open parameter, with why it has its value.

Sources of facts reused here: MuJoCo Playground's Go1 joystick task (ctrl 50 Hz on 4 ms physics,
Kp 35 / Kd 0.5 for the Go2 variant, tracking sigma 0.25, torque / action-rate / energy weights,
observation-noise scales) and legged_gym (terrain curriculum, PPO settings, air-time reward,
positive-only reward clipping, action scale 0.25).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

from scout_env.locomotion import spec
from scout_env.validation import check_numbers
from train.terrain_tiles import CurriculumTerrainConfig

GRAVITY = {"moon": 1.62, "earth": 9.81}  # m/s^2 (paper III-A: lunar gravity)


@dataclass(frozen=True)
class EnvConfig:
    gravity: float = 1.62            # m/s^2; lunar by default
    ctrl_dt: float = 0.02            # s; 50 Hz policy (issue #3)
    n_substeps: int = 5              # physics dt 0.004 s in assets/go2.xml
    episode_s: float = 20.0          # s; legged_gym / Playground episode length
    command_resample_s: float = 5.0  # s between command draws inside an episode
    zero_command_prob: float = 0.15  # share of all-zero commands: the policy must learn to stand (brief 10-20 %)
    # share of turn-in-place commands (vx = vy = 0, wz from its range). The box draw rarely gives one
    # (|v_xy| < 0.1 m/s: ~3 %), and the run-2 policy turns 0.02 rad/s on a 0.3 rad/s in-place command and
    # 0.25 on 0.5 (eval.slope_envelope), while the navigator turns the scout in place before many legs.
    # Recipe 3 (default); 0 in recipes 1 and 2.
    turn_in_place_prob: float = 0.15
    # share of forward-arc commands (vy = 0, vx in [0, forward_vx_max], wz from its range): what the mission's
    # pure pursuit sends (no sideways or backward walking, v_max 0.6 m/s, tight arcs at low speed). 0 in every
    # recipe so far; a continuation can weight training towards the mission (`--env forward_command_prob=0.5`).
    forward_command_prob: float = 0.0
    forward_vx_max: float = 0.6      # m/s; NavigationConfig.v_max, the issues' v_max <= 0.6 m/s
    small_command: float = spec.COMMAND_AT_REST  # 0.05: |v| (m/s), |wz| (rad/s) below which an axis counts as zero
    fall_height: float = 0.12        # m base clearance: stands in for trunk-ground contact (the trunk does not collide in MJX)
    fall_tilt_deg: float = 60.0      # base tilt; same as ScoutLocomotion-v0's fall test
    # m; a fall also when the trunk or the head comes closer than this to the ground (task.body_clearance, probes
    # over the heightfield): ScoutLocomotion-v0 counts trunk / head contact a fall, and 15 of run 4's 23 falls on
    # navigation commands were such contacts, most beside 0.14-0.36 m rocks the trunk passes through in MJX.
    # None = off, as every recipe and runs 1-4 trained (a continuation sets it: --env body_fall_clearance=0.01; on
    # six of run 4's contact falls replayed in CPU MuJoCo the probes read <= 0.0099 m, train/NOTES session 37).
    body_fall_clearance: float | None = None
    # append spec's "height_scan" (the ground under a 10 x 7 grid around the base) to the actor observation, so the
    # policy sees rocks before its shanks meet them (a 0.15 m rock stops run 4 head-on). False in runs 1-4; a run 4
    # checkpoint resumes with it (train.widen: zero weights on the new inputs, so it starts as run 4 acts).
    height_scan: bool = False
    spawn_clearance: float = 0.03    # m feet above the highest ground under the footprint at reset
    spawn_jitter: float = 0.4        # m random offset of the spawn point from the tile centre
    contact_distance: float = 0.005  # m; a foot sphere closer than this to the ground counts as in contact
    # geoms that touch the hfield in training (MJX speed: the rest pass through it; falls end episodes).
    # Feet and shank capsules: in CPU MuJoCo the shanks hit 0.15 m rocks, so the policy must feel them too.
    # `--recipe 1` (FEET_CONTACT, no clearance term) is the run-1 recipe (faster; the shanks pass through rocks).
    ground_contact_geoms: tuple[str, ...] = ("FL_foot", "FR_foot", "RL_foot", "RR_foot",
                                             "FL_calf", "FR_calf", "RL_calf", "RR_calf")

    def __post_init__(self):
        shares = ("zero_command_prob", "turn_in_place_prob", "forward_command_prob")
        check_numbers(self, unit_interval=shares, positive=("forward_vx_max",))
        total = sum(getattr(self, name) for name in shares)
        if total > 1.0 + 1e-9:  # 0.34 + 0.56 + 0.1 is 1.0000000000000002 in floats
            raise ValueError(f"EnvConfig {' + '.join(shares)} = {total!r}: must be <= 1")
        c = self.body_fall_clearance
        if c is not None and not (isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                                  and -0.1 <= c <= 0.3):
            raise ValueError(f"EnvConfig.body_fall_clearance={c!r}: must be None (off) or a clearance in "
                             f"[-0.1, 0.3] m (the trunk's underside rides ~0.2 m over the ground standing)")
        vx_high = float(spec.COMMAND_HIGH[0])
        if self.forward_vx_max > vx_high + 1e-6:
            raise ValueError(f"EnvConfig.forward_vx_max={self.forward_vx_max!r}: must be <= {vx_high:g} m/s, the "
                             "command box's vx limit (ScoutLocomotion-v0 refuses faster commands)")


@dataclass(frozen=True)
class RewardConfig:
    tracking_sigma: float = 0.25     # Playground / legged_gym exp kernel width (m/s)^2 and (rad/s)^2
    base_height_target: float = 0.27  # m above the ground under the base: the home pose of assets/go2.xml
    air_time_target: float = 0.4     # s; legged_gym rewards swings longer than 0.5 s on Earth, shorter steps on slopes
    # swing-foot clearance: foot-site (sphere centre, 0.022 m above the sole) height over the ground under it.
    # Playground's Go1 swing target is 0.1 m; one-sided here so that higher swings over rocks cost nothing.
    feet_clearance_target: float = 0.10
    # weights (multiplied by ctrl_dt, summed, clipped at 0 like legged_gym's only_positive_rewards)
    tracking_lin_vel: float = 1.5
    tracking_ang_vel: float = 0.75
    lin_vel_z: float = -2.0          # legged_gym
    ang_vel_xy: float = -0.05        # legged_gym / Playground
    orientation: float = -2.0        # mild: on 20 deg slopes the trunk should follow the ground a little
    base_height: float = -10.0
    torques: float = -2e-4           # Playground
    energy: float = -2e-3            # sum |tau qdot|: twice Playground's weight, CoT matters here
    action_rate: float = -0.01       # Playground / legged_gym
    joint_acc: float = -2.5e-7       # legged_gym
    feet_air_time: float = 0.5
    feet_slip: float = -0.1          # Playground
    feet_clearance: float = -2.0     # Playground's weight on |h - target| sqrt|v_xy|; run-1 policies had none
    stand_still: float = -0.5        # pose deviation under a zero command
    pose: float = -0.05              # weak pull towards the home pose at all times
    termination: float = -1.0        # added after clipping, not dt-scaled: one-off penalty for a fall

    def __post_init__(self):
        positive = ("tracking_sigma", "base_height_target")  # exp(-e^2 / sigma): sigma 0 gives NaN rewards
        non_negative = ("air_time_target", "feet_clearance_target")
        check_numbers(self, positive=positive, non_negative=non_negative,
                      finite=[f.name for f in fields(self) if f.name not in positive + non_negative])


@dataclass(frozen=True)
class RandomizationConfig:
    friction: tuple[float, float] = (0.4, 1.2)    # Coulomb mu of feet and ground (regolith ~0.6-0.8 plus margin)
    mass_scale: tuple[float, float] = (0.9, 1.1)  # every link mass
    payload: tuple[float, float] = (-0.5, 2.0)    # kg added to the trunk (scout sensors / battery)
    com_offset: float = 0.03                      # m, trunk CoM shift (uniform +- in x, y; half in z)
    kp_scale: tuple[float, float] = (0.85, 1.15)  # motor strength: position-servo gain
    kd_scale: tuple[float, float] = (0.8, 1.2)    # servo damping
    push_interval_s: tuple[float, float] = (4.0, 8.0)  # s between pushes
    push_velocity: float = 0.4                    # m/s max planar velocity kick (lower than Earth's 1 m/s)
    # observation noise (uniform +- scale), Playground Go1 values; applied to the unscaled quantity
    noise_lin_vel: float = 0.1
    noise_ang_vel: float = 0.2
    noise_gravity: float = 0.05
    noise_joint_pos: float = 0.03
    noise_joint_vel: float = 1.5
    # m on each height-scan point (EnvConfig.height_scan): half legged_gym's 0.1 m, as a 0.15 m rock is the scale
    # that matters here and the CPU runner reads the scan from the true terrain
    noise_height_scan: float = 0.05


@dataclass(frozen=True)
class CurriculumConfig:
    max_init_level: int = 3          # envs start on levels 0..this (legged_gym: 5 of 10)
    promote_score: float = 0.7       # mean lin-vel tracking kernel over a survived episode to move up
    demote_score: float = 0.4        # ... below this (or a fall) to move down


@dataclass(frozen=True)
class PPOConfig:
    num_steps_per_env: int = 24      # legged_gym
    hidden_dims: tuple[int, ...] = (512, 256, 128)  # legged_gym actor / critic
    activation: str = "elu"
    init_std: float = 1.0
    learning_rate: float = 1e-3
    schedule: str = "adaptive"
    desired_kl: float = 0.01
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    entropy_coef: float = 0.01
    value_loss_coef: float = 1.0
    max_grad_norm: float = 1.0


@dataclass(frozen=True)
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    terrain: CurriculumTerrainConfig = field(default_factory=CurriculumTerrainConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def to_dict(self) -> dict:
        return asdict(self)


# Penalty warm-up for a run from scratch (`--penalty-scale`, first stage only). With the full penalty weights a
# fresh policy's clipped step reward is ~0 everywhere: no gradient reaches the actor, the entropy bonus alone widens
# its std, and the run can stay on that plateau (two of three recipe-2 runs from scratch did, session 31). With the
# penalties at a quarter the tracking terms outweigh them from the first iteration; 150 iterations take the training
# err_v to ~0.14 m/s, then the run resumes with the full weights.
PENALTY_WARMUP_SCALE = 0.25
PENALTY_WARMUP_ITERATIONS = 150


def scale_penalties(reward: RewardConfig, scale: float) -> RewardConfig:
    """`reward` with every negative per-step weight times `scale`; the positive terms and the one-off fall penalty
    (`termination`, added after the clipping) unchanged."""
    if not (math.isfinite(scale) and 0.0 < scale <= 1.0):
        raise ValueError(f"penalty scale {scale}: must be in (0, 1] (1 = the recipe's weights)")
    targets = {"tracking_sigma", "base_height_target", "air_time_target", "feet_clearance_target", "termination"}
    return replace(reward, **{f.name: getattr(reward, f.name) * scale for f in fields(reward)
                              if f.name not in targets and getattr(reward, f.name) < 0})


FEET_CONTACT = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")  # run-1 recipe: only the feet touch the ground
# recipe 3 (default) also walls its top-level craters at 35 deg: the exploration falls are on 26-32 deg
# crater walls (eval/NOTES.md) and 35 deg planes topple the run-2 policy (eval.slope_envelope)
RECIPE2_CRATER_WALL_DEG = 30.0

# A few-second terrain for CPU smoke tests: 2 x 2 tiles of 2 m at 0.1 m.
TINY_TERRAIN = CurriculumTerrainConfig(levels=2, columns=2, tile_size=2.0, resolution=0.1, border=1.0,
                                       crater_radius=0.8, column_types=("rocks", "pyramid"))


def rsl_rl_train_cfg(ppo: PPOConfig, run_name: str = "") -> dict:
    """rsl-rl-lib >= 4 runner config (actor / critic / algorithm / obs_groups)."""
    mlp = dict(hidden_dims=list(ppo.hidden_dims), activation=ppo.activation, obs_normalization=True)
    return {
        "num_steps_per_env": ppo.num_steps_per_env,
        "save_interval": 10 ** 9,  # the trainer saves its own checkpoints (with curriculum state)
        "run_name": run_name,
        "logger": "tensorboard",
        "obs_groups": {"actor": ["policy"], "critic": ["policy", "privileged"]},
        "actor": {"class_name": "rsl_rl.models.MLPModel", **mlp,
                  "distribution_cfg": {"class_name": "rsl_rl.modules.distribution.GaussianDistribution",
                                       "init_std": ppo.init_std, "std_type": "scalar"}},
        "critic": {"class_name": "rsl_rl.models.MLPModel", **mlp},
        "algorithm": {
            "class_name": "rsl_rl.algorithms.PPO",
            "learning_rate": ppo.learning_rate, "schedule": ppo.schedule, "desired_kl": ppo.desired_kl,
            "num_learning_epochs": ppo.num_learning_epochs, "num_mini_batches": ppo.num_mini_batches,
            "clip_param": ppo.clip_param, "gamma": ppo.gamma, "lam": ppo.lam,
            "entropy_coef": ppo.entropy_coef, "value_loss_coef": ppo.value_loss_coef,
            "max_grad_norm": ppo.max_grad_norm, "use_clipped_value_loss": True,
        },
    }
