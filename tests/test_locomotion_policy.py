"""CPU controllers: stance hold, size checks, normaliser folding, shipped policy sanity."""
import json

import mujoco
import numpy as np
import pytest
import torch

from scout_env.locomotion import spec
from scout_env.locomotion.policy import (POLICY_DIR, PolicySizeError, StanceController, check_sizes, load_policy)
from scout_env.scene import build_model
from train.export import actor_from_checkpoint, fold_normalizer


def _home(m):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[2] = 0.29
    mujoco.mj_forward(m, d)
    return d


def _run(m, d, ctrl, cmd, seconds):
    ctrl.reset(m, d)
    for _ in range(int(seconds / 0.02)):
        d.ctrl[:] = ctrl.compute(m, d, np.asarray(cmd, float))
        for _ in range(5):
            mujoco.mj_step(m, d)


def test_stance_controller_holds_pose_on_flat_ground():
    m = build_model(None, "moon")
    d = _home(m)
    _run(m, d, StanceController(), [0.0, 0.0, 0.0], 3.0)
    assert np.max(np.abs(d.qpos[7:] - spec.DEFAULT_POSE)) < 0.1
    assert np.hypot(*d.qpos[:2]) < 0.02
    assert d.qpos[2] > 0.2  # still standing


def test_size_mismatch_names_both_sizes(tmp_path):
    with pytest.raises(PolicySizeError, match=r"45 observations.*OBS_DIM=48"):
        check_sizes(45, 12)
    bad = torch.nn.Sequential(torch.nn.Linear(45, 8), torch.nn.ELU(), torch.nn.Linear(8, 12))
    p = tmp_path / "bad.pt"
    torch.jit.script(bad).save(str(p))
    with pytest.raises(PolicySizeError, match=r"45 observations and returns 12 actions"):
        load_policy(p)
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing.pt")


def test_fold_normalizer_is_exact():
    g = torch.Generator().manual_seed(0)
    W, b = torch.randn(7, 5, generator=g), torch.randn(7, generator=g)
    mean, std = torch.randn(5, generator=g), torch.rand(5, generator=g) + 0.1
    x = torch.randn(9, 5, generator=g)
    ref = ((x - mean) / (std + 1e-2)) @ W.T + b
    w2, b2 = fold_normalizer(W, b, mean, std)
    torch.testing.assert_close(x @ w2.T + b2, ref, rtol=1e-5, atol=1e-5)


def test_actor_from_rsl_rl_checkpoint_matches_rsl_rl_model():
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict
    obs = TensorDict({"policy": torch.randn(64, spec.OBS_DIM) * 3 + 1}, batch_size=[64])
    model = MLPModel(obs, {"actor": ["policy"]}, "actor", 12, hidden_dims=[32, 16], obs_normalization=True,
                     distribution_cfg={"class_name": "rsl_rl.modules.distribution.GaussianDistribution"})
    model.train()
    model.update_normalization(obs)
    model.eval()
    ckpt = {"actor_state_dict": model.state_dict(), "infos": {"config": {"ppo": {"activation": "elu"}}}}
    actor = actor_from_checkpoint(ckpt)
    torch.testing.assert_close(actor(obs["policy"]), model(obs), rtol=1e-4, atol=1e-5)


@pytest.mark.skipif(not (POLICY_DIR / "go2_moon.pt").is_file(), reason="no shipped lunar policy")
def test_shipped_policy_stands_on_zero_command_and_walks():
    ctrl = load_policy()
    assert ctrl.card.get("obs_dim") == spec.OBS_DIM
    m = build_model(None, "moon")
    d = _home(m)
    _run(m, d, ctrl, [0.0, 0.0, 0.0], 4.0)
    assert np.hypot(*d.qpos[:2]) < 0.15, "drifts on a zero command"
    assert d.qpos[2] > 0.18
    d = _home(m)
    _run(m, d, ctrl, [0.5, 0.0, 0.0], 6.0)
    assert d.qpos[0] > 1.5, f"walked only {d.qpos[0]:.2f} m in 6 s at 0.5 m/s"


@pytest.mark.skipif(not (POLICY_DIR / "go2_moon.onnx").is_file(), reason="no shipped ONNX policy")
def test_onnx_matches_torchscript():
    ort = pytest.importorskip("onnxruntime")
    ctrl = load_policy()
    x = np.random.default_rng(0).normal(size=(4, spec.OBS_DIM)).astype(np.float32)
    sess = ort.InferenceSession(str(POLICY_DIR / "go2_moon.onnx"))
    y = sess.run(None, {"obs": x})[0]
    ref = ctrl.actor(torch.from_numpy(x)).detach().numpy()
    np.testing.assert_allclose(y, ref, rtol=1e-4, atol=1e-5)
    card = json.loads((POLICY_DIR / "go2_moon.json").read_text())
    assert card["act_dim"] == 12 and card["obs_dim"] == spec.OBS_DIM


def test_observation_one_matches_spec_observation():
    from scout_env.locomotion.policy import observation_one
    rng = np.random.default_rng(0)
    for _ in range(200):
        qpos, qvel = rng.normal(size=19), rng.normal(size=18) * 3
        quat = rng.normal(size=4)
        qpos[3:7] = quat / np.linalg.norm(quat)
        cmd, last = rng.normal(size=3), rng.normal(size=12).astype(np.float32)
        ref = spec.observation(qpos.astype(np.float32), qvel.astype(np.float32), cmd.astype(np.float32), last, np)
        np.testing.assert_allclose(observation_one(qpos, qvel, cmd, last), ref, rtol=1e-6, atol=1e-5)


@pytest.mark.skipif(not (POLICY_DIR / "go2_moon.pt").is_file(), reason="no shipped lunar policy")
def test_numpy_backend_matches_torch():
    ctrl, ref = load_policy(backend="numpy"), load_policy(backend="torch")
    assert (ctrl.backend, ref.backend) == ("numpy", "torch")
    x = np.random.default_rng(1).normal(scale=2.0, size=(32, spec.OBS_DIM)).astype(np.float32)
    with torch.inference_mode():
        # float32 sums in another order: the error grows with the output (run 4 reaches |a| ~ 16 here)
        np.testing.assert_allclose(ctrl._forward(x), ref.actor(torch.from_numpy(x)).numpy(), rtol=1e-6, atol=1e-5)
    m = build_model(None, "moon")
    d = _home(m)
    ctrl.reset(m, d)
    ref.reset(m, d)
    cmd = np.array([0.4, 0.1, -0.2])
    np.testing.assert_allclose(ctrl.compute(m, d, cmd), ref.compute(m, d, cmd), rtol=0, atol=1e-5)


def test_numpy_backend_converts_activations_and_refuses_other_modules():
    from scout_env.locomotion.policy import NumpyActor, PolicyController
    net = torch.nn.Sequential(torch.nn.Linear(spec.OBS_DIM, 16), torch.nn.ELU(0.5), torch.nn.Linear(16, 8),
                              torch.nn.Tanh(), torch.nn.Linear(8, 8), torch.nn.ReLU(), torch.nn.Linear(8, 12))
    ctrl = PolicyController(torch.jit.script(net), backend="numpy")  # checked against torch to 1e-5 inside
    assert ctrl.backend == "numpy"
    odd = torch.nn.Sequential(torch.nn.Linear(spec.OBS_DIM, 12), torch.nn.LayerNorm(12))
    assert NumpyActor.from_torch(odd) is None
    assert PolicyController(odd).backend == "torch"  # auto falls back
    with pytest.raises(ValueError, match="not a Linear/activation Sequential"):
        PolicyController(odd, backend="numpy")


def test_export_writes_three_files_named_by_the_stem_and_reproduces_the_shipped_actor(tmp_path, capsys):
    from train.export import main as export_main
    stem = tmp_path / "go2_moon.run4"  # a dot in the stem must not be eaten as a suffix
    assert export_main([str(POLICY_DIR / "ckpt" / "go2_moon_run4_it2357.pt"), "--out", str(stem)]) == 0
    for ext in (".pt", ".onnx", ".json"):
        assert (tmp_path / f"go2_moon.run4{ext}").is_file()
    assert not (tmp_path / "go2_moon.pt").exists()
    assert "go2_moon.run4.pt" in capsys.readouterr().out
    mine, shipped = load_policy(tmp_path / "go2_moon.run4.pt"), load_policy()
    assert mine.card["iteration"] == shipped.card["iteration"]
    obs = torch.randn(16, spec.OBS_DIM)
    with torch.no_grad():
        torch.testing.assert_close(mine.actor(obs), shipped.actor(obs))


@pytest.mark.parametrize("bad", ["exported", "missing", "metrics"])
def test_export_rejects_bad_inputs(bad, tmp_path, capsys):
    from train.export import main as export_main
    ckpt = str(POLICY_DIR / "ckpt" / "go2_moon_run2_it697.pt")
    argv = {"exported": [str(POLICY_DIR / "go2_moon.pt")], "missing": [str(tmp_path / "none.pt")],
            "metrics": [ckpt, "--metrics", str(tmp_path / "none.json")]}[bad]
    with pytest.raises(SystemExit):
        export_main(argv + ["--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert ("an exported policy cannot be exported again" if bad == "exported" else "no such file") in err


def test_load_policy_checks_the_trained_gravity_and_the_file_kind():
    with pytest.raises(ValueError, match="trained for gravity='earth' but gravity='moon'"):
        load_policy(POLICY_DIR / "go2_earth.pt", gravity="moon")
    with pytest.raises(ValueError, match="trained for gravity='moon' but gravity='earth'"):
        load_policy(POLICY_DIR / "ckpt" / "go2_moon_run2_it697.pt", gravity="earth")
    assert load_policy(POLICY_DIR / "go2_earth.pt", gravity=None).card["gravity"] == "earth"  # on purpose
    with pytest.raises(ValueError, match="gravity='mars'"):
        load_policy(POLICY_DIR / "go2_moon.pt", gravity="mars")
    for other in ("go2_moon.onnx", "go2_moon.json"):
        with pytest.raises(ValueError, match="neither a TorchScript actor nor a train.locomotion checkpoint"):
            load_policy(POLICY_DIR / other)
    with pytest.raises(ValueError, match=r"is a folder; give a \.pt file in it \(go2_earth\.pt, go2_moon\.pt"):
        load_policy(POLICY_DIR)


def test_shipped_policy_is_picked_by_gravity_magnitude():
    from scout_env.locomotion.policy import shipped_policy_for
    assert (shipped_policy_for(1.62), shipped_policy_for(9.81), shipped_policy_for(9.8)) == ("moon", "earth", "earth")
    with pytest.raises(ValueError, match=r"3.7 m/s\^2 matches no shipped policy.*load_policy\(PATH, gravity=None\)"):
        shipped_policy_for(3.7)
    with pytest.raises(ValueError, match="5.5 m/s\\^2 matches no shipped policy"):
        shipped_policy_for(5.5)


def test_the_numpy_actor_check_catches_a_conversion_that_drops_a_bias():
    from scout_env.locomotion.policy import NumpyActor, check_numpy_actor
    torch.manual_seed(0)
    actor = torch.nn.Sequential(torch.nn.Linear(spec.OBS_DIM, 64), torch.nn.ELU(), torch.nn.Linear(64, 12))
    good = NumpyActor.from_torch(actor)
    assert good is not None and check_numpy_actor(actor, good) < 1e-5
    w, b = good.layers[-1]
    broken = NumpyActor([*good.layers[:-1], (w, np.zeros_like(b))])
    with pytest.raises(RuntimeError, match="numpy actor differs"):
        check_numpy_actor(actor, broken)
