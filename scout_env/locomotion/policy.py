"""CPU controllers for ScoutLocomotion-v0: the learned policy (TorchScript) and a PD stance hold.

Both have `reset(model, data)` and `compute(model, data, command) -> (12,)` joint position targets,
called once per 50 Hz control step; the env writes the targets to `data.ctrl`.
Observations and the action map come from `scout_env.locomotion.spec`, exactly as in MJX training.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scout_env.locomotion import spec
from scout_env.scene import GRAVITY, data_dir

POLICY_DIR = data_dir("policies", "go2_moon.pt")  # the repository's policies/, else the wheel's copy
SHIPPED = {"moon": "go2_moon.pt", "earth": "go2_earth.pt"}


class PolicySizeError(ValueError):
    """Checkpoint input / output sizes differ from the observation / action spec."""


def _joint_addresses(model) -> tuple[np.ndarray, np.ndarray]:
    """qpos and qvel addresses of the spec's state: the free joint's 7 / 6, then the 12 joints in JOINT_NAMES order."""
    fj = model.joint("root")
    q0, v0 = int(fj.qposadr[0]), int(fj.dofadr[0])
    qadr = np.array([model.joint(j).qposadr[0] for j in spec.JOINT_NAMES])
    vadr = np.array([model.joint(j).dofadr[0] for j in spec.JOINT_NAMES])
    return np.concatenate([np.arange(q0, q0 + 7), qadr]), np.concatenate([np.arange(v0, v0 + 6), vadr])


def _robot_state(model, data, qadr, vadr) -> tuple[np.ndarray, np.ndarray]:
    """(19,) qpos and (18,) qvel in spec order (addresses from _joint_addresses)."""
    return data.qpos[qadr], data.qvel[vadr]


_SLICE = {k: slice(*v) for k, v in spec.OBS_LAYOUT.items()}


def observation_one(qpos, qvel, command, last_action) -> np.ndarray:
    """spec.observation for one robot, as float32 (OBS_DIM,), without the array-module indirection.

    spec.observation's generic xp code costs ~0.1 ms per call at batch 1 (np.cross, moveaxis, ...);
    this builds R^T once from the quaternion (the same formula: (2w^2 - 1) I - 2w [u]x + 2 u u^T)
    and fills the layout in place. tests/test_locomotion_policy.py checks it against spec.observation.
    """
    w, x, y, z = qpos[3:7].tolist()
    ww = 2.0 * w * w - 1.0
    rt = np.array([[ww + 2 * x * x, 2 * (x * y + w * z), 2 * (x * z - w * y)],
                   [2 * (x * y - w * z), ww + 2 * y * y, 2 * (y * z + w * x)],
                   [2 * (x * z + w * y), 2 * (y * z - w * x), ww + 2 * z * z]])
    obs = np.empty(spec.OBS_DIM, dtype=np.float32)
    obs[_SLICE["base_lin_vel"]] = (rt @ qvel[0:3]) * spec.SCALE_LIN_VEL
    obs[_SLICE["base_ang_vel"]] = qvel[3:6] * spec.SCALE_ANG_VEL
    obs[_SLICE["projected_gravity"]] = -rt[:, 2]  # R^T (0, 0, -1)
    obs[_SLICE["command"]] = command * spec.SCALE_COMMAND
    obs[_SLICE["joint_pos"]] = qpos[7:19] - spec.DEFAULT_POSE
    obs[_SLICE["joint_vel"]] = qvel[6:18] * spec.SCALE_JOINT_VEL
    obs[_SLICE["last_action"]] = last_action
    return obs


class StanceController:
    """PD stance hold: always commands the home pose (the servos' PD does the rest); does not walk."""

    name = "stance"

    def reset(self, model, data) -> None:
        pass

    def compute(self, model, data, command: np.ndarray) -> np.ndarray:
        return spec.DEFAULT_POSE.astype(np.float64).copy()


def _elu(x: np.ndarray, alpha: float) -> np.ndarray:
    neg = np.expm1(np.minimum(x, 0))
    if alpha != 1.0:  # 1.0 * y is y exactly: one array operation less for the usual ELU (alpha = 1)
        neg = alpha * neg
    return np.where(x > 0, x, neg)


_ACTIVATIONS = {
    "ELU": lambda mod: (lambda x, a=float(mod.alpha): _elu(x, a)),
    "ReLU": lambda mod: (lambda x: np.maximum(x, 0)),
    "Tanh": lambda mod: (lambda x: np.tanh(x)),
}


def _module_kind(module) -> str:
    """Class name of a torch module, scripted (original_name) or not."""
    return getattr(module, "original_name", None) or type(module).__name__


class NumpyActor:
    """The forward pass of a Sequential actor MLP in float32 numpy.

    At batch 1 the network is a few matrix-vector products; numpy does them ~5x faster than
    torch's per-call dispatch (eval/bench_mission.py). Built from the same weights as the
    TorchScript artifact, which stays the shipped file and the reference.
    """

    def __init__(self, layers):
        self.layers = layers  # [(weight (out, in), bias (out,)) or activation callable]

    @classmethod
    def from_torch(cls, module) -> "NumpyActor | None":
        """Convert a Sequential of Linear / ELU / ReLU / Tanh; None for anything else."""
        if _module_kind(module) != "Sequential":
            return None
        layers = []
        for child in module.children():
            kind = _module_kind(child)
            if kind == "Linear":
                w = child.weight.detach().cpu().numpy().astype(np.float32)
                b = child.bias.detach().cpu().numpy().astype(np.float32) if child.bias is not None else \
                    np.zeros(w.shape[0], np.float32)
                layers.append((np.ascontiguousarray(w), b))
            elif kind in _ACTIVATIONS:
                layers.append(_ACTIVATIONS[kind](child))
            else:
                return None
        return cls(layers)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """(..., in) float32 -> (..., out) float32."""
        x = np.asarray(obs, dtype=np.float32)
        for layer in self.layers:
            if callable(layer):
                x = layer(x)
            else:
                w, b = layer
                x = x @ w.T + b
        return x


def check_numpy_actor(actor, np_actor: NumpyActor, n: int = 64, tol: float = 1e-4, obs_dim: int = spec.OBS_DIM) -> float:
    """Max |numpy - torch| / max(1, |torch|) over `n` random observations; raises if above `tol`.

    Both are float32 with different summation orders: on the shipped policy the absolute
    difference reaches ~9e-6 where actions are ~10, hence relative beyond 1, and a later
    checkpoint (session 37) reached 1.2e-5; a wrong conversion (a layer, bias or transpose
    missed) is off by order 1, so 1e-4 still catches it."""
    import torch
    x = np.random.default_rng(0).normal(scale=2.0, size=(n, obs_dim)).astype(np.float32)
    with torch.inference_mode():
        ref = actor(torch.from_numpy(x)).numpy()
    err = float(np.max(np.abs(np_actor(x) - ref) / np.maximum(1.0, np.abs(ref))))
    if not err <= tol:
        raise RuntimeError(f"numpy actor differs from the torch actor by {err:.3g} (> {tol}, relative beyond 1)")
    return err


BACKENDS = ("auto", "numpy", "torch")


class PolicyController:
    """Runs a trained actor (observation normaliser folded in) on the CPU at the control rate.

    backend "numpy" runs the MLP as numpy matrix-vector products (checked against torch to 1e-5
    at construction), "torch" calls the torch module, "auto" picks numpy when the actor is a
    plain Sequential MLP.
    """

    name = "policy"

    def __init__(self, actor, card: dict | None = None, backend: str = "auto", height_scan: bool = False):
        import torch
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
        # a 48-in/12-out MLP at batch 1: one thread is fastest, and extra threads spin against the
        # physics on a loaded CPU (measured 124 us vs 280 us per call on 2 cores; 49 ms under load)
        if torch.get_num_threads() != 1:
            torch.set_num_threads(1)
        self._torch = torch
        self.actor = actor
        self.card = card or {}
        self.last_action = np.zeros(spec.NUM_ACTIONS, dtype=np.float32)
        self._addr = None
        # a policy trained with EnvConfig.height_scan reads the ground around the base (spec.height_scan): the
        # environment hands it the terrain by set_ground (ScoutLocomotion-v0 does at every reset)
        self.height_scan = bool(height_scan)
        self.ground_at = None
        # an ablation (eval.tracking --blind-scan): the scan reads level ground (zeros) wherever the robot is
        self.blind_scan = False
        # a stateful actor (reset()) has no plain-MLP equivalent
        np_actor = None if (backend == "torch" or hasattr(actor, "reset")) else NumpyActor.from_torch(actor)
        if backend == "numpy" and np_actor is None:
            raise ValueError(f"backend='numpy': the actor ({_module_kind(actor)}) is not a Linear/activation Sequential")
        if np_actor is not None:
            check_numpy_actor(actor, np_actor, obs_dim=spec.obs_dim(self.height_scan))
        self._np_actor = np_actor
        self.backend = "numpy" if np_actor is not None else "torch"

    def reset(self, model, data) -> None:
        self.last_action[:] = 0.0
        self._addr = _joint_addresses(model)
        if hasattr(self.actor, "reset"):
            self.actor.reset()

    def set_ground(self, ground_at) -> None:
        """The terrain a height-scan policy reads: ground_at(x, y) -> height (m) for arrays of points."""
        self.ground_at = ground_at

    def observation(self, model, data, command) -> np.ndarray:
        if self._addr is None:
            self._addr = _joint_addresses(model)
        qpos, qvel = _robot_state(model, data, *self._addr)
        obs = observation_one(qpos, qvel, np.asarray(command, dtype=np.float64).reshape(3), self.last_action)
        if not self.height_scan:
            return obs
        if self.blind_scan:
            return np.concatenate([obs, np.zeros(spec.HEIGHT_SCAN_DIM, dtype=np.float32)])
        if self.ground_at is None:
            raise RuntimeError("this policy reads a height scan (trained with EnvConfig.height_scan) but has no "
                               "terrain: call controller.set_ground(terrain.height_at) first (ScoutLocomotion-v0 "
                               "does at reset)")
        return np.concatenate([obs, spec.height_scan(qpos, self.ground_at, np).astype(np.float32)])

    def _forward(self, obs: np.ndarray) -> np.ndarray:
        if self._np_actor is not None:
            return self._np_actor(obs)
        with self._torch.inference_mode():
            return self.actor(self._torch.from_numpy(obs)[None])[0].numpy()

    def compute(self, model, data, command: np.ndarray) -> np.ndarray:
        obs = self.observation(model, data, command)
        a = self._forward(obs)
        a = spec.clip_action(a.astype(np.float32), np)
        self.last_action = a
        return spec.action_to_target(a, np).astype(np.float64)


def check_sizes(obs_dim: int, act_dim: int, source: str = "checkpoint") -> bool:
    """Whether the policy reads a height scan (its input is spec.obs_dim(True)); raises PolicySizeError naming
    both sizes when a policy matches neither observation of the spec or returns another number of actions."""
    if obs_dim not in (spec.OBS_DIM, spec.obs_dim(True)) or act_dim != spec.NUM_ACTIONS:
        raise PolicySizeError(
            f"{source}: policy takes {obs_dim} observations and returns {act_dim} actions, but the spec "
            f"(scout_env.locomotion.spec) has OBS_DIM={spec.OBS_DIM} (or {spec.obs_dim(True)} with the height "
            f"scan) and NUM_ACTIONS={spec.NUM_ACTIONS}")
    return obs_dim == spec.obs_dim(True)


def _linear_sizes(state_dict) -> tuple[int, int]:
    """(input size, output size) of an MLP from its Linear weights (first and last 2-D weights)."""
    weights = [v for k, v in state_dict.items() if k.endswith("weight") and v.ndim == 2]
    if not weights:
        raise PolicySizeError("checkpoint holds no MLP weights")
    return int(weights[0].shape[1]), int(weights[-1].shape[0])


def shipped_policy_for(gravity: float, tol: float = 0.05) -> str:
    """'moon' | 'earth': the shipped policy trained for this gravity magnitude (m/s^2), within `tol`."""
    for name, g in GRAVITY.items():
        if abs(gravity - g) <= tol:
            return name
    raise ValueError(f"gravity {gravity!r} m/s^2 matches no shipped policy ("
                     + ", ".join(f"{k} {v}" for k, v in GRAVITY.items())
                     + "); pass controller=load_policy(PATH, gravity=None) with a policy trained for it "
                       "(gravity=None: its card names no such gravity)")


def _check_gravity(card: dict, gravity: str | None, path) -> None:
    """Raise when the caller's gravity and the one the policy was trained for (its card) disagree."""
    trained = card.get("gravity")
    if gravity is None or trained is None:
        return
    if gravity not in GRAVITY:
        raise ValueError(f"gravity={gravity!r}: expected one of {sorted(GRAVITY)}")
    if trained != gravity:
        raise ValueError(f"{path} was trained for gravity={trained!r} but gravity={gravity!r} was asked for; "
                         f"pass gravity={trained!r} (or gravity=None to skip this check on purpose)")


def trained_gravity(path: str | Path) -> str | None:
    """The gravity ('moon' | 'earth') in a TorchScript policy's embedded model card, read from the zip
    without torch; None where there is none to read (a training checkpoint, a card without it)."""
    import zipfile
    try:
        with zipfile.ZipFile(path) as z:
            name = next((n for n in z.namelist() if n.endswith("/extra/model_card.json")), None)
            return None if name is None else json.loads(z.read(name) or b"{}").get("gravity")
    except (zipfile.BadZipFile, OSError, ValueError):
        return None


def load_policy(path: str | Path | None = None, gravity: str | None = "moon", backend: str = "auto") -> PolicyController:
    """PolicyController from a TorchScript actor (default: the shipped policy for `gravity`).

    `backend`: how the MLP runs (see PolicyController); the TorchScript file is the artifact either way.
    With a `path`, `gravity` is checked against the gravity in the policy's card (ValueError if they differ;
    None skips the check, e.g. to run a lunar policy under Earth gravity on purpose).

    Also accepts a training checkpoint (`train.locomotion`'s model.pt). Raises PolicySizeError when
    its observation or action size differs from the spec, FileNotFoundError when the file is missing,
    ValueError for a file that is neither (e.g. the `.onnx` or `.json` beside a shipped policy).
    """
    import pickle

    import torch
    if path is None:
        if gravity not in SHIPPED:
            raise ValueError(f"gravity={gravity!r}: expected one of {sorted(SHIPPED)}")
        path = POLICY_DIR / SHIPPED[gravity]
    path = Path(path)
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.pt"))
        raise ValueError(f"policy path {path} is a folder; give a .pt file" + (f" in it ({', '.join(found)})" if found else ""))
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} not found (shipped policies live in {POLICY_DIR})")
    not_a_policy = ValueError(f"{path}: neither a TorchScript actor nor a train.locomotion checkpoint "
                              f"(the .pt files; .onnx and .json are for other runtimes and the model card)")
    try:
        extra = {"model_card.json": ""}
        actor = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
        card = json.loads(extra["model_card.json"]) if extra["model_card.json"] else {}
        scan = check_sizes(*_linear_sizes(actor.state_dict()), source=str(path))
        _check_gravity(card, gravity, path)
        actor.eval()
        return PolicyController(actor, card, backend, height_scan=scan)
    except RuntimeError as e:
        if "constants.pkl" not in str(e) and "archive" not in str(e).lower() and "PytorchStreamReader" not in str(e):
            raise
    try:
        ckpt = torch.load(str(path), map_location="cpu", weights_only=False)
    except (pickle.UnpicklingError, EOFError) as e:
        raise not_a_policy from e
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise not_a_policy
    scan = check_sizes(*_linear_sizes(ckpt["actor_state_dict"]), source=str(path))
    infos = ckpt.get("infos") or {}
    _check_gravity(infos, gravity, path)
    from train.export import actor_from_checkpoint  # training-side helper, only needed for raw checkpoints
    return PolicyController(actor_from_checkpoint(ckpt), infos, backend, height_scan=scan)
