"""CPU smoke test of the trainer: tiny batch, tiny terrain, 2 PPO iterations, then resume."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parent.parent
ENVS = 4  # as the other MJX tests: the same compiled step


def _train(out, *extra):
    env = dict(os.environ)  # conftest's shared JAX cache: the resume (and the other MJX tests) reuse the compile
    cmd = [sys.executable, "-m", "train.locomotion", "--device", "cpu", "--num-envs", str(ENVS), "--steps-per-env", "4",
           "--tiny-terrain", "--quiet", "--out", str(out), *extra]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1200, env=env)  # a hang guard, not a speed test: JAX compiles slowly on a loaded 2-core box
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("[train] {")][-1]
    return json.loads(line[len("[train] "):])


@pytest.mark.slow
@pytest.mark.xdist_group("mjx_compile")
def test_train_two_iterations_then_resume(tmp_path):
    s = _train(tmp_path, "--iterations", "2")
    assert s["iteration"] == 1 and s["iterations_this_run"] == 2 and s["env_steps_total"] == 2 * 4 * ENVS
    ck = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    infos = ck["infos"]
    assert ck["iter"] == 1 and len(infos["levels"]) == ENVS and infos["gravity"] == "moon"
    assert any(p.name.startswith("events.out.tfevents") for p in tmp_path.iterdir())
    assert ck["optimizer_state_dict"]["state"]  # PPO stepped the optimiser (not only the counters moved)
    actor1 = {k: v.clone() for k, v in ck["actor_state_dict"].items()}
    assert all(torch.isfinite(v).all() for v in actor1.values())
    s2 = _train(tmp_path, "--iterations", "3", "--resume", str(tmp_path / "model.pt"))
    assert s2["iteration"] == 2 and s2["iterations_this_run"] == 1
    assert s2["env_steps_total"] == 3 * 4 * ENVS
    actor2 = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")["actor_state_dict"]
    assert actor2.keys() == actor1.keys() and all(torch.isfinite(v).all() for v in actor2.values())
    assert any(not torch.equal(actor1[k], actor2[k]) for k in actor1)  # the resumed iteration updated the actor
    # ... starting from the saved one: one PPO update moves the weights by a few per cent, a fresh
    # initialisation (a resume that ignored the checkpoint) would differ by about their whole size
    # (the MLP here: 0.2 of 15 after one iteration), and the observation normaliser counts on from its samples
    mlp = [k for k in actor1 if k.startswith("mlp.")]
    moved = torch.linalg.vector_norm(torch.cat([(actor2[k] - actor1[k]).ravel() for k in mlp]))
    size = torch.linalg.vector_norm(torch.cat([actor1[k].ravel() for k in mlp]))
    assert mlp and moved < 0.1 * size, (float(moved), float(size))
    count = "obs_normalizer.count"
    assert count in actor1 and actor2[count] == actor1[count] + 4 * ENVS
