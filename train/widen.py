"""Resume a checkpoint on a wider observation: new inputs enter with zero weights (net surgery).

A run-4 checkpoint takes spec.OBS_DIM = 48 inputs; with EnvConfig.height_scan the actor observation grows by
spec.HEIGHT_SCAN_DIM at its end, and the critic's ([actor obs, privileged]) grows at the same place. Zero weights on
the new columns, a unit normaliser (mean 0, variance 1) for them and zero Adam moments make the widened networks
compute exactly what the checkpoint did, whatever the new inputs read, so training starts from the old policy and
learns to use them.
"""
from __future__ import annotations

import copy

import torch

_NORMALISER = ("obs_normalizer._mean", "obs_normalizer._var", "obs_normalizer._std")


def input_size(state_dict: dict) -> int:
    """Input size of an rsl-rl MLP model's state dict (its first Linear weight's columns)."""
    return int(state_dict["mlp.0.weight"].shape[1])


def _insert(t: torch.Tensor, at: int, count: int, fill: float) -> torch.Tensor:
    """`t` with `count` columns of `fill` inserted before column `at` of its last axis."""
    new = torch.full((*t.shape[:-1], count), fill, dtype=t.dtype, device=t.device)
    return torch.cat([t[..., :at], new, t[..., at:]], dim=-1)


def widen_model(state_dict: dict, at: int, count: int) -> dict:
    """An MLP model's state dict with `count` new inputs before input `at`: zero first-layer weights, unit
    normaliser entries (an rsl-rl EmpiricalNormalization: mean 0, var 1, std 1)."""
    out = dict(state_dict)
    out["mlp.0.weight"] = _insert(state_dict["mlp.0.weight"], at, count, 0.0)
    for name in _NORMALISER:
        if name in state_dict:
            out[name] = _insert(state_dict[name], at, count, 0.0 if name.endswith("_mean") else 1.0)
    return out


def widen_checkpoint(ckpt: dict, actor_inputs: int) -> dict:
    """A train.locomotion checkpoint whose actor takes `actor_inputs` inputs, the new ones appended after the old
    actor observation (also in the critic, whose input starts with it) with zero weight; the optimiser's moments
    of the two first-layer weights get zero columns too. Raises ValueError if the checkpoint is already wider."""
    old = input_size(ckpt["actor_state_dict"])
    count = actor_inputs - old
    if count < 0:
        raise ValueError(f"checkpoint actor takes {old} inputs, more than the {actor_inputs} asked for")
    if count == 0:
        return ckpt
    out = copy.copy(ckpt)
    shapes = {tuple(ckpt[k]["mlp.0.weight"].shape) for k in ("actor_state_dict", "critic_state_dict")}
    out["actor_state_dict"] = widen_model(ckpt["actor_state_dict"], old, count)
    out["critic_state_dict"] = widen_model(ckpt["critic_state_dict"], old, count)
    if "optimizer_state_dict" in ckpt:
        opt = copy.deepcopy(ckpt["optimizer_state_dict"])
        for state in opt["state"].values():
            for key, value in state.items():  # Adam's exp_avg / exp_avg_sq of a first-layer weight
                if torch.is_tensor(value) and tuple(value.shape) in shapes:
                    state[key] = _insert(value, old, count, 0.0)
        out["optimizer_state_dict"] = opt
    return out
