"""The digital twin: MuJoCo's UR3s following joint commands as the UR controller would.

The sim backend (`roboscope_gym.backends.sim`) is this twin alone; the ur backend mirrors the real
arms' measured joints into one and predicts each command on it before it is sent; the ur_rtde
stand-in plays the arms with one. Each control period the position target of every joint's servo
moves linearly from the previous command to the new one over the period's physics steps (servoJ
interpolates its targets likewise), with the command's joint velocity as feed-forward; model-based
gravity compensation carries the links and the forceps (the payload set on the wrist, as in the
paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

from roboscope_gym.config import ARM_NAMES, DEFAULT, RoboScopeConfig
from roboscope_gym.model.scene import ArmIndex, build_model


@dataclass
class MeasuredState:
    """What a backend measured of both arms and tools: joint arrays are (2, 6) in the order of
    `config.ARM_NAMES` (left, right), rad and rad/s; jaws (2,) rad per jaw; forces (2, 3) N in the
    world frame."""

    q: np.ndarray  # (2, 6) measured joint positions (rad)
    qd: np.ndarray  # (2, 6) measured joint velocities (rad/s)
    jaw: np.ndarray  # (2,) measured jaw angle (rad per jaw)
    time: float  # s since reset
    #: (2, 3) external force on each tool (N, world frame): what a wrist force sensor measures of
    #: the forceps (housing, shaft, jaws) less its own weight. The twin sums MuJoCo's contact
    #: forces on the tool's geoms; a UR3 gives its TCP force estimate, less its value at reset
    force: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    #: (2, 3) the part of `force` that the port rims and the box's top plate exert (N, world): the
    #: force on the trainee's port (the abdominal wall in surgery). The twin tells it apart by the
    #: geoms touched; a wrist sensor cannot (the `ur` backend gives NaN)
    force_port: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    #: what happened between this sample and the last, where the backend saw it (the twin: every
    #: physics step of the control period; None where it cannot tell): (2,) the shaft's largest
    #: distance from its port (m, MuJoCo's own kinematics), (2, 3) the force on each tool at the
    #: physics step where it was largest (N, world), (2, 6) each joint at the step where it was
    #: furthest past (or nearest to) a limit (rad)
    rcm_peak: np.ndarray | None = None
    force_peak: np.ndarray | None = None
    q_extreme: np.ndarray | None = None


class Twin:
    """Both simulated UR3s with their forceps and the box, stepped one control period at a time."""

    def __init__(self, cfg: RoboScopeConfig = DEFAULT, model: mujoco.MjModel | None = None):
        """The twin of `cfg` (or a `model` built from it), stepped at `cfg.control`'s rate."""
        self.cfg = cfg
        self.model = model if model is not None else build_model(cfg)
        self.data = mujoco.MjData(self.model)
        self.control_dt = cfg.control.dt
        if self.control_dt < self.model.opt.timestep - 1e-12:
            # a control period shorter than the physics step (500 Hz e-Series rate): one physics
            # step per period, so every command reaches the servos when it is sent
            self.model.opt.timestep = self.control_dt
        self.substeps = max(1, round(self.control_dt / self.model.opt.timestep))
        if abs(self.substeps * self.model.opt.timestep - self.control_dt) > 1e-9:
            raise ValueError(
                f"control period {self.control_dt} s is not a whole number of physics steps of "
                f"{self.model.opt.timestep} s; pick a rate that divides {1 / self.model.opt.timestep:.0f} Hz"
            )
        self.index = [ArmIndex.of(self.model, a) for a in ARM_NAMES]
        # all arms' actuators at once, in (arm, joint) order, for one fancy-index write per step
        self._act_pos = np.concatenate([i.act_pos for i in self.index])
        self._act_vel = np.concatenate([i.act_vel for i in self.index])
        self._act_jaw = np.array([i.act_jaw for i in self.index])
        self._q_cmd: np.ndarray = np.zeros((2, 6))
        self._qpos = np.array([i.qpos for i in self.index])  # (2, 6) qpos addresses of the joints
        self._dof = np.array([i.dof for i in self.index])
        self._jaw = np.array([i.jaw_qpos[0] for i in self.index])  # one jaw of each tool (the other mirrors it)
        #: per geom: the arm whose forceps (housing, shaft, jaws) it belongs to, or -1
        self.tool_owner = geom_owners(self.model, ("housing", "shaft", "jaw_a", "jaw_b"))
        #: per geom: whether it is part of a port (its rim) or the box's top plate
        self.port_geoms = port_geoms(self.model)
        #: the physics step `send` calls (MuJoCo's `mj_step`): an attribute so that a benchmark can
        #: time the physics in place (`bench.env`), inside the env, on the env's own states
        self.physics_step = mujoco.mj_step
        #: `keep` / `take_back`: MuJoCo's integration state (what the next step starts from) and the command
        self._kept_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._kept = np.empty(mujoco.mj_stateSize(self.model, self._kept_spec))
        self._kept_q_cmd = self._q_cmd.copy()
        #: the ports the shafts pivot in (site ids, `ARM_NAMES`' order) and the joints' ranges, for
        #: the period's peaks (`send`)
        self._port_site = np.array([self.model.site(f"port/{cfg.mount(a).port}").id for a in ARM_NAMES])
        self._flange_site = np.array([i.flange_site for i in self.index])
        joint_ids = np.array([[self.model.jnt_qposadr.tolist().index(a) for a in row] for row in self._qpos])
        self._lo, self._hi = self.model.jnt_range[joint_ids, 0], self.model.jnt_range[joint_ids, 1]
        self._rcm_peak = np.zeros(2)
        self._force_peak = np.zeros((2, 3))
        self._q_extreme = np.zeros((2, 6))

    def reset(self, q: np.ndarray, jaw: np.ndarray | None = None) -> MeasuredState:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        jaw = np.zeros(2) if jaw is None else np.asarray(jaw, float)
        for k, idx in enumerate(self.index):
            d.qpos[idx.qpos] = q[k]
            d.qpos[idx.jaw_qpos] = max(jaw[k], 0.0)
            d.ctrl[idx.act_pos] = q[k]
            d.ctrl[idx.act_vel] = 0.0
            d.ctrl[idx.act_jaw] = jaw[k]
        mujoco.mj_forward(m, d)
        self._q_cmd = np.array(q, dtype=float)
        self._rcm_peak[:] = 0.0
        self._force_peak[:] = 0.0
        self._q_extreme[:] = d.qpos[self._qpos]
        return self.read()

    def read(self) -> MeasuredState:
        d = self.data
        force, force_port = contact_forces(self.model, d, self.tool_owner, self.port_geoms)
        return MeasuredState(
            q=d.qpos[self._qpos],
            qd=d.qvel[self._dof],
            jaw=d.qpos[self._jaw],
            time=float(d.time),
            force=force,
            force_port=force_port,
            rcm_peak=self._rcm_peak.copy(),
            force_peak=self._force_peak.copy(),
            q_extreme=self._q_extreme.copy(),
        )

    def send(self, q: np.ndarray, qd: np.ndarray, jaw: np.ndarray) -> None:
        """Run one control period of physics toward the command (q, qd) and jaw targets."""
        m, d = self.model, self.data
        q = np.asarray(q, dtype=float).ravel()
        start = self._q_cmd.ravel()
        d.ctrl[self._act_vel] = np.ravel(qd)
        d.ctrl[self._act_jaw] = jaw
        n, physics = self.substeps, self.physics_step
        step = (q - start) / n
        self._rcm_peak[:] = 0.0
        self._force_peak[:] = 0.0
        peak_sq = np.zeros(2)
        self._q_extreme[:] = d.qpos[self._qpos]
        for j in range(1, n + 1):
            d.ctrl[self._act_pos] = start + step * j
            physics(m, d)
            self._sample(j > 1, peak_sq)
        self._q_cmd = q.reshape(2, 6).copy()

    def _sample(self, positions: bool, peak_sq: np.ndarray) -> None:
        """After a physics step: the step's contact forces on the tools and the joints it reached
        into the period's peaks; with `positions`, the shafts' distance from their ports in the
        kinematics MuJoCo computed at the step's start (the state after the step before: after
        `mj_step` the positions are the step's start, MuJoCo integrates last). So every physics
        step's end state is seen: the ones inside the period here, the period's last by whoever
        reads `read` (the measured rules' forward kinematics of the measured joints).

        The joints and the shafts in one compiled call (`_peaks`: 24 us of small numpy operations
        a physics step before, a fifth of PegTransfer's env step); the contact forces, when there
        are contacts, through MuJoCo's `mj_contactForce`."""
        d = self.data
        _peaks(d.qpos, self._qpos, self._lo, self._hi, self._q_extreme, d.site_xmat, d.site_xpos,
               self._flange_site, self._port_site, self._rcm_peak, positions)
        if d.ncon:
            f = contact_forces(self.model, d, self.tool_owner)
            sq = np.einsum("ij,ij->i", f, f)
            for k in np.flatnonzero(sq > peak_sq).tolist():
                peak_sq[k] = sq[k]
                self._force_peak[k] = f[k]

    def arm_q(self) -> np.ndarray:
        """(2, 6) the arms' joints now (a view: read only)."""
        return self.data.qpos[self._qpos]

    def set_arms(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Put the arms at joints `q` with velocities `qd` (2 x 6), everything else as it is, and
        recompute the kinematics (the twin mirroring the real arms' actual state)."""
        self.data.qpos[self._qpos] = q
        self.data.qvel[self._dof] = qd
        mujoco.mj_forward(self.model, self.data)

    def copy_state(self, other: Twin) -> None:
        """Take `other`'s whole simulation state (MuJoCo's data and the last joint command, which
        the next period's ramp starts from): `other` must run the same model (a forecast's copy)."""
        mujoco.mj_copyData(self.data, other.model, other.data)
        self._q_cmd = other._q_cmd.copy()

    def keep(self) -> None:
        """Keep the state a `send` would start from (MuJoCo's integration state: time, joints,
        velocities, controls, warm start; and the last joint command, which the next period's ramp
        starts from), so that `take_back` can undo a prediction that is not acted on."""
        mujoco.mj_getState(self.model, self.data, self._kept, self._kept_spec)
        self._kept_q_cmd = self._q_cmd.copy()

    def take_back(self) -> None:
        """Back to the state `keep` kept (the kinematics are recomputed by the next `send`'s step)."""
        mujoco.mj_setState(self.model, self.data, self._kept, self._kept_spec)
        self._q_cmd = self._kept_q_cmd.copy()

    def stop(self) -> None:
        """Servo to where the arms are, with zero velocity feed-forward."""
        state = self.read()
        for k, idx in enumerate(self.index):
            self.data.ctrl[idx.act_pos] = state.q[k]
            self.data.ctrl[idx.act_vel] = 0.0
        self._q_cmd = state.q.copy()

    def site_pose(self, site: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of a site in the world frame, from MuJoCo's own kinematics."""
        return self.data.site_xmat[site].reshape(3, 3).copy(), self.data.site_xpos[site].copy()


def geom_owners(model: mujoco.MjModel, parts: tuple[str, ...]) -> np.ndarray:
    """Per geom: the index (in `ARM_NAMES`) of the arm whose ``<arm>/<part>`` geom it is, or -1."""
    owner = np.full(model.ngeom, -1)
    for k, a in enumerate(ARM_NAMES):
        for part in parts:
            owner[model.geom(f"{a}/{part}").id] = k
    return owner


def port_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Per geom: True for the geoms of the ports (``port/<name>`` bodies) and the box's top plate
    (``box_top``), where a shaft rests on the port's rim."""
    names = [model.body(b).name for b in model.geom_bodyid]
    return np.array([n == "box_top" or n.startswith("port/") for n in names], bool)


@njit(cache=True)
def _peaks(qpos, qadr, lo, hi, extreme, site_xmat, site_xpos, flange, port, rcm_peak, positions):
    """`Twin._sample`'s joints and shafts: per arm k, each joint (qpos[qadr[k, j]]) replaces its
    entry of `extreme` where it is further past (or less far inside) its range [lo, hi]; with
    `positions`, `rcm_peak[k]` keeps the largest distance of the port site from the flange's
    z axis (the shaft's line), the port's x-y offset in the flange frame."""
    for k in range(qadr.shape[0]):
        for j in range(qadr.shape[1]):
            q = qpos[qadr[k, j]]
            e = extreme[k, j]
            if max(lo[k, j] - q, q - hi[k, j]) > max(lo[k, j] - e, e - hi[k, j]):
                extreme[k, j] = q
        if positions:
            R = site_xmat[flange[k]]  # row-major 3 x 3: column c is R[c], R[3 + c], R[6 + c]
            w0 = site_xpos[port[k], 0] - site_xpos[flange[k], 0]
            w1 = site_xpos[port[k], 1] - site_xpos[flange[k], 1]
            w2 = site_xpos[port[k], 2] - site_xpos[flange[k], 2]
            ex = R[0] * w0 + R[3] * w1 + R[6] * w2
            ey = R[1] * w0 + R[4] * w1 + R[7] * w2
            r = math.sqrt(ex * ex + ey * ey)
            if r > rcm_peak[k]:
                rcm_peak[k] = r


def contact_forces(model: mujoco.MjModel, data: mujoco.MjData, owner: np.ndarray, split: np.ndarray | None = None):
    """(n_arms, 3) total contact force (N, world frame) that everything else exerts on each arm's
    geoms of `owner` (see `geom_owners`): contacts between two geoms of one arm's set do not count.
    With `split` (a per-geom mask, e.g. `port_geoms`), a pair: the total and the part of it exerted
    by the geoms of the mask."""
    out = np.zeros((2, 3))
    part = np.zeros((2, 3))  # the split's part (returned with `split` only)
    n = data.ncon
    if not n:
        return out if split is None else (out, part)
    contact = data.contact  # (each `data.contact` makes a new accessor: taken once)
    geoms = contact.geom[:n]
    frames = contact.frame[:n].reshape(n, 3, 3)
    owners = owner[geoms]  # (ncon, 2)
    f = np.zeros(6)
    force = mujoco.mj_contactForce
    for i in np.flatnonzero(owners[:, 0] != owners[:, 1]).tolist():
        k1, k2 = owners[i].tolist()
        force(model, data, i, f)
        world = frames[i].T @ f[:3]  # force on geom2, from the contact frame
        if k2 >= 0:
            out[k2] += world
            if split is not None and split[geoms[i, 0]]:
                part[k2] += world
        if k1 >= 0:
            out[k1] -= world
            if split is not None and split[geoms[i, 1]]:
                part[k1] -= world
    return out if split is None else (out, part)
