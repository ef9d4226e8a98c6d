"""An independent witness of every physics step: the shaft, the joints and the tool forces read
from raw MuJoCo state, not from anything the guard or the runtime computed.

`PhysicsProbe.attach(twin)` wraps the twin's physics step (`Twin.physics_step`, MuJoCo's
``mj_step``) so that after every physics step (two per 125 Hz control tick) it reads, for each arm:

- the shaft's distance from its port: the ``<arm>/shaft`` capsule's axis (``geom_xpos``,
  ``geom_xmat``) against the ``port/<port>`` site (``site_xpos``), the perpendicular distance of
  the site from the capsule's line (m);
- how far any arm joint is past ``model.jnt_range`` (rad; negative: inside);
- the contact force on the arm's tool geoms (``<arm>/housing``, ``shaft``, ``jaw_a``, ``jaw_b``)
  from everything else, through ``mj_contactForce``: the net (vector sum, what the measured force
  rule and a wrist sensor see) and the largest single contact (N).

It knows nothing of the guard: it is what the bench (`bench.guard`) and the tests hold the guard
to. The samples are kept per physics step (`PhysicsProbe.rows`, one row per step, `COLUMNS`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from roboscope_gym.config import ARM_NAMES, RoboScopeConfig

#: the columns of a sample row: per arm (left, right) in `ARM_NAMES`' order
COLUMNS = ("shaft_off_axis_m", "joint_past_limit_rad", "net_force_N", "contact_force_max_N")
TOOL_PARTS = ("housing", "shaft", "jaw_a", "jaw_b")
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")


class PhysicsProbe:
    """Samples raw MuJoCo state after every physics step of a model (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, cfg: RoboScopeConfig):
        self.model, self.data = model, data
        self.shaft = np.array([model.geom(f"{a}/shaft").id for a in ARM_NAMES])
        self.port = np.array([model.site(f"port/{cfg.mount(a).port}").id for a in ARM_NAMES])
        joints = [[model.joint(f"{a}/{j}").id for j in ARM_JOINTS] for a in ARM_NAMES]
        self.qadr = np.array([[model.jnt_qposadr[j] for j in js] for js in joints])
        self.lo = np.array([[model.jnt_range[j, 0] for j in js] for js in joints])
        self.hi = np.array([[model.jnt_range[j, 1] for j in js] for js in joints])
        self.owner = np.full(model.ngeom, -1)
        for k, a in enumerate(ARM_NAMES):
            for part in TOOL_PARTS:
                self.owner[model.geom(f"{a}/{part}").id] = k
        self._f = np.zeros(6)
        self._kin = mujoco.MjData(model)  # the probe's own kinematics (see `sample`)
        self.rows: list[np.ndarray] = []
        self._step = mujoco.mj_step

    def sample(self) -> np.ndarray:
        """(len(COLUMNS), n_arms) of the state now. After `mj_step` the data's positions are the
        step's start (MuJoCo integrates last): the probe runs `mj_kinematics` on its own copy of
        the joints, so it reads where the arms are now and changes nothing the twin reads; the
        contacts and their forces are the step's own."""
        m, d, k = self.model, self.data, self._kin
        k.qpos[:] = d.qpos
        mujoco.mj_kinematics(m, k)
        c = k.geom_xpos[self.shaft]
        z = k.geom_xmat[self.shaft].reshape(-1, 3, 3)[:, :, 2]
        r = k.site_xpos[self.port] - c
        off = r - np.einsum("ij,ij->i", r, z)[:, None] * z
        out = np.zeros((len(COLUMNS), len(ARM_NAMES)))
        out[0] = np.linalg.norm(off, axis=1)
        q = d.qpos[self.qadr]
        out[1] = np.maximum(self.lo - q, q - self.hi).max(axis=1)
        n = d.ncon
        if n:
            geoms = d.contact.geom[:n]
            frames = d.contact.frame[:n].reshape(n, 3, 3)
            own = self.owner[geoms]
            net = np.zeros((len(ARM_NAMES), 3))
            for i in np.flatnonzero(own[:, 0] != own[:, 1]).tolist():
                mujoco.mj_contactForce(m, d, i, self._f)
                w = frames[i].T @ self._f[:3]  # on geom2, world frame
                size = float(np.linalg.norm(w))
                k1, k2 = own[i].tolist()
                if k2 >= 0:
                    net[k2] += w
                    out[3, k2] = max(out[3, k2], size)
                if k1 >= 0:
                    net[k1] -= w
                    out[3, k1] = max(out[3, k1], size)
            out[2] = np.linalg.norm(net, axis=1)
        return out

    def attach(self, twin) -> PhysicsProbe:
        """Sample after every physics step `twin` takes (its `physics_step`, called by `send`)."""
        step = twin.physics_step

        def stepped(m, d):
            step(m, d)
            self.rows.append(self.sample())

        twin.physics_step = stepped
        return self

    def take(self) -> np.ndarray:
        """(n_steps, len(COLUMNS), n_arms) the samples since the last `take`, and forget them."""
        out = np.array(self.rows).reshape(-1, len(COLUMNS), len(ARM_NAMES))
        self.rows = []
        return out
