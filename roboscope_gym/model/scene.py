"""Build the MuJoCo twin and find things in it by name.

`build_model` compiles `mjcf.scene_xml` with servo gains set from each joint's inertia at the home
configuration (kp = I w^2, kv = 2 zeta I w: the same bandwidth on every joint), and `ArmIndex`
holds the addresses of one arm's joints, actuators and sites so hot loops never look names up.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from roboscope_gym.config import DEFAULT, JOINT_NAMES, RoboScopeConfig
from roboscope_gym.model import mjcf


@dataclass(frozen=True)
class ArmIndex:
    """Indices of one arm in the scene model."""

    name: str
    qpos: np.ndarray  # 6 qpos addresses of the arm joints
    dof: np.ndarray  # 6 dof addresses
    act_pos: np.ndarray  # 6 position actuators
    act_vel: np.ndarray  # 6 velocity (feed-forward) actuators
    act_jaw: int
    jaw_qpos: np.ndarray  # 2 qpos addresses (jaw_a, jaw_b)
    flange_site: int
    tip_site: int
    shaft_geom: int

    @staticmethod
    def of(model: mujoco.MjModel, arm: str) -> ArmIndex:
        p = f"{arm}/"
        jid = [model.joint(p + j).id for j in JOINT_NAMES]
        return ArmIndex(
            name=arm,
            qpos=np.array([model.jnt_qposadr[j] for j in jid]),
            dof=np.array([model.jnt_dofadr[j] for j in jid]),
            act_pos=np.array([model.actuator(p + j).id for j in JOINT_NAMES]),
            act_vel=np.array([model.actuator(p + j + "_vel").id for j in JOINT_NAMES]),
            act_jaw=model.actuator(p + "jaw").id,
            jaw_qpos=np.array([model.jnt_qposadr[model.joint(p + n).id] for n in ("jaw_a_joint", "jaw_b_joint")]),
            flange_site=model.site(p + "flange").id,
            tip_site=model.site(p + "tool_tip").id,
            shaft_geom=model.geom(p + "shaft").id,
        )


def home_qpos(model: mujoco.MjModel, cfg: RoboScopeConfig = DEFAULT, exact: bool = True) -> np.ndarray:
    """qpos with both arms at home (`exact`: refined so the tools pass exactly through their
    ports; else the rounded seeds of the config) and the jaws closed."""
    # deferred: the placement pulls in Pinocchio and numba (~2 s); building the scene needs neither
    from roboscope_gym.model.placement import home_configuration

    q = model.qpos0.copy()
    for m in cfg.mounts:
        idx = ArmIndex.of(model, m.name)
        q[idx.qpos] = home_configuration(m.name, cfg) if exact else m.home
        q[idx.jaw_qpos] = 0.0
    return q


@functools.lru_cache(maxsize=4)
def _servo_gains(cfg: RoboScopeConfig) -> dict[str, tuple[float, float]]:
    """Per-joint (kp, kv) from the joint-space inertia at home (diagonal, armature included)."""
    model = mujoco.MjModel.from_xml_string(mjcf.scene_xml(cfg))
    data = mujoco.MjData(model)
    data.qpos[:] = home_qpos(model, cfg, exact=False)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    w = 2 * math.pi * cfg.servo.bandwidth_hz
    gains = {}
    for m in cfg.mounts:
        idx = ArmIndex.of(model, m.name)
        for k, j in enumerate(JOINT_NAMES):
            inertia = M[idx.dof[k], idx.dof[k]]
            gains[f"{m.name}/{j}"] = (inertia * w * w, 2 * cfg.servo.damping_ratio * inertia * w)
    return gains


def scene_xml_with_gains(cfg: RoboScopeConfig = DEFAULT, objects: str = "") -> str:
    """The scene MJCF with tuned servos and a task's `objects` (MJCF of world-body children)."""
    return mjcf.scene_xml(cfg, gains=_servo_gains(cfg), objects=objects)


def build_model(cfg: RoboScopeConfig = DEFAULT, objects: str = "") -> mujoco.MjModel:
    """The compiled twin with its servos tuned (and a task's objects); `reset_home` puts it at home."""
    return mujoco.MjModel.from_xml_string(scene_xml_with_gains(cfg, objects))


def reset_home(model: mujoco.MjModel, data: mujoco.MjData, cfg: RoboScopeConfig = DEFAULT) -> None:
    """Put both arms at home, servos holding there, jaws closed."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = home_qpos(model, cfg)
    for m in cfg.mounts:
        idx = ArmIndex.of(model, m.name)
        data.ctrl[idx.act_pos] = data.qpos[idx.qpos]
        data.ctrl[idx.act_vel] = 0.0
        data.ctrl[idx.act_jaw] = 0.0
    mujoco.mj_forward(model, data)
