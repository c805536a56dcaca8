"""Proprioceptive terrain metrics (paper II-B, eqs. 5-8): slip, CoT, GIA stability, T_p.

Choices the paper leaves open (documented here and in ProprioConfig):
- Slip (eq. 5): a learned policy has no "desired" foot trajectory, so the desired motion of a
  stance foot is taken as zero in the world frame: Delta V_f = |v_foot| / slip_v_ref (3-D
  foot speed normalised by a reference walking speed) and Delta P_f = |p_foot - p_touchdown|
  (3-D displacement since this stance began).
- CoT (eq. 6): |tau qdot| summed over the 12 joints as written ("absolute"); "positive" counts
  max(tau qdot, 0). d is the horizontal path length of the base.
- GIA (eq. 7) uses the "estimated" CoM acceleration: Pinocchio's instantaneous value, low-passed
  (ProprioConfig.com_acc_filter_s) so that foot impacts and the trot's sway do not swamp the terrain.
- Stability (eq. 7): the line through the CoM along a_GIA meets the plane fitted to the support
  feet; the signed distance of that point to the support polygon edges (positive inside) is
  the margin. With 3 or 4 feet in contact the polygon is theirs; with fewer it uses every
  foot's latest contact position within support_window_s, so a trot (two feet down at a time)
  keeps a four-foot polygon. Fewer than 3 such feet, or collinear ones, give NaN.
- Attribution: a step's values belong to the distinct cells under the base and under the feet
  in stance (`footprint_xy`).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from .config import ProprioConfig
from .elevation import quat_wxyz_to_matrix, vector_norm

N_FEET = 4
N_JOINTS = 12


# --- slip (eq. 5) ---------------------------------------------------------------------------
def slip_deviation(foot_vel_world, foot_pos_world, touchdown_pos_world, v_ref: float):
    """Delta V_f = |v_f| / v_ref and Delta P_f = |p_f - p_touchdown| for each foot (desired = still)."""
    if not v_ref > 0:
        raise ValueError(f"v_ref must be > 0 m/s, got {v_ref}")
    v = np.asarray(foot_vel_world, dtype=np.float64)
    p = np.asarray(foot_pos_world, dtype=np.float64)
    p0 = np.asarray(touchdown_pos_world, dtype=np.float64)
    return np.linalg.norm(v, axis=-1) / v_ref, np.linalg.norm(p - p0, axis=-1)


def slip_events(delta_v, delta_p, in_contact, eps_v: float, eps_p: float) -> np.ndarray:
    """Eq. 5: slip_f <=> Delta V_f > eps_v and Delta P_f > eps_p, for feet in stance only."""
    return np.asarray(in_contact, dtype=bool) & (np.asarray(delta_v) > eps_v) & (np.asarray(delta_p) > eps_p)


def slip_ratio(slip, in_contact) -> float:
    """Fraction of stance feet slipping (already in [0, 1]); NaN with no foot in stance."""
    c = np.asarray(in_contact, dtype=bool)
    n = int(c.sum())
    return float(np.asarray(slip, dtype=bool)[c].sum() / n) if n else float("nan")


# --- CoT (eq. 6) ----------------------------------------------------------------------------
def joint_power(joint_torque, joint_vel, power: str = "absolute") -> np.ndarray:
    """sum_k |tau_k qdot_k| ("absolute", eq. 6) or sum_k max(tau_k qdot_k, 0) ("positive"), W."""
    p = np.asarray(joint_torque, dtype=np.float64) * np.asarray(joint_vel, dtype=np.float64)
    if power == "absolute":
        return np.abs(p).sum(axis=-1)
    if power == "positive":
        return np.maximum(p, 0.0).sum(axis=-1)
    raise ValueError(f"power must be 'absolute' or 'positive', got {power!r}")


def cost_of_transport(joint_torque, joint_vel, dt, mass: float, g: float, distance: float,
                      power: str = "absolute") -> float:
    """Eq. 6: CoT = 1/(m g d) int sum_k |tau_k qdot_k| dt over (T, N) samples held for dt each."""
    if not (mass > 0 and g > 0):
        raise ValueError(f"mass and g must be > 0, got mass={mass}, g={g}")
    if not distance > 0:
        raise ValueError(f"distance must be > 0 m, got {distance}")
    p = joint_power(joint_torque, joint_vel, power)
    dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), p.shape)
    if (dt < 0).any():
        raise ValueError("dt must be >= 0")
    return float((p * dt).sum() / (mass * g * distance))


# --- GIA and stability (eq. 7) --------------------------------------------------------------
def gravito_inertial_acceleration(gravity, com_acc) -> np.ndarray:
    """Eq. 7: a_GIA = g - p_ddot_CoM (gravity as a vector, e.g. (0, 0, -1.62))."""
    return np.asarray(gravity, dtype=np.float64) - np.asarray(com_acc, dtype=np.float64)


def low_pass(previous, sample, dt: float, time_constant: float) -> np.ndarray:
    """First-order low-pass y += dt / (tau + dt) (x - y), started at the first sample (previous None); tau 0 = x."""
    x = np.asarray(sample, dtype=np.float64)
    if previous is None or time_constant <= 0:
        return x.copy()
    alpha = dt / (time_constant + dt)
    return previous + alpha * (x - previous)


def convex_hull_2d(pts: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (monotone chain) of (N, 2) points; collinear points dropped."""
    p = np.unique(np.asarray(pts, dtype=np.float64), axis=0)
    if len(p) < 3:
        return p

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 1e-12:
            lower.pop()
        lower.append(q)
    for q in p[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 1e-12:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def signed_distance_to_polygon(point, polygon) -> float:
    """Distance from a 2-D point to a convex CCW polygon's boundary: + inside, - outside."""
    poly = np.asarray(polygon, dtype=np.float64)
    q = np.asarray(point, dtype=np.float64)
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    length = np.linalg.norm(e, axis=1)
    # inward normal of a CCW polygon edge is the edge rotated +90 deg
    line_dist = (e[:, 0] * (q[1] - a[:, 1]) - e[:, 1] * (q[0] - a[:, 0])) / length
    if (line_dist >= 0).all():
        return float(line_dist.min())
    t = np.clip(((q - a) * e).sum(axis=1) / length ** 2, 0.0, 1.0)
    seg = np.linalg.norm(a + t[:, None] * e - q, axis=1)
    return -float(seg.min())


@numba.njit(cache=True, nogil=True)
def _stability_margin_kernel(pts, c, a):
    """Numba core of stability_margin (see there); pts (K, 3), c, a (3,)."""
    k = pts.shape[0]
    if k < 3:
        return np.nan
    p0 = np.zeros(3)
    for m in range(k):
        p0 += pts[m]
    p0 /= k
    q = pts - p0
    cov = q.T @ q
    w, v = np.linalg.eigh(cov)  # ascending: v[:, 0] = plane normal, v[:, 2] = main in-plane axis
    if w[1] <= 1e-12 * max(w[2], 1e-300):
        return np.nan  # collinear (singular-value ratio below 1e-6)
    n = v[:, 0].copy()
    if n[2] < 0:
        n = -n
    denom = n[0] * a[0] + n[1] * a[1] + n[2] * a[2]
    if abs(denom) < 1e-9 * max(math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2), 1e-12):
        return np.nan  # GIA parallel to the support plane
    lam = (n[0] * (p0[0] - c[0]) + n[1] * (p0[1] - c[1]) + n[2] * (p0[2] - c[2])) / denom
    hit = c + lam * a - p0
    e1 = v[:, 2].copy()
    e2 = np.array([n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]])
    u = q @ e1
    t = q @ e2
    # monotone-chain hull (CCW in the (e1, e2) frame, which faces along +n)
    order = np.arange(k)
    for i in range(1, k):  # insertion sort by (u, t): K is 3 or 4

        j = i
        while j > 0 and (u[order[j - 1]] > u[order[j]] or (u[order[j - 1]] == u[order[j]] and t[order[j - 1]] > t[order[j]])):
            tmp = order[j - 1]
            order[j - 1] = order[j]
            order[j] = tmp
            j -= 1
    hull = np.empty(2 * k, dtype=np.int64)
    h = 0
    for pass_ in range(2):
        start = h
        for idx in range(k):
            m = order[idx] if pass_ == 0 else order[k - 1 - idx]
            while h - start >= 2:
                o = hull[h - 2]
                b = hull[h - 1]
                cr = (u[b] - u[o]) * (t[m] - t[o]) - (t[b] - t[o]) * (u[m] - u[o])
                if cr <= 1e-12:
                    h -= 1
                else:
                    break
            hull[h] = m
            h += 1
        h -= 1  # the last point of each chain starts the other
    nh = h
    if nh < 3:
        return np.nan
    qu = hit @ e1
    qt = hit @ e2
    inside = True
    min_line = np.inf
    min_seg = np.inf
    for i in range(nh):
        i0 = hull[i]
        i1 = hull[(i + 1) % nh]
        eu = u[i1] - u[i0]
        et = t[i1] - t[i0]
        length = math.sqrt(eu * eu + et * et)
        d_line = (eu * (qt - t[i0]) - et * (qu - u[i0])) / length  # inward normal: edge rotated +90 deg
        if d_line < 0:
            inside = False
        min_line = min(min_line, d_line)
        s = ((qu - u[i0]) * eu + (qt - t[i0]) * et) / (length * length)
        s = min(max(s, 0.0), 1.0)
        du = u[i0] + s * eu - qu
        dt = t[i0] + s * et - qt
        min_seg = min(min_seg, math.sqrt(du * du + dt * dt))
    return min_line if inside else -min_seg


def stability_margin(com, a_gia, support_points) -> float:
    """Signed distance (m) from the GIA line's support-plane intersection to the polygon edges.

    The plane is the least-squares plane of the support points (exact for 3); the line
    p = com + lambda a_GIA meets it at one point, whose distance to the polygon boundary (in
    the plane) is the margin: + inside, - outside. NaN if < 3 non-collinear points or a_GIA is
    parallel to the plane.
    """
    pts = np.ascontiguousarray(support_points, dtype=np.float64).reshape(-1, 3)
    c = np.ascontiguousarray(com, dtype=np.float64)
    a = np.ascontiguousarray(a_gia, dtype=np.float64)
    if c.shape != (3,) or a.shape != (3,):
        raise ValueError(f"com and a_gia must be 3-vectors, got shapes {c.shape}, {a.shape}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(c)) and np.all(np.isfinite(a))):
        return float("nan")
    return float(_stability_margin_kernel(pts, c, a))


def stability_margin_numpy(com, a_gia, support_points) -> float:
    """Reference implementation of stability_margin with numpy (SVD plane, monotone-chain hull)."""
    pts = np.asarray(support_points, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(com, dtype=np.float64)
    a = np.asarray(a_gia, dtype=np.float64)
    if len(pts) < 3:
        return float("nan")
    p0 = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - p0)
    scale = max(sv[0], 1e-12)
    if sv[1] / scale < 1e-6:
        return float("nan")  # collinear
    n = vt[2] if vt[2][2] >= 0 else -vt[2]
    denom = n @ a
    if abs(denom) < 1e-9 * max(np.linalg.norm(a), 1e-12):
        return float("nan")
    lam = n @ (p0 - c) / denom
    hit = c + lam * a
    e1, e2 = vt[0], np.cross(n, vt[0])  # (e1, e2, n) right-handed: CCW seen from above
    uv = np.stack([(pts - p0) @ e1, (pts - p0) @ e2], axis=1)
    hull = convex_hull_2d(uv)
    if len(hull) < 3:
        return float("nan")
    return signed_distance_to_polygon(((hit - p0) @ e1, (hit - p0) @ e2), hull)


@numba.njit(cache=True, nogil=True)
def _contact_step_kernel(contact, foot_pos, foot_vel, time, com, a_gia, prev_contact, touchdown, last_pos, last_time,
                         v_ref, eps_v, eps_p, support_window, margin_ref, w_s, w_g):
    """One step of eqs. 5, 7 and 8 for ProprioceptiveEstimator.update, numba for the 4 feet.

    The arithmetic is that of slip_deviation, slip_events, slip_ratio, stability_margin,
    normalized_stability and proprio_traversability (the reference functions, which numpy's
    per-call overhead makes ~10x slower on 4 feet). Updates the touchdown / last-contact state
    in place; returns (slip, delta_v, delta_p, slip ratio, n_support, margin, gamma_bar, T_p).
    """
    slip = np.zeros(N_FEET, np.bool_)
    dv = np.empty(N_FEET)
    dp = np.empty(N_FEET)
    n_contact = 0
    n_slip = 0
    for f in range(N_FEET):
        if contact[f] and not prev_contact[f]:  # touchdown: the stance reference position
            touchdown[f] = foot_pos[f]
        if not contact[f]:
            touchdown[f] = np.nan
        prev_contact[f] = contact[f]
        vx, vy, vz = foot_vel[f, 0], foot_vel[f, 1], foot_vel[f, 2]
        dv[f] = math.sqrt(vx * vx + vy * vy + vz * vz) / v_ref
        if contact[f]:
            ex = foot_pos[f, 0] - touchdown[f, 0]
            ey = foot_pos[f, 1] - touchdown[f, 1]
            ez = foot_pos[f, 2] - touchdown[f, 2]
            dp[f] = math.sqrt(ex * ex + ey * ey + ez * ez)
            n_contact += 1
            slip[f] = dv[f] > eps_v and dp[f] > eps_p
            n_slip += slip[f]
            last_pos[f] = foot_pos[f]
            last_time[f] = time
        else:
            dp[f] = 0.0
    rho = n_slip / n_contact if n_contact else np.nan
    # support polygon: the feet in contact, or (fewer than 3) each foot's latest contact in the window
    n_support = 0
    for f in range(N_FEET):
        n_support += contact[f] if n_contact >= 3 else last_time[f] >= time - support_window - 1e-12
    pts = np.empty((n_support, 3))
    k = 0
    for f in range(N_FEET):
        if (contact[f] if n_contact >= 3 else last_time[f] >= time - support_window - 1e-12):
            pts[k] = last_pos[f]
            k += 1
    finite = np.all(np.isfinite(pts)) and np.all(np.isfinite(com)) and np.all(np.isfinite(a_gia))
    margin = _stability_margin_kernel(pts, com, a_gia) if finite else np.nan
    gamma = margin / margin_ref
    if not math.isnan(gamma):
        gamma = min(max(gamma, 0.0), 1.0)
    t_p = w_s * (1.0 - rho) + w_g * gamma
    return slip, dv, dp, rho, n_support, margin, gamma, t_p


def normalized_stability(margin, margin_ref: float):
    """gamma_bar = clip(margin / margin_ref, 0, 1); NaN stays NaN."""
    if not margin_ref > 0:
        raise ValueError(f"margin_ref must be > 0 m, got {margin_ref}")
    return np.clip(np.asarray(margin, dtype=np.float64) / margin_ref, 0.0, 1.0)


def proprio_traversability(slip_ratio_bar, gamma_bar, w_s: float = 0.5, w_g: float = 0.5):
    """Eq. 8: T_p = w_s (1 - rho_bar_s) + w_gamma gamma_bar, with w_s + w_gamma = 1."""
    if abs(w_s + w_g - 1.0) > 1e-9 or w_s < 0 or w_g < 0:
        raise ValueError(f"w_s and w_g must be >= 0 and sum to 1, got {w_s} + {w_g}")
    rho = np.asarray(slip_ratio_bar, dtype=np.float64)
    gam = np.asarray(gamma_bar, dtype=np.float64)
    for name, v in (("slip_ratio_bar", rho), ("gamma_bar", gam)):
        if (np.isfinite(v) & ((v < 0) | (v > 1))).any():
            raise ValueError(f"{name} must lie in [0, 1], got {v}")
    return w_s * (1.0 - rho) + w_g * gam


# --- MuJoCo -> Pinocchio --------------------------------------------------------------------
# MuJoCo qpos (x, y, z, qw, qx, qy, qz, joints) -> Pinocchio's (x, y, z, qx, qy, qz, qw, joints)
_PIN_QPOS_ORDER = np.r_[0:3, 4:7, 3, 7:7 + N_JOINTS]


def mujoco_to_pinocchio_state(qpos, qvel, qacc):
    """Free-floating MuJoCo state -> Pinocchio (q, v, a).

    MuJoCo: qpos quaternion wxyz; qvel = (linear velocity of the base origin in the WORLD frame,
    angular velocity in the BODY frame); qacc = d/dt qvel. Pinocchio free-flyer: quaternion
    xyzw; v = (linear, angular), both in the body frame; a = d/dt v. With R the base rotation
    and w_b the body angular velocity: v_lin = R^T v_W and
    a_lin = d/dt (R^T v_W) = R^T a_W - w_b x (R^T v_W).
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    qvel = np.asarray(qvel, dtype=np.float64)
    qacc = np.asarray(qacc, dtype=np.float64)
    if qpos.shape != (7 + N_JOINTS,) or qvel.shape != (6 + N_JOINTS,) or qacc.shape != (6 + N_JOINTS,):
        raise ValueError(f"need qpos (19,), qvel (18,), qacc (18,), got {qpos.shape}, {qvel.shape}, {qacc.shape}")
    rot_t = quat_wxyz_to_matrix(qpos[3:7]).T
    q = qpos[_PIN_QPOS_ORDER]
    # every control step: the small vector sums in Python floats (the same IEEE operations), the
    # rotations with numpy's matmul as before
    v = qvel.copy()
    v[:3] = v_lin = rot_t @ qvel[:3]
    (wx, wy, wz), (vx, vy, vz) = qvel[3:6].tolist(), v_lin.tolist()
    a = qacc.copy()
    ax, ay, az = (rot_t @ qacc[:3]).tolist()
    a[:3] = [ax - (wy * vz - wz * vy), ay - (wz * vx - wx * vz), az - (wx * vy - wy * vx)]
    return q, v, a


def load_pinocchio_model(path=None):
    """Pinocchio model (free-flyer root) of the project's Go2 MJCF."""
    import pinocchio as pin

    if path is None:
        from scout_env.scene import asset_path  # the checkout's assets/ or the wheel's scout_env/assets
        path = asset_path("go2.xml")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"MJCF not found: {p}")
    return pin.buildModelFromMJCF(str(p))


def com_state(model, data, q, v, a):
    """World-frame CoM position, velocity and acceleration from Pinocchio."""
    import pinocchio as pin

    pin.centerOfMass(model, data, q, v, a)
    return data.com[0].copy(), data.vcom[0].copy(), data.acom[0].copy()


# --- stateful estimator ---------------------------------------------------------------------
@dataclass
class ProprioSample:
    """One control step of robot state (world frame unless stated)."""

    joint_vel: np.ndarray  # (12,) rad/s
    joint_torque: np.ndarray  # (12,) N m
    foot_pos_world: np.ndarray  # (4, 3) m, feet FL, FR, RL, RR
    foot_vel_world: np.ndarray  # (4, 3) m/s
    foot_contact: np.ndarray  # (4,) bool
    qpos: np.ndarray  # (19,) MuJoCo free-floating qpos
    qvel: np.ndarray  # (18,)
    qacc: np.ndarray  # (18,)
    dt: float  # s since the previous sample
    # gravity vector (3,) m/s^2, or a magnitude g meaning (0, 0, -g)
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.62]))
    mass: float | None = None  # kg; None = the model's total mass
    command: np.ndarray | None = None  # (3,) commanded (vx, vy, wz); needed by ProprioConfig.gait_margin

    @classmethod
    def from_info(cls, info: dict, dt: float) -> "ProprioSample":
        """From a ScoutLocomotion-v0 step `info` (keys joint_vel, joint_torque, foot_pos, foot_vel,
        foot_contact, qpos, qvel, qacc, gravity, mass, command)."""
        return cls(joint_vel=info["joint_vel"], joint_torque=info["joint_torque"], foot_pos_world=info["foot_pos"],
                   foot_vel_world=info["foot_vel"], foot_contact=info["foot_contact"], qpos=info["qpos"],
                   qvel=info["qvel"], qacc=info["qacc"], dt=dt, gravity=info.get("gravity", 1.62),
                   mass=info.get("mass"), command=info.get("command"))

    def __post_init__(self):
        g = self.gravity
        if type(g) is float or np.ndim(g) == 0:  # a magnitude (info's usual float): straight down
            g = float(g)
            if not (math.isfinite(g) and g > 0):
                raise ValueError(f"gravity magnitude must be > 0 m/s^2, got {self.gravity}")
            self.gravity = np.array([0.0, 0.0, -g])
        for name, (shape, dtype) in _SAMPLE_FIELDS.items():
            a = getattr(self, name)
            if not (type(a) is np.ndarray and a.dtype is dtype):  # already what np.asarray would return
                a = np.asarray(a, dtype=dtype)
                setattr(self, name, a)
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        floats = [getattr(self, n) for n in _SAMPLE_FLOATS]
        if not np.isfinite(np.concatenate(floats, axis=None)).all():  # one check per sample
            name = next(n for n, a in zip(_SAMPLE_FLOATS, floats) if not np.isfinite(a).all())
            raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        dt = self.dt
        if not ((math.isfinite(dt) if type(dt) is float else np.isfinite(dt)) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {self.dt}")
        if self.mass is not None and not self.mass > 0:
            raise ValueError(f"mass must be > 0 kg, got {self.mass}")
        if not vector_norm(self.gravity) > 0:
            raise ValueError("gravity must be a non-zero vector")
        if self.command is not None:
            self.command = np.asarray(self.command, dtype=np.float64)
            if self.command.shape != (3,) or not np.isfinite(self.command).all():
                raise ValueError(f"command must be 3 finite values (vx, vy, wz), got {self.command}")


# ProprioSample's array fields: shape and dtype (np.asarray's dtype objects, compared by identity)
_SAMPLE_FIELDS = {"joint_vel": ((N_JOINTS,), np.dtype(np.float64)), "joint_torque": ((N_JOINTS,), np.dtype(np.float64)),
                  "foot_pos_world": ((N_FEET, 3), np.dtype(np.float64)), "foot_vel_world": ((N_FEET, 3), np.dtype(np.float64)),
                  "foot_contact": ((N_FEET,), np.dtype(bool)), "qpos": ((7 + N_JOINTS,), np.dtype(np.float64)),
                  "qvel": ((6 + N_JOINTS,), np.dtype(np.float64)), "qacc": ((6 + N_JOINTS,), np.dtype(np.float64)),
                  "gravity": ((3,), np.dtype(np.float64))}
_SAMPLE_FLOATS = tuple(n for n in _SAMPLE_FIELDS if n != "foot_contact")


@dataclass
class ProprioStep:
    """Per-step outputs of ProprioceptiveEstimator.update."""

    time: float
    slip: np.ndarray  # (4,) bool, eq. 5
    delta_v: np.ndarray  # (4,)
    delta_p: np.ndarray  # (4,) m
    slip_ratio: float  # NaN with no stance foot
    com: np.ndarray  # (3,) m
    com_acc: np.ndarray  # (3,) m/s^2, low-passed with com_acc_filter_s: the value eq. 7 uses
    gia: np.ndarray  # (3,) m/s^2, eq. 7
    n_support: int  # feet in the support polygon (in contact, or windowed if < 3 are)
    margin: float  # m, NaN if undefined
    gamma_bar: float  # 0..1, NaN if undefined
    t_p: float  # eq. 8, NaN if slip ratio or gamma_bar undefined
    power: float  # W, instantaneous joint power of the configured kind
    cot: float  # eq. 6 over the last cot_window_s; NaN below cot_min_distance
    footprint_xy: np.ndarray  # (K, 2) base xy then stance-feet xy


SPREAD_SPACING_M = 0.05  # half the 0.1 m global cell: every cell inside the disc gets a point


def spread_offsets(radius: float, spacing: float = SPREAD_SPACING_M) -> np.ndarray:
    """(K, 2) xy offsets on a square lattice inside a disc of `radius` (none for radius 0)."""
    if radius <= 0:
        return np.zeros((0, 2))
    g = np.arange(-radius, radius + 1e-9, spacing)
    xx, yy = np.meshgrid(g, g)
    inside = xx ** 2 + yy ** 2 <= radius ** 2
    return np.column_stack([xx[inside], yy[inside]])


class ProprioceptiveEstimator:
    """Slip, GIA stability, T_p and windowed CoT from a stream of ProprioSample."""

    def __init__(self, config: ProprioConfig = ProprioConfig(), model_path=None):
        import pinocchio as pin

        self.config = config
        self.model = load_pinocchio_model(model_path)
        if self.model.nq != 7 + N_JOINTS or self.model.nv != 6 + N_JOINTS:
            raise ValueError(f"expected a free-flyer 12-joint model, got nq={self.model.nq}, nv={self.model.nv}")
        self.data = self.model.createData()
        self.model_mass = float(pin.computeTotalMass(self.model))
        self._spread_xy = spread_offsets(config.spread_radius_m)
        # the per-step kernel trusts these; the reference functions raise on bad values
        slip_deviation(np.zeros(3), np.zeros(3), np.zeros(3), config.slip_v_ref)
        normalized_stability(0.0, config.margin_ref)
        proprio_traversability(0.0, 0.0, config.w_s, config.w_g)
        self.reset()

    def reset(self) -> None:
        self.time = 0.0
        self._prev_contact = np.zeros(N_FEET, dtype=bool)
        self._touchdown = np.full((N_FEET, 3), np.nan)
        self._last_contact_pos = np.full((N_FEET, 3), np.nan)
        self._last_contact_time = np.full(N_FEET, -np.inf)
        self._prev_base_xy = None
        self._com_acc_filtered = None  # low-passed CoM acceleration (com_acc_filter_s); the first sample starts it
        self._window = collections.deque()  # (time, dt, energy, distance)
        self._win_energy = 0.0
        self._win_dist = 0.0
        self.energy_total = 0.0  # J, of the configured power kind
        self.distance_total = 0.0  # m, horizontal base path
        self._mg_total = 0.0  # for cot_total with the mass/gravity in use

    def break_continuity(self) -> None:
        """Forget the history that assumes the robot moved continuously (touchdowns, recent contacts, the last base
        position, the CoM filter, the CoT window), keeping the totals: the robot was stood up elsewhere after a
        fall, and its first steps there must not be read against the fall site's contacts and path."""
        self._prev_contact = np.zeros(N_FEET, dtype=bool)
        self._touchdown = np.full((N_FEET, 3), np.nan)
        self._last_contact_pos = np.full((N_FEET, 3), np.nan)
        self._last_contact_time = np.full(N_FEET, -np.inf)
        self._prev_base_xy = None
        self._com_acc_filtered = None
        self._window = collections.deque()
        self._win_energy = 0.0
        self._win_dist = 0.0

    def margin_reference(self, sample: ProprioSample) -> float:
        """Eq. 8's gamma_bar normaliser for this sample: the fixed margin_ref, or the gait's flat-ground margin."""
        table = self.config.gait_margin
        if table is None:
            return self.config.margin_ref
        if sample.command is None:
            raise ValueError("ProprioConfig.gait_margin normalises by the commanded motion, but the sample has no "
                             "command (ProprioSample.command / info['command'])")
        return table(sample.command)

    @property
    def cot_total(self) -> float:
        """Eq. 6 over everything since reset (NaN below cot_min_distance)."""
        if self.distance_total < self.config.cot_min_distance or self._mg_total <= 0:
            return float("nan")
        return self.energy_total / (self._mg_total * self.distance_total)

    def update(self, sample) -> ProprioStep:
        s = sample if isinstance(sample, ProprioSample) else ProprioSample(**sample)
        cfg = self.config
        self.time += s.dt
        contact = s.foot_contact
        # GIA from the Pinocchio CoM acceleration
        q, v, a = mujoco_to_pinocchio_state(s.qpos, s.qvel, s.qacc)
        com, _, com_acc_raw = com_state(self.model, self.data, q, v, a)
        com_acc = self._com_acc_filtered = low_pass(self._com_acc_filtered, com_acc_raw, s.dt, cfg.com_acc_filter_s)
        a_gia = gravito_inertial_acceleration(s.gravity, com_acc)
        # slip (eq. 5; touchdown position recorded at the first stance sample), the windowed support
        # polygon (each foot's latest contact position), stability (eq. 7) and T_p (eq. 8)
        slip, dv, dp, rho, n_support, margin, gamma, t_p = _contact_step_kernel(
            contact, s.foot_pos_world, s.foot_vel_world, self.time, com, a_gia, self._prev_contact, self._touchdown,
            self._last_contact_pos, self._last_contact_time, cfg.slip_v_ref, cfg.eps_v, cfg.eps_p,
            cfg.support_window_s, self.margin_reference(s), cfg.w_s, cfg.w_g)
        # CoT (eq. 6) over a sliding window and in total
        power = float(joint_power(s.joint_torque, s.joint_vel, cfg.cot_power))
        base_xy = s.qpos[:2].copy()
        dist = 0.0 if self._prev_base_xy is None else vector_norm(base_xy - self._prev_base_xy)
        self._prev_base_xy = base_xy
        mass = s.mass if s.mass is not None else self.model_mass
        g = vector_norm(s.gravity)
        energy = power * s.dt
        self._window.append((self.time, energy, dist))
        self._win_energy += energy
        self._win_dist += dist
        while self._window and self._window[0][0] <= self.time - cfg.cot_window_s + 1e-12:
            _, e_old, d_old = self._window.popleft()
            self._win_energy -= e_old
            self._win_dist -= d_old
        cot = self._win_energy / (mass * g * self._win_dist) if self._win_dist >= cfg.cot_min_distance else float("nan")
        self.energy_total += energy
        self.distance_total += dist
        self._mg_total = mass * g
        footprint = np.concatenate([base_xy[None], s.foot_pos_world[contact, :2]], axis=0)
        if len(self._spread_xy):
            footprint = np.concatenate([footprint, base_xy[None] + self._spread_xy], axis=0)
        return ProprioStep(time=self.time, slip=slip, delta_v=dv, delta_p=dp, slip_ratio=float(rho), com=com,
                           com_acc=com_acc, gia=a_gia, n_support=int(n_support), margin=float(margin),
                           gamma_bar=float(gamma), t_p=float(t_p), power=power, cot=float(cot), footprint_xy=footprint)


def attribute_step(global_map, step: ProprioStep, layers=("traversability_proprio", "slip", "stability", "cot")):
    """Add one step's values to the distinct footprint cells of a GlobalGridMap (eq. 15).

    traversability_proprio <- T_p, slip <- slip ratio, stability <- gamma_bar, cot <- windowed
    CoT. NaN values and cells off the map are skipped and counted in the returned stats.
    Returns {layer: LayerUpdateStats}.
    """
    return attribute_step_window(global_map, step, layers)[0]


def attribute_step_window(global_map, step: ProprioStep,
                          layers=("traversability_proprio", "slip", "stability", "cot")):
    """attribute_step, also returning the window of the footprint cells (see GlobalGridMap.update_cells_under)."""
    values = {"traversability_proprio": step.t_p, "slip": step.slip_ratio, "stability": step.gamma_bar, "cot": step.cot}
    return global_map.update_cells_under(step.footprint_xy, {name: values[name] for name in layers})
