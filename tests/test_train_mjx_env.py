"""MJX training env on the CPU: the first step of an episode has no stale foot velocity."""
import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.mark.slow
def test_first_step_after_reset_has_no_foot_velocity_artefact():
    import jax
    import jax.numpy as jnp

    from train.config import TINY_TERRAIN, TrainConfig
    from train.mjx_env import MjxLocomotionEnv

    cfg = dataclasses.replace(TrainConfig(), terrain=TINY_TERRAIN)
    env = MjxLocomotionEnv(cfg, 4, seed=0)
    st = env.reset(jax.random.PRNGKey(0))
    assert bool(jnp.all(st.fresh))
    zero = jnp.zeros((4, 12))
    clearance = []
    for _ in range(3):
        st, out = env.step(st, zero)
        clearance.append(float(out.log["Reward/feet_clearance"]))
        assert np.isfinite(float(out.log["Reward/feet_slip"]))
        assert not bool(jnp.any(st.fresh & ~out.done))  # only a reset marks a step fresh
    # the swing-foot clearance term scales with foot speed: 0 on the first step (no velocity yet); before the
    # fix the feet were differenced against site_xpos = 0 (metres in 20 ms; -0.069 here, -68 per step for
    # feet_slip on the full terrain), while the next steps see the settling feet's true millimetres
    assert abs(clearance[0]) < 1e-5 and all(-0.02 < c < -1e-4 for c in clearance[1:]), clearance
