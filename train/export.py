"""Export a trained actor for CPU inference: TorchScript + ONNX + JSON model card.

    python -m train.export CKPT --out policies/go2_moon [--metrics eval.json] [--command "..."]

The rsl-rl observation normaliser (x - mean) / (std + eps) is folded into the first Linear layer
(W' = W / (std + eps), b' = b - W' mean), so the exported actor is a plain MLP on raw spec
observations (scout_env.locomotion.spec) that returns the action mean.
"""
from __future__ import annotations

import argparse
import json
import pickle
import subprocess
import zipfile
from pathlib import Path

import torch
from torch import nn

NORMALIZER_EPS = 1e-2  # rsl_rl EmpiricalNormalization default eps


def _activation(name: str) -> nn.Module:
    acts = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}
    if name not in acts:
        raise ValueError(f"activation {name!r} unknown; allowed {sorted(acts)}")
    return acts[name]()


def fold_normalizer(weight: torch.Tensor, bias: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
                    eps: float = NORMALIZER_EPS) -> tuple[torch.Tensor, torch.Tensor]:
    """Linear(W, b) after (x - mean) / (std + eps)  ==  Linear(W / (std + eps), b - W / (std + eps) @ mean)."""
    w = weight / (std + eps)[None, :]
    return w, bias - w @ mean


def actor_from_checkpoint(ckpt: dict) -> nn.Sequential:
    """Deterministic actor (action mean) with the normaliser folded in, from a train.locomotion checkpoint."""
    sd = ckpt["actor_state_dict"]
    cfg = ((ckpt.get("infos") or {}).get("config") or {}).get("ppo", {})
    act = cfg.get("activation", "elu")
    idx = sorted({int(k.split(".")[1]) for k in sd if k.startswith("mlp.") and k.endswith(".weight")})
    layers: list[nn.Module] = []
    for n, i in enumerate(idx):
        w, b = sd[f"mlp.{i}.weight"].float(), sd[f"mlp.{i}.bias"].float()
        if n == 0 and "obs_normalizer._mean" in sd:
            w, b = fold_normalizer(w, b, sd["obs_normalizer._mean"][0].float(), sd["obs_normalizer._std"][0].float())
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        layers.append(lin)
        if n < len(idx) - 1:
            layers.append(_activation(act))
    return nn.Sequential(*layers).eval()


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def model_card(ckpt: dict, extra: dict | None = None) -> dict:
    infos = ckpt.get("infos") or {}
    from scout_env.locomotion import spec
    # the actor's own input size says whether it reads the scan (a widened, untrained checkpoint's config does not)
    from train.widen import input_size
    scan = input_size(ckpt["actor_state_dict"]) == spec.obs_dim(True)
    card = {
        "name": f"go2_{infos.get('gravity', 'unknown')}",
        "gravity": infos.get("gravity"), "iteration": infos.get("iteration"), "num_envs": infos.get("num_envs"),
        "env_steps": infos.get("env_steps"),
        "physics_steps": None if infos.get("env_steps") is None else infos["env_steps"] * infos["config"]["env"]["n_substeps"],
        "train_wall_s": infos.get("wall_s"), "gpu": infos.get("gpu"),
        # one entry per training command: backend (mjx / mujoco), device, iterations, env steps, wall time
        "training_segments": infos.get("segments"),
        "physics_steps_per_s": infos.get("physics_steps_per_s"),
        "obs_dim": spec.obs_dim(scan), "act_dim": spec.NUM_ACTIONS, "obs_layout": spec.obs_layout(scan),
        "height_scan": ({"x": list(spec.HEIGHT_SCAN_X), "y": list(spec.HEIGHT_SCAN_Y), "offset": spec.HEIGHT_SCAN_OFFSET,
                         "clip": spec.HEIGHT_SCAN_CLIP, "scale": spec.SCALE_HEIGHT_SCAN} if scan else None),
        "action_scale": spec.ACTION_SCALE, "default_pose": spec.DEFAULT_POSE.tolist(),
        "command_low": spec.COMMAND_LOW.tolist(), "command_high": spec.COMMAND_HIGH.tolist(),
        "control_dt": infos.get("config", {}).get("env", {}).get("ctrl_dt"),
        "git_commit": git_commit(),
        "recipe": infos.get("config"),
        "training_curve": infos.get("history", [])[::25],
    }
    card.update(extra or {})
    return card


def export_paths(out_stem: Path) -> dict[str, Path]:
    """The three files of an export: the stem plus .pt / .onnx / .json appended (a dot in the stem stays:
    policies/go2_moon.run4 -> go2_moon.run4.pt, not go2_moon.pt)."""
    out_stem = Path(out_stem)
    return {ext: out_stem.with_name(out_stem.name + ext) for ext in (".pt", ".onnx", ".json")}


def _is_torchscript(path: Path) -> bool:
    """Whether `path` is a TorchScript archive (train.export's .pt): torch.jit.save writes constants.pkl,
    torch.save does not. Read from the zip, so torch.load neither loads the actor nor warns."""
    try:
        with zipfile.ZipFile(path) as z:
            return any(n.endswith("/constants.pkl") for n in z.namelist())
    except (zipfile.BadZipFile, OSError):
        return False


def load_checkpoint(path: Path) -> dict:
    """The train.locomotion checkpoint at `path` (rsl-rl state dicts + `infos`), on the CPU.

    ValueError naming the file when it is something else, e.g. an exported policy (policies/go2_moon.pt)."""
    use = "use a training checkpoint such as policies/ckpt/*.pt or a run's DIR/model.pt"
    if _is_torchscript(path):
        raise ValueError(f"{path}: an exported policy (TorchScript actor of train.export), not a train.locomotion "
                         f"checkpoint; {use}")
    not_a_checkpoint = ValueError(f"{path}: not a train.locomotion checkpoint (model.pt with an actor_state_dict); {use}")
    try:
        ckpt = torch.load(str(path), map_location="cpu", weights_only=False)
    except (RuntimeError, pickle.UnpicklingError, EOFError) as e:  # not a torch file
        raise not_a_checkpoint from e
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise not_a_checkpoint
    return ckpt


def export_policy(ckpt_path: Path, out_stem: Path, extra: dict | None = None) -> dict:
    """Write out_stem.pt (TorchScript, card embedded), out_stem.onnx and out_stem.json; return the card."""
    try:
        ckpt = load_checkpoint(ckpt_path)
    except ValueError as e:
        raise ValueError(f"{e} (an exported policy cannot be exported again)") from e
    actor = actor_from_checkpoint(ckpt)
    card = model_card(ckpt, extra)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    scripted = torch.jit.script(actor)
    text = json.dumps(card, indent=1, default=float)
    paths = export_paths(out_stem)
    scripted.save(str(paths[".pt"]), _extra_files={"model_card.json": text})
    dummy = torch.zeros(1, card["obs_dim"])
    torch.onnx.export(actor, (dummy,), str(paths[".onnx"]), input_names=["obs"],
                      output_names=["actions"], dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
                      opset_version=18, dynamo=False)
    paths[".json"].write_text(text)
    return card


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.export", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--out", type=Path, required=True, help="output stem, e.g. policies/go2_moon")
    p.add_argument("--metrics", type=Path, nargs="*", default=[], help="JSON files merged into the card")
    p.add_argument("--command", default=None, help="the training command(s) that reproduce this policy")
    a = p.parse_args(argv)
    for path in [a.checkpoint, *a.metrics]:
        if not path.is_file():
            p.error(f"{path}: no such file")
    extra = {}
    for m in a.metrics:
        try:
            extra[m.stem] = json.loads(m.read_text())
        except json.JSONDecodeError as e:
            p.error(f"--metrics {m}: not JSON ({e})")
    if a.command:
        extra["reproduce"] = a.command
    try:
        card = export_policy(a.checkpoint, a.out, extra)
    except ValueError as e:
        p.error(str(e))
    print(f"wrote {', '.join(str(v) for v in export_paths(a.out).values())} "
          f"(iteration {card['iteration']}, {card['env_steps']} env steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
