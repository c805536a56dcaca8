"""Argument checks of the training CLIs (train.locomotion, train.compare_backends, train.export): parsing only."""
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
EXPORTED = REPO / "policies" / "go2_moon.pt"  # the shipped TorchScript actor, not a training checkpoint
CKPT = REPO / "policies" / "ckpt" / "go2_moon_run2_it697.pt"


@pytest.mark.parametrize("name", ["go2_moon.pt", "go2_moon.onnx", "go2_moon.json"])
def test_load_checkpoint_names_files_that_are_not_checkpoints(name):
    from train.export import load_checkpoint
    with pytest.raises(ValueError) as e:
        load_checkpoint(REPO / "policies" / name)
    msg = str(e.value)
    assert msg.startswith(str(REPO / "policies" / name)) and "policies/ckpt/*.pt" in msg
    assert ("an exported policy" if name.endswith(".pt") else "not a train.locomotion checkpoint") in msg


def test_load_checkpoint_reads_a_training_checkpoint():
    from train.export import load_checkpoint
    assert "actor_state_dict" in load_checkpoint(CKPT)


def test_locomotion_resume_from_exported_policy_is_a_usage_error_before_out_exists(tmp_path, capsys):
    from train.locomotion import main
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as e:
        main(["--out", str(out), "--resume", str(EXPORTED), "--backend", "mujoco"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"--resume {EXPORTED}: an exported policy" in err and "policies/ckpt/*.pt" in err
    assert not out.exists()


def test_locomotion_resume_keeps_the_checkpoints_infos():
    from train.locomotion import parse_args
    args = parse_args(["--out", "unused", "--resume", str(CKPT)])
    assert args.resume_infos["iteration"] == 697  # main continues from these
    assert parse_args(["--out", "unused"]).resume_infos == {}


def test_locomotion_env_gravity_is_refused_for_gravity_flag(capsys):
    from train.locomotion import parse_args
    with pytest.raises(SystemExit) as e:
        parse_args(["--out", "unused", "--env", "gravity=3.71"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "gravity=3.71: use --gravity {moon,earth}" in err
    with pytest.raises(SystemExit):  # the list of allowed fields no longer offers it
        parse_args(["--out", "unused", "--env", "gravityy=1"])
    allowed = capsys.readouterr().err.split("one of ", 1)[1]
    assert "forward_command_prob" in allowed and "gravity" not in allowed.replace("gravityy", "")


def test_compare_backends_policy_exported_is_a_usage_error(capsys):
    from train.compare_backends import parse_args
    with pytest.raises(SystemExit) as e:
        parse_args(["--policy", str(CKPT), "--policy", str(EXPORTED)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"--policy {EXPORTED}: an exported policy" in err and "policies/ckpt/*.pt" in err


def test_compare_backends_keeps_loaded_checkpoints():
    from train.compare_backends import parse_args
    a = parse_args(["--policy", str(CKPT)])
    assert list(a.checkpoints) == [str(CKPT)] and "actor_state_dict" in a.checkpoints[str(CKPT)]


def test_compare_backends_help_explains_num_envs_and_seed(capsys):
    from train.compare_backends import parse_args
    with pytest.raises(SystemExit) as e:
        parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps help lines
    assert e.value.code == 0
    assert "--num-envs NUM_ENVS robots per backend" in out and "--seed SEED seed of both backends'" in out


def test_jax_cache_dir_is_the_checkouts_whatever_the_cwd(tmp_path, monkeypatch):
    from train.locomotion import _setup_jax_env, default_jax_cache_dir
    monkeypatch.chdir(tmp_path)
    for name in ("JAX_COMPILATION_CACHE_DIR", "JAX_PLATFORMS", "XLA_PYTHON_CLIENT_PREALLOCATE"):
        monkeypatch.delenv(name, raising=False)  # restored after the test
    assert default_jax_cache_dir() == REPO / ".ckpt" / "jax_cache"
    _setup_jax_env("cpu")
    import os
    assert os.environ["JAX_COMPILATION_CACHE_DIR"] == str(REPO / ".ckpt" / "jax_cache")


def test_jax_cache_dir_set_by_the_user_wins(tmp_path, monkeypatch):
    from train.locomotion import _setup_jax_env
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "mine"))
    for name in ("JAX_PLATFORMS", "XLA_PYTHON_CLIENT_PREALLOCATE"):
        monkeypatch.delenv(name, raising=False)
    _setup_jax_env("cpu")
    import os
    assert os.environ["JAX_COMPILATION_CACHE_DIR"] == str(tmp_path / "mine")
