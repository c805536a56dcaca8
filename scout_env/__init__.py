"""scout-env: terrain-aware autonomous exploration with a quadruped scout on the Moon.

`import scout_env` registers `scout_env/ScoutLocomotion-v0` and `scout_env/ScoutExplore-v0`.
Heavy modules (torch, JAX, Pinocchio) load only when an environment or trainer needs them.
"""
import gymnasium as gym

__version__ = "0.1.0"

gym.register(id="scout_env/ScoutLocomotion-v0", entry_point="scout_env.envs.locomotion:ScoutLocomotionEnv",
             max_episode_steps=1500)  # 30 s at 50 Hz
gym.register(id="scout_env/ScoutExplore-v0", entry_point="scout_env.envs.explore:ScoutExploreEnv",
             # the env ends its own episodes (no valid frontier, coverage goal, fall; truncated at the 1200 s
             # budget); RoI-C takes ~270 targets. This cap only stops an agent that keeps picking masked
             # candidates (0 s each), which would otherwise never reach the budget.
             max_episode_steps=2000)
