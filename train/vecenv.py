"""rsl-rl `VecEnv`s over the two training backends.

`MjxVecEnv`: JAX arrays <-> torch tensors through DLPack (zero-copy, same device).
`MujocoVecEnv`: numpy arrays of the C-MuJoCo backend <-> CPU torch tensors (`torch.from_numpy`).
"""
from __future__ import annotations

import time

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict


def to_torch(x) -> torch.Tensor:
    """Zero-copy view of a JAX array as a torch tensor (same device)."""
    return torch.from_dlpack(x)


def to_jax(t: torch.Tensor):
    """Zero-copy view of a torch tensor as a JAX array (same device)."""
    import jax.numpy as jnp
    return jnp.from_dlpack(t.detach().contiguous())


class MjxVecEnv(VecEnv):
    """Wraps `train.mjx_env.MjxLocomotionEnv` for `rsl_rl.runners.OnPolicyRunner` (auto-resetting, time-out aware)."""

    def __init__(self, env, device: str, seed: int = 0, levels=None):
        import jax
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = 12
        self.max_episode_length = env.episode_steps
        self.device = torch.device(device)
        self.cfg = env.cfg.to_dict()
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.state = env.reset(jax.random.PRNGKey(seed), levels=levels)
        obs, priv = env.observe(self.state)
        self._obs = self._wrap(obs, priv)
        self.env_steps = 0       # control steps summed over envs since construction
        self.step_seconds = 0.0  # wall time spent inside env stepping (synchronised)

    def _wrap(self, obs, priv) -> TensorDict:
        # clone: the views must not alias buffers JAX may reuse for the next step
        return TensorDict({"policy": to_torch(obs).clone(), "privileged": to_torch(priv).clone()},
                          batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor):
        t0 = time.perf_counter()
        self.state, out = self.env.step(self.state, to_jax(actions.float()))
        self._obs = self._wrap(out.obs, out.privileged)
        rewards = to_torch(out.reward).clone()
        dones = to_torch(out.done).clone()
        extras = {"time_outs": to_torch(out.time_out).clone(),
                  "log": {k: to_torch(v).clone() for k, v in out.log.items()}}
        self.episode_length_buf = to_torch(self.state.step).long()
        self.step_seconds += time.perf_counter() - t0
        self.env_steps += self.num_envs
        return self._obs, rewards, dones, extras

    def levels(self) -> np.ndarray:
        """Current curriculum level of every env (saved with checkpoints)."""
        return np.asarray(self.state.level)

    @property
    def physics_steps(self) -> int:
        return self.env_steps * self.env.cfg.env.n_substeps


class MujocoVecEnv(VecEnv):
    """Wraps `train.mujoco_env.MujocoLocomotionEnv` (numpy, CPU) for `rsl_rl.runners.OnPolicyRunner`."""

    def __init__(self, env, levels=None):
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = 12
        self.max_episode_length = env.episode_steps
        self.device = torch.device("cpu")
        self.cfg = env.cfg.to_dict()
        if levels is not None:
            env.reset(levels=levels)
        self.episode_length_buf = torch.from_numpy(env.step_count.astype(np.int64))
        self._obs = self._wrap(*env.observe())
        self.env_steps = 0
        self.step_seconds = 0.0

    def _wrap(self, obs, priv) -> TensorDict:
        return TensorDict({"policy": torch.from_numpy(obs), "privileged": torch.from_numpy(priv)},
                          batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor):
        t0 = time.perf_counter()
        out = self.env.step(actions.detach().cpu().numpy())
        self._obs = self._wrap(out.obs, out.privileged)
        extras = {"time_outs": torch.from_numpy(out.time_out),
                  "log": {k: torch.tensor(v) for k, v in out.log.items()}}
        self.episode_length_buf = torch.from_numpy(self.env.step_count.astype(np.int64))
        self.step_seconds += time.perf_counter() - t0
        self.env_steps += self.num_envs
        return self._obs, torch.from_numpy(out.reward), torch.from_numpy(out.done), extras

    def levels(self) -> np.ndarray:
        return np.asarray(self.env.level)

    @property
    def physics_steps(self) -> int:
        return self.env_steps * self.env.cfg.env.n_substeps
