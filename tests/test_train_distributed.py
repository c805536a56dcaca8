"""CPU test of `train.locomotion --distributed`: 2 torchrun processes, gloo backend, tiny batch and terrain."""
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from train.distributed import MULTICAST_OFF, RANK_SEED_STRIDE, context_from_env, rank_seed, state_digest

REPO = Path(__file__).resolve().parent.parent
ENVS, STEPS, ITERS, WORLD = 4, 4, 2, 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_summaries(log_dir: Path) -> dict[int, dict]:
    out = {}
    for f in log_dir.rglob("stdout.log"):  # torchrun --redirects: one file per rank
        lines = [ln for ln in f.read_text().splitlines() if ln.startswith("[train] {")]
        if lines:
            s = json.loads(lines[-1][len("[train] "):])
            out[s["rank"]] = s
    return out


@pytest.mark.slow
@pytest.mark.xdist_group("mjx_compile")
def test_two_gloo_ranks_train_one_policy(tmp_path):
    out, logs = tmp_path / "out", tmp_path / "logs"
    env = {**os.environ, **MULTICAST_OFF, "OMP_NUM_THREADS": "1"}  # with conftest's shared JAX cache
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", str(WORLD),
           "--master_addr", "127.0.0.1", "--master_port", str(_free_port()), "--log-dir", str(logs),
           "--redirects", "3", "-m", "train.locomotion", "--distributed", "--device", "cpu",
           "--num-envs", str(ENVS), "--steps-per-env", str(STEPS), "--tiny-terrain", "--quiet",
           "--iterations", str(ITERS), "--out", str(out)]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1200, env=env)  # a hang guard, not a speed test
    err_tail = "".join(f.read_text()[-2000:] for f in logs.rglob("stderr.log"))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:] + err_tail

    s = _rank_summaries(logs)
    assert sorted(s) == [0, 1], s  # both ranks finished and reported
    for rank in (0, 1):
        assert s[rank]["world_size"] == WORLD and s[rank]["iteration"] == ITERS - 1
        assert s[rank]["env_steps_total"] == ITERS * STEPS * ENVS * WORLD
    # own envs per rank (different seeds), yet identical actors: gradients and normaliser moments were reduced
    assert s[0]["obs_sha256"] != s[1]["obs_sha256"]
    assert s[0]["actor_sha256"] == s[1]["actor_sha256"]

    # rank 0 alone wrote: one checkpoint (holding the trained actor), one events file named by rank 0's pid
    assert sorted(p.name for p in out.glob("*.pt")) == ["model.pt"]
    ck = torch.load(out / "model.pt", weights_only=False, map_location="cpu")
    assert ck["iter"] == ITERS - 1 and ck["infos"]["world_size"] == WORLD
    assert ck["infos"]["env_steps"] == ITERS * STEPS * ENVS * WORLD and len(ck["infos"]["levels"]) == ENVS
    assert state_digest(ck["actor_state_dict"]) == s[0]["actor_sha256"]
    assert ck["optimizer_state_dict"]["state"], "no optimiser step was taken"
    events = [p.name for p in out.iterdir() if p.name.startswith("events.out.tfevents")]
    assert len(events) == 1 and events[0].split(".")[-2] == str(s[0]["pid"]), events


def test_context_from_torchrun_variables():
    c = context_from_env("cpu", {"WORLD_SIZE": "2", "RANK": "1", "LOCAL_RANK": "1"})
    assert (c.backend, c.torch_device, c.rank, c.world_size, c.is_main) == ("gloo", "cpu", 1, 2, False)
    g = context_from_env("cuda", {"WORLD_SIZE": "4", "RANK": "2", "LOCAL_RANK": "2"})
    assert (g.backend, g.torch_device) == ("nccl", "cuda:2")
    with pytest.raises(RuntimeError, match="LOCAL_RANK"):
        context_from_env("cpu", {"WORLD_SIZE": "2", "RANK": "0"})
    with pytest.raises(ValueError, match="RANK=2"):
        context_from_env("cpu", {"WORLD_SIZE": "2", "RANK": "2", "LOCAL_RANK": "0"})
    with pytest.raises(ValueError, match="'tpu'"):
        context_from_env("tpu", {"WORLD_SIZE": "1", "RANK": "0", "LOCAL_RANK": "0"})


def test_rank_seed_and_digest():
    assert rank_seed(7, 0) == 7 and rank_seed(7, 3) == 7 + 3 * RANK_SEED_STRIDE
    # never equal to another rank's seed of a resumed segment (trainer offset 1000 * start iteration)
    assert len({rank_seed(1000 * it, r) for it in range(2000) for r in range(8)}) == 2000 * 8
    with pytest.raises(ValueError, match="rank -1"):
        rank_seed(0, -1)
    a = torch.nn.Linear(3, 2)
    b = torch.nn.Linear(3, 2)
    b.load_state_dict(a.state_dict())
    assert state_digest(a) == state_digest(b) == state_digest(a.state_dict())
    with torch.no_grad():
        b.weight[0, 0] += 1e-6
    assert state_digest(a) != state_digest(b)
