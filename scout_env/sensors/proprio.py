"""Proprioceptive read-out from MuJoCo: IMU, joint encoders and torques, foot contacts.

The names and orders are the robot's (legs FL, FR, RL, RR; joints hip, thigh, calf).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LEGS = ("FL", "FR", "RL", "RR")
JOINTS = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in ("hip", "thigh", "calf"))
CONTACT_FORCE_THRESHOLD = 1.0  # N; a foot counts as in contact above this normal force (~7 % of its lunar stance load)


@dataclass(frozen=True)
class ProprioReading:
    gyro: np.ndarray              # (3,) rad/s, IMU frame
    accelerometer: np.ndarray     # (3,) m/s^2 specific force, IMU frame
    orientation: np.ndarray       # (4,) wxyz, IMU (= base) orientation in the world
    joint_pos: np.ndarray         # (12,) rad
    joint_vel: np.ndarray         # (12,) rad/s
    joint_torque: np.ndarray      # (12,) Nm, actuator output
    foot_force: np.ndarray        # (4, 3) N, ground reaction on each foot in the world frame
    foot_contact: np.ndarray      # (4,) bool


class ProprioSensors:
    """Reads `ProprioReading`s from an MjModel / MjData pair of the scout scene."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        sid = lambda n: model.sensor(n).adr[0]
        self._gyro, self._acc, self._quat = sid("imu_gyro"), sid("imu_acc"), sid("imu_quat")
        self._qadr = np.array([model.joint(j).qposadr[0] for j in JOINTS])
        self._vadr = np.array([model.joint(j).dofadr[0] for j in JOINTS])
        self.foot_geoms = np.array([model.geom(f"{leg}_foot").id for leg in LEGS])
        self._foot_of_geom = np.full(model.ngeom, -1, dtype=np.int64)  # geom id -> foot index, -1 if none
        self._foot_of_geom[self.foot_geoms] = np.arange(len(LEGS))
        self._wrench = np.zeros(6)

    def foot_forces(self, data: mujoco.MjData) -> np.ndarray:
        """(4, 3) world-frame contact force on each foot (summed over its contacts)."""
        ncon = data.ncon
        if ncon == 0:
            return np.zeros((4, 3))
        contact = data.contact  # one binding lookup per step, not one per contact
        # (foot of geom1, foot of geom2) of the contacts touching a foot; -1 = not a foot
        pairs = self._foot_of_geom[contact.geom[:ncon]].tolist()
        mine = [c for c, (k1, k2) in enumerate(pairs) if k1 >= 0 or k2 >= 0]
        if not mine:
            return np.zeros((4, 3))
        wrench = np.empty((len(mine), 6))
        for row, c in enumerate(mine):
            mujoco.mj_contactForce(self.model, data, c, wrench[row])
        # contact frame rows are (normal, t1, t2): world force = frame^T f, for all contacts in one
        # stacked matmul (the same BLAS product per contact as one matmul each, bit for bit)
        frames = contact.frame[mine].reshape(-1, 3, 3)
        force = np.matmul(frames.transpose(0, 2, 1), wrench[:, :3, None])[..., 0].tolist()
        # sums in contact order, as Python floats (the same IEEE additions as numpy's on rows):
        # the force acts on geom2, -force on geom1
        out = [[0.0, 0.0, 0.0] for _ in range(4)]
        for c, f in zip(mine, force):
            k1, k2 = pairs[c]
            if k1 >= 0:
                out[k1] = [a - b for a, b in zip(out[k1], f)]
            if k2 >= 0:
                out[k2] = [a + b for a, b in zip(out[k2], f)]
        return np.array(out)

    def read(self, data: mujoco.MjData) -> ProprioReading:
        s = data.sensordata
        force = self.foot_forces(data)
        return ProprioReading(
            gyro=s[self._gyro:self._gyro + 3].copy(),
            accelerometer=s[self._acc:self._acc + 3].copy(),
            orientation=s[self._quat:self._quat + 4].copy(),
            joint_pos=data.qpos[self._qadr],  # fancy indexing copies
            joint_vel=data.qvel[self._vadr],
            joint_torque=data.actuator_force.copy(),
            foot_force=force,
            foot_contact=force[:, 2] > CONTACT_FORCE_THRESHOLD,
        )
