"""MJX training env on the CPU: the first step of an episode has no stale foot velocity; step compiles once."""
import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import dataclasses  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.mark.slow
@pytest.mark.xdist_group("mjx_compile")
def test_first_step_after_reset_has_no_foot_velocity_artefact():
    import jax
    import jax.numpy as jnp

    from train.config import TINY_TERRAIN, TrainConfig
    from train.mjx_env import MjxLocomotionEnv

    # with the body-clearance probes on at a level that never ends a standing episode: they run inside the jitted
    # step (tests/test_train_mujoco_env.py checks that they end one, on the shared task.has_fallen)
    cfg = dataclasses.replace(TrainConfig(), terrain=TINY_TERRAIN,
                              env=dataclasses.replace(TrainConfig().env, body_fall_clearance=-0.1))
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
        assert 0.1 < float(out.log["Metrics/body_clearance"]) < 0.3  # the trunk's underside over the tiles
    # the state from reset is committed to the model's device like a stepped one, so _step_batch compiled once
    # (twice before: ~50 s more per trainer start on this CPU, and on the GPU)
    assert env._step_jit._cache_size() == 1
    # the swing-foot clearance term scales with foot speed: 0 on the first step (no velocity yet); before the
    # fix the feet were differenced against site_xpos = 0 (metres in 20 ms; -0.069 here, -68 per step for
    # feet_slip on the full terrain), while the next steps see the settling feet's true millimetres
    assert abs(clearance[0]) < 1e-5 and all(-0.02 < c < -1e-4 for c in clearance[1:]), clearance


def test_compare_backends_rejects_bad_arguments(capsys, tmp_path):
    from train.compare_backends import parse_args
    ck = str(Path(__file__).resolve().parent.parent / "policies" / "ckpt" / "go2_moon_run2_it697.pt")
    for argv, msg in (([
            "--policy", str(tmp_path / "none.pt")], "--policy " + str(tmp_path / "none.pt") + ": no such checkpoint"),
            (["--policy", ck, "--num-envs", "0"], "--num-envs 0: must be >= 1"),
            (["--policy", ck, "--steps", "-5"], "--steps -5: must be >= 1")):
        with pytest.raises(SystemExit) as e:
            parse_args(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
