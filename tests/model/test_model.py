"""The MJCF twin: names, dimensions and the physics the later tasks rely on."""

import math

import mujoco
import numpy as np
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT, JOINT_NAMES, JOINT_SPEED_LIMIT, UR3_PAYLOAD_MAX
from roboscope_gym.model.scene import ArmIndex, build_model, reset_home


@pytest.fixture(scope="module")
def model():
    return build_model()


def test_names_follow_ur(model):
    for arm in ARM_NAMES:
        for j in JOINT_NAMES:
            assert model.joint(f"{arm}/{j}").id >= 0
        for site in ("flange", "tool_tip"):
            assert model.site(f"{arm}/{site}").id >= 0
        assert model.geom(f"{arm}/shaft").type == mujoco.mjtGeom.mjGEOM_CAPSULE
    for cam in ("endoscope", "stereo_left", "stereo_right", "overview"):
        assert model.camera(cam).id >= 0


def test_joint_ranges(model):
    for arm in ARM_NAMES:
        for i, j in enumerate(JOINT_NAMES):
            lo, hi = model.jnt_range[model.joint(f"{arm}/{j}").id]
            expected = math.pi if j == "elbow_joint" else 2 * math.pi
            assert lo == pytest.approx(-expected) and hi == pytest.approx(expected)
    assert JOINT_SPEED_LIMIT[:3] == pytest.approx([math.pi] * 3)
    assert JOINT_SPEED_LIMIT[3:] == pytest.approx([2 * math.pi] * 3)


def test_box_and_ports(model):
    b = DEFAULT.box
    assert b.interior == (0.30, 0.20, 0.15)
    ports = [model.site(i).name for i in range(model.nsite) if model.site(i).name.startswith("port/")]
    assert len(ports) >= 4
    shaft_r = model.geom_size[model.geom("left/shaft").id][0]
    assert shaft_r == pytest.approx(0.0025)
    # the rim's inner faces are at the port radius: 8 mm hole, 1.5 mm radial clearance
    for name, x, y in b.ports:
        rims = [i for i in range(model.ngeom) if model.geom(i).name.startswith(f"port/{name}/rim_")]
        assert len(rims) == b.rim_segments
        inner = [np.hypot(*(model.geom_pos[g][:2] - [x, y])) - model.geom_size[g][0] for g in rims]
        assert np.allclose(inner, 0.004, atol=1e-9)
    assert b.port_radius - shaft_r == pytest.approx(0.0015)


def test_payload_and_masses(model):
    arm = sum(model.body_mass[model.body(f"left/{n}").id] for n in
              ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"))
    assert arm == pytest.approx(2.0 + 3.42 + 1.26 + 0.8 + 0.8 + 0.35)
    tool = sum(model.body_mass[model.body(f"left/{n}").id] for n in ("forceps", "jaw_a", "jaw_b"))
    assert 0.2 < tool < UR3_PAYLOAD_MAX  # realistic, within the UR3's 3 kg payload
    assert tool == pytest.approx(DEFAULT.tool.payload)


def test_home_is_collision_free_and_through_ports(model):
    d = mujoco.MjData(model)
    reset_home(model, d)
    names = [(model.geom(c.geom1).name, model.geom(c.geom2).name) for c in d.contact[: d.ncon]]
    assert names == []
    for arm in ARM_NAMES:
        R = d.site(f"{arm}/flange").xmat.reshape(3, 3)
        p = d.site(f"{arm}/flange").xpos
        port = d.site(f"port/{DEFAULT.mount(arm).port}").xpos
        w = port - p
        assert np.linalg.norm(w - (w @ R[:, 2]) * R[:, 2]) < 1e-8  # the shaft axis passes through the port


def test_servos_hold_home_against_gravity(model):
    d = mujoco.MjData(model)
    reset_home(model, d)
    q0 = d.qpos.copy()
    for _ in range(500):  # 1 s
        mujoco.mj_step(model, d)
    idx = [ArmIndex.of(model, a) for a in ARM_NAMES]
    drift = max(np.abs(d.qpos[i.qpos] - q0[i.qpos]).max() for i in idx)
    assert drift < 1e-4


def test_shaft_hits_the_rim_when_pushed_off_the_pivot(model):
    """Moving the flange sideways without pivoting drives the shaft into the port rim: the
    contact appears and the shaft is stopped near the 1.5 mm clearance."""
    d = mujoco.MjData(model)
    reset_home(model, d)
    idx = ArmIndex.of(model, "left")
    # shoulder pan swings the whole tool sideways: not a pivot about the port
    start = d.qpos[idx.qpos].copy()
    rims = {i for i in range(model.ngeom) if model.geom(i).name.startswith("port/left/rim_")}
    touched = False
    for k in range(400):  # ramp the pan by 0.05 rad over 0.4 s, then hold
        target = start.copy()
        target[0] += 0.05 * min(1.0, k / 200)
        d.ctrl[idx.act_pos] = target
        mujoco.mj_step(model, d)
        for c in d.contact[: d.ncon]:
            if {c.geom1, c.geom2} & rims and idx.shaft_geom in (c.geom1, c.geom2):
                touched = True
    assert touched
    R = d.site("left/flange").xmat.reshape(3, 3)
    w = d.site("port/left").xpos - d.site("left/flange").xpos
    off = np.linalg.norm(w - (w @ R[:, 2]) * R[:, 2])
    assert off < 0.0015 + 0.001  # held by the rim (plus contact softness), not passed through it


def test_jaws_grasp_and_lift_a_block_by_friction():
    """A 2 g block on the box floor: the left tool comes down over it, closes its jaws and lifts
    3 cm. The block rises with the jaws, held only by contact forces (no weld, no attachment)."""
    from roboscope_gym.model.twin import Twin
    from roboscope_gym.rcm.system import RCMSystem

    port = DEFAULT.box.port_position("left")
    below = np.array([port[0], port[1], 0.012])
    block = (f'<body name="block" pos="{below[0]} {below[1]} 0.0101"><freejoint/>'
             f'<geom name="block" class="object" type="box" size="0.003 0.003 0.01" mass="0.002"/></body>')
    m = build_model(objects=block)
    assert m.neq == 2  # only the two jaw couplings: nothing ties the block to a tool
    sim = Twin(model=m)
    s = RCMSystem()
    q0 = s.reset()
    s.targets[0].opening = 1.0
    sim.reset(q0, jaw=np.array([DEFAULT.tool.jaw_open, 0.0]))
    rolls = np.array([t.roll for t in s.targets])
    right = s.targets[1].tip.copy()

    def move(goal, seconds):
        start = s.targets[0].tip.copy()
        n = int(seconds / s.dt)
        for k in range(n):
            r = s.track(np.array([start + (goal - start) * (k + 1) / n, right]), rolls)
            sim.send(r.q, r.qd, r.jaw)

    move(below + [0, 0, 0.025], 2.0)
    move(below, 1.0)
    close = np.zeros(10)
    close[4] = 1.0
    for _ in range(100):
        r = s.tick(close)
        sim.send(r.q, r.qd, r.jaw)
    z0 = sim.data.body("block").xpos[2]
    move(below + [0, 0, 0.03], 1.5)
    for _ in range(60):  # hold up there
        r = s.track(np.array([s.targets[0].tip, right]), rolls)
        sim.send(r.q, r.qd, r.jaw)
    assert sim.data.body("block").xpos[2] - z0 > 0.02
    touching = {m.geom(g).name for c in sim.data.contact[: sim.data.ncon] for g in (c.geom1, c.geom2)}
    assert {"left/jaw_a", "left/jaw_b", "block"} <= touching
    assert not any(n.startswith("box/") for n in touching)  # off the floor, in the jaws
