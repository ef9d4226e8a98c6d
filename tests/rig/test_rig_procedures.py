"""The rig's set-up procedures: the mathematics (exact synthetic data, noise, ill-conditioning), the
procedures on the twin (`SimRigArm`: the sim's truth recovered from noisy touches and wrenches,
refusals), the real arm's wrapper against a fake ur_rtde pair, and the `roboscope rig` commands."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roboscope_gym.rig.calibration import (
    gravity_wrench,
    matrix_to_rotvec,
    payload_from_wrenches,
    pivot_from_touches,
    pose_to_rt,
    rotvec_to_matrix,
    rt_to_pose,
    tcp_from_touches,
)

TRUE_TCP = np.array([0.0005, -0.0003, 0.2978])


def _tilted(rng, n, tilt=(0.3, 0.6)):
    """n flange orientations: the tool axis tilted from straight down toward spread sides, rolled."""
    out = []
    for i in range(n):
        th = rng.uniform(*tilt)
        az = 2 * math.pi * i / n + rng.uniform(-0.3, 0.3)
        axis = np.array([math.sin(az), -math.cos(az), 0.0])
        down = rotvec_to_matrix([math.pi, 0.0, 0.0])  # flange z pointing down
        out.append(rotvec_to_matrix(th * axis) @ down @ rotvec_to_matrix([0.0, 0.0, rng.uniform(-1.0, 1.0)]))
    return np.array(out)


# ---------------------------------------------------------------------------------------------
# The mathematics
# ---------------------------------------------------------------------------------------------


def test_rotation_vectors_round_trip(rng):
    for v in [*rng.normal(0.0, 1.5, (20, 3)), [0.0, 0.0, 0.0], [1e-9, 0.0, 0.0], [0.0, 0.0, math.pi],
              [0.0, math.pi - 1e-6, 0.0], [2.0, -1.0, 0.5]]:
        R = rotvec_to_matrix(v)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-9)
    R, p = pose_to_rt([0.1, 0.2, 0.3, 0.0, 0.0, math.pi / 2])
    assert np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) and np.allclose(p, [0.1, 0.2, 0.3])
    assert np.allclose(rt_to_pose(R, p), [0.1, 0.2, 0.3, 0.0, 0.0, math.pi / 2])
    with pytest.raises(ValueError, match="6 numbers"):
        pose_to_rt([1.0, 2.0, 3.0])


def test_tcp_exact_touches(rng):
    c = np.array([0.12, -0.05, 0.01])
    Rs = _tilted(rng, 4)
    ps = c - Rs @ TRUE_TCP
    r = tcp_from_touches(Rs, ps)
    assert np.allclose(r.tcp, TRUE_TCP, atol=1e-12) and np.allclose(r.point, c, atol=1e-12)
    assert r.rms < 1e-12 and r.max < 1e-12 and r.n == 4 and np.all(r.tcp_std < 1e-10)
    assert r.condition > 0.15  # tilts of 17-34 degrees toward four sides


def test_tcp_with_noise_within_its_standard_error(rng):
    """Many noisy touches: the residual RMS estimates the touch noise (sigma sqrt((3n - 6) / n)) and
    the TCP lies within 4 standard errors of the truth on each axis."""
    sigma, n = 0.0002, 30
    c = np.array([0.0, 0.0, 0.0])
    Rs = _tilted(rng, n)
    ps = c - Rs @ TRUE_TCP + rng.normal(0.0, sigma, (n, 3))
    r = tcp_from_touches(Rs, ps)
    expected_rms = sigma * math.sqrt((3 * n - 6) / n)
    assert 0.8 * expected_rms < r.rms < 1.2 * expected_rms
    assert np.all(np.abs(r.tcp - TRUE_TCP) < 4 * r.tcp_std)
    assert np.linalg.norm(r.tcp - TRUE_TCP) < 0.0003


def test_tcp_ill_conditioned_touches():
    """The same orientation every time, or turned about the tool's own axis only: the TCP is
    undetermined (along the axis) and the conditioning says so."""
    R0 = rotvec_to_matrix([math.pi, 0.0, 0.0])
    same = np.array([R0] * 4)
    assert tcp_from_touches(same, np.zeros((4, 3)) - same @ TRUE_TCP).condition < 1e-9
    rolls = np.array([R0 @ rotvec_to_matrix([0.0, 0.0, a]) for a in (0.0, 0.8, 1.6, 2.4)])
    r = tcp_from_touches(rolls, -(rolls @ TRUE_TCP))
    assert r.condition < 1e-9 and r.rms < 1e-9  # a perfect fit that determines nothing along z
    with pytest.raises(ValueError, match="at least 3"):
        tcp_from_touches(same[:2], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        tcp_from_touches(same, np.zeros((3, 3)))


def test_pivot_from_touches(rng):
    Rs = _tilted(rng, 3, tilt=(0.0, 0.2))
    pivot = np.array([-0.05, -0.03, 0.1525])
    offsets = np.array([[0.0003, 0.0, 0.0], [-0.0003, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ps = pivot + offsets - Rs @ TRUE_TCP
    r = pivot_from_touches(Rs, ps, TRUE_TCP)
    assert np.allclose(r.point, pivot, atol=1e-12) and r.n == 3
    assert r.max == pytest.approx(0.0003) and r.rms == pytest.approx(0.0003 * math.sqrt(2 / 3))
    assert np.allclose(r.tips, pivot + offsets)


def test_gravity_wrench_about_tcp_and_flange():
    R = rotvec_to_matrix([0.3, -0.4, 0.2])
    cog = np.array([0.001, -0.002, 0.05])
    w0 = gravity_wrench(R, 0.35, cog)
    wt = gravity_wrench(R, 0.35, cog, tcp=TRUE_TCP)
    assert np.allclose(w0[:3], [0.0, 0.0, -0.35 * 9.81]) and np.allclose(wt[:3], w0[:3])
    assert np.allclose(w0[3:], np.cross(R @ cog, w0[:3]))
    assert np.allclose(wt[3:], w0[3:] - np.cross(R @ TRUE_TCP, w0[:3]))  # the same torque, moved to the tip


def test_payload_exact_with_sensor_offsets(rng):
    m, cog = 0.348, np.array([0.001, -0.002, 0.052])
    bf, bt = np.array([0.3, -0.2, 0.5]), np.array([0.01, 0.02, -0.03])
    Rs = _tilted(rng, 5, tilt=(0.8, 1.5))
    W = []
    for R in Rs:  # offsets constant in the sensor (flange) frame, the torque reported about the TCP
        w = gravity_wrench(R, m, cog) + np.concatenate([R @ bf, R @ bt])
        W.append(np.concatenate([w[:3], w[3:] - np.cross(R @ TRUE_TCP, w[:3])]))
    r = payload_from_wrenches(Rs, W, tcp=TRUE_TCP)
    assert r.mass == pytest.approx(m, abs=1e-12) and np.allclose(r.cog, cog, atol=1e-12)
    assert np.allclose(r.force_bias, bf, atol=1e-12) and np.allclose(r.torque_bias, bt, atol=1e-12)
    assert r.force_rms < 1e-12 and r.torque_rms < 1e-12 and r.condition > 0.2
    # without the offsets in the model the same data do not fit
    r0 = payload_from_wrenches(Rs, W, tcp=TRUE_TCP, bias=False)
    assert r0.force_rms > 0.1


def test_payload_noise_and_ill_conditioning(rng):
    m, cog = 0.348, np.array([0.0, 0.0, 0.052])
    Rs = _tilted(rng, 12, tilt=(0.8, 1.5))
    W = [gravity_wrench(R, m, cog) + np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.005, 3)]) for R in Rs]
    r = payload_from_wrenches(Rs, W)
    assert abs(r.mass - m) < 4 * r.mass_std < 0.02 and np.all(np.abs(r.cog - cog) < 4 * r.cog_std)
    assert 0.03 < r.force_rms < 0.15 and 0.003 < r.torque_rms < 0.015  # ~ sigma sqrt(3 - 12/n)
    # the tool hanging straight down, only wrist 3 turned: gravity is the same in the flange frame
    down = rotvec_to_matrix([math.pi, 0.0, 0.0])
    Rz = np.array([down @ rotvec_to_matrix([0.0, 0.0, a]) for a in (0.0, 1.0, 2.0, 3.0)])
    r = payload_from_wrenches(Rz, [gravity_wrench(R, m, cog) for R in Rz])
    assert r.condition < 1e-9
    with pytest.raises(ValueError, match="at least 3"):
        payload_from_wrenches(Rs[:2], W[:2])
    assert payload_from_wrenches(Rs[:2], [gravity_wrench(R, m, cog) for R in Rs[:2]], bias=False).mass == pytest.approx(m)


# ---------------------------------------------------------------------------------------------
# The procedures on the twin
# ---------------------------------------------------------------------------------------------

from roboscope_gym.config import ARM_NAMES, DEFAULT  # noqa: E402
from roboscope_gym.rig.procedures import (  # noqa: E402
    Aborted,
    Action,
    Refused,
    RigArm,
    RigArmError,
    SimGuide,
    SimNoise,
    SimRigArm,
    UrRigArm,
    calibrate_tcp,
    check_tcp,
    connect_arm,
    estimate_payload,
    register_port,
    set_payload,
    tool_payload,
    validate_payload,
)

EXACT = SimNoise(touch=0.0, force=0.0, torque=0.0)


def _guide(arm: SimRigArm, log: list | None = None) -> SimGuide:
    return SimGuide(arm.operator, echo=(log.append if log is not None else (lambda _text: None)))


def test_sim_tool_payload_is_the_twins_forceps():
    m, cog = tool_payload(DEFAULT, "left")
    t = DEFAULT.tool
    assert m == pytest.approx(t.payload)  # housing, shaft, two jaws
    com_z = (t.housing_mass * t.housing_length / 2 + t.shaft_mass * (t.shaft_root + t.shaft_radius + t.hinge) / 2
             + 2 * t.jaw_mass * (t.hinge + t.jaw_length / 2)) / t.payload
    assert np.allclose(cog, [0.0, 0.0, com_z], atol=1e-4)


@pytest.mark.parametrize("arm", ARM_NAMES)
def test_sim_procedures_exact_without_noise(arm):
    """Noise-free, each procedure recovers the sim's truth to the IK's precision: the flange read
    back from MuJoCo in the base frame, the base frame to the world, the TCP, the wrench."""
    a = SimRigArm(arm, DEFAULT, true_tcp=TRUE_TCP, noise=EXACT, seed=3)
    assert isinstance(a, RigArm)
    g = _guide(a)
    r = calibrate_tcp(a, g, n=4)
    assert np.allclose(r.tcp, TRUE_TCP, atol=1e-7) and r.max < 1e-7
    assert np.allclose(a.kin.base.act(r.point), a.operator.point, atol=1e-7)  # the point, base -> world
    assert a.calls[-1] == ("set_tcp", pytest.approx([*TRUE_TCP, 0.0, 0.0, 0.0], abs=1e-7))
    m = DEFAULT.mount(arm)
    p = register_port(a, g, r.tcp, m.base_pos, m.base_yaw)
    assert np.allclose(p.point, DEFAULT.box.port_position(m.port), atol=1e-7) and p.max < 1e-7
    w = estimate_payload(a, g, r.tcp)
    assert w.mass == pytest.approx(a.true_mass, abs=1e-9) and np.allclose(w.cog, a.true_cog, atol=1e-8)
    assert a.calls[-1] == ("set_payload", pytest.approx(a.true_mass), pytest.approx(a.true_cog.tolist(), abs=1e-8))
    assert np.allclose(a.wrench(), 0.0, atol=1e-9)  # with the payload set, the wrist reads nothing
    assert not a.freedrive_on


def test_sim_tcp_recovers_the_truth_from_noisy_touches():
    """0.2 mm touch noise, 4 (and 6) touches tilted 15-35 degrees: over 10 runs each TCP within
    1 mm of the truth and their median within 0.4 mm. Measured (`python -m
    roboscope_gym.rig.accuracy --seeds 200`, 400 runs each; docs/rig.md): 4 touches median 0.28 mm,
    95 % 0.57 mm, max 0.82 mm; 6 touches median 0.24 mm, 95 % 0.45 mm, max 0.72 mm."""
    for n in (4, 6):
        errs = []
        for k, arm in enumerate(ARM_NAMES):
            for seed in range(5):
                a = SimRigArm(arm, DEFAULT, true_tcp=TRUE_TCP, seed=7000 + 100 * k + seed + 10 * n)
                errs.append(np.linalg.norm(calibrate_tcp(a, _guide(a), n=n).tcp - TRUE_TCP))
        assert max(errs) < 0.001 and np.median(errs) < 0.0004, (n, np.round(1e3 * np.array(errs), 3))


def test_sim_port_and_payload_recover_the_truth():
    """The pivot (3 touches, the sim's TCP) within 0.5 mm of the twin's port; the payload (6
    orientations, 0.05 N / 0.005 N m noise) within 5 % and 5 mm, the cog's median error within
    2.5 mm. Measured over 400 runs (docs/rig.md): pivot max 0.44 mm; mass max 2.2 %; cog median
    1.5 mm, 95 % 2.8 mm, max 4.6 mm."""
    cog_errs = []
    for k, arm in enumerate(ARM_NAMES):
        m = DEFAULT.mount(arm)
        for seed in range(4):
            a = SimRigArm(arm, DEFAULT, true_tcp=TRUE_TCP, seed=500 + 10 * k + seed)
            p = register_port(a, _guide(a), TRUE_TCP, m.base_pos, m.base_yaw, n=3)
            assert np.linalg.norm(p.point - DEFAULT.box.port_position(m.port)) < 0.0005
            w = estimate_payload(a, _guide(a), TRUE_TCP, n=6)
            cog_errs.append(np.linalg.norm(w.cog - a.true_cog))
            assert abs(w.mass / a.true_mass - 1) < 0.05 and cog_errs[-1] < 0.005
    assert np.median(cog_errs) < 0.0025


def test_sim_tcp_refused_when_touches_disagree():
    # the hand shakes: 1.5 mm per touch
    a = SimRigArm("left", DEFAULT, noise=SimNoise(touch=0.0015), seed=1)
    with pytest.raises(Refused, match="the touches disagree") as e:
        calibrate_tcp(a, _guide(a), n=4)
    assert e.value.result.max > 0.001
    assert not any(c[0] == "set_tcp" for c in a.calls) and not a.freedrive_on
    # one touch of another point, 5 mm away
    a = SimRigArm("right", DEFAULT, noise=SimNoise(touch=0.0001), seed=2, operator=dict(misses={2: (0.005, 0.0, 0.0)}))
    with pytest.raises(Refused, match=r"the touches disagree.*\(touch \d\)"):
        calibrate_tcp(a, _guide(a), n=5)
    # the threshold is the option's: a 1.2 mm residual passes at 1.5 mm
    ok = replace(e.value.result, tcp=TRUE_TCP, max=0.0012, condition=0.3)
    with pytest.raises(Refused, match="max 1.20 mm"):
        check_tcp(ok, max_residual=0.001)
    check_tcp(ok, max_residual=0.0015)
    with pytest.raises(Refused, match="off the flange axis"):
        check_tcp(replace(ok, tcp=np.array([0.0025, 0.0, 0.29])), max_residual=0.0015)
    with pytest.raises(Refused, match="100 to 500 mm"):
        check_tcp(replace(ok, tcp=np.array([0.0, 0.0, 0.05])), max_residual=0.0015)


def test_sim_tcp_refused_when_orientations_too_alike():
    a = SimRigArm("left", DEFAULT, seed=4, operator=dict(tilt=(0.0, math.radians(1.0)), roll=(0.0, math.radians(1.0))))
    with pytest.raises(Refused, match="touch from more different angles") as e:
        calibrate_tcp(a, _guide(a), n=4)
    assert e.value.result.condition < math.radians(2.0)
    assert not any(c[0] == "set_tcp" for c in a.calls)


def test_sim_operator_moves_the_arm_only_in_freedrive():
    a = SimRigArm("left", DEFAULT, seed=0)
    q = a.q
    with pytest.raises(RuntimeError, match="freedrive is off"):
        a.operator.act(Action("touch", 0))
    assert np.array_equal(a.q, q)
    log = []
    calibrate_tcp(a, _guide(a, log), n=4)
    assert [c for c in a.calls if c[0] == "freedrive"] == [("freedrive", True), ("freedrive", False)]
    assert sum("Touch" in t for t in log) == 4 and not np.array_equal(a.q, q)


def test_sim_payload_refusals_restore_the_rigs_payload():
    rig_payload = (0.348, [0.0, 0.0, 0.05])
    # only wrist 3 turned with the tool hanging down: ill-conditioned
    a = SimRigArm("left", DEFAULT, seed=0, operator=dict(orient_tilt=(0.0, math.radians(0.5))))
    with pytest.raises(Refused, match="too alike"):
        estimate_payload(a, _guide(a), TRUE_TCP, n=4, restore=rig_payload)
    assert a.calls[-1] == ("set_payload", 0.348, [0.0, 0.0, 0.05])
    assert ("set_payload", 0.0, [0.0, 0.0, 0.0]) in a.calls  # zero while it ran

    # a hand on the tool in one orientation: 3 N the payload cannot explain
    class Pushed(SimRigArm):
        reads = 0

        def wrench(self):
            self.reads += 1
            return super().wrench() + (np.array([3.0, 0, 0, 0, 0, 0]) if self.reads == 3 else 0.0)

    a = Pushed("right", DEFAULT, seed=0)
    with pytest.raises(Refused, match="do not fit one payload"):
        estimate_payload(a, _guide(a), TRUE_TCP, n=6, restore=rig_payload)
    assert a.calls[-1] == ("set_payload", 0.348, [0.0, 0.0, 0.05]) and not a.freedrive_on
    # a dry run (apply=False) also puts the rig's payload back
    a = SimRigArm("left", DEFAULT, seed=0)
    estimate_payload(a, _guide(a), TRUE_TCP, restore=rig_payload, apply=False)
    assert a.calls[-1] == ("set_payload", 0.348, [0.0, 0.0, 0.05])


def test_payload_estimate_waits_for_the_arm_to_be_still():
    """A flange that moves between the two reads around the wrench is read again, then refused."""

    class Drifting(SimRigArm):
        drift = 2

        def flange_pose(self):
            R, p = super().flange_pose()
            if self.drift > 0 and not self.freedrive_on:
                self.drift -= 1
                p = p + 0.002 * self.drift
            return R, p

    a = Drifting("left", DEFAULT, noise=EXACT, seed=0)
    log = []
    r = estimate_payload(a, _guide(a, log), TRUE_TCP, n=4)
    assert any("moved while" in t for t in log) and r.mass == pytest.approx(a.true_mass, abs=1e-9)
    a = Drifting("left", DEFAULT, seed=0)
    a.drift = 100
    with pytest.raises(Refused, match="kept moving"):
        estimate_payload(a, _guide(a), TRUE_TCP, n=4)


def test_given_payload_validated_and_sent():
    a = SimRigArm("left", DEFAULT, seed=0)
    assert set_payload(a, 0.4, [0.0, 0.001, 0.06])[0] == 0.4
    assert a.calls[-1] == ("set_payload", 0.4, [0.0, 0.001, 0.06])
    for mass, cog, msg in ((0.0, (0, 0, 0.05), "more than 0"), (-1.0, (0, 0, 0.05), "more than 0"),
                           (3.5, (0, 0, 0.05), "rated payload"), (float("nan"), (0, 0, 0.05), "more than 0"),
                           (0.4, (0, 0, 0.6), "from the flange"), (0.4, (0, 0), "3 numbers")):
        with pytest.raises(ValueError, match=msg):
            validate_payload(mass, cog)
    with pytest.raises(ValueError):
        set_payload(a, 3.5, [0.0, 0.0, 0.05])
    assert a.calls[-1] == ("set_payload", 0.4, [0.0, 0.001, 0.06])  # nothing sent


# ---------------------------------------------------------------------------------------------
# The real arm's wrapper, against a fake ur_rtde pair
# ---------------------------------------------------------------------------------------------


class FakeUR:
    """A UR arm's control and receive interfaces as ur_rtde names them: the flange at `poses[k]`
    (advanced by `advance`), the tool's weight (mass, cog) less the declared payload as its TCP
    wrench; every call recorded."""

    def __init__(self, poses, mass=0.348, cog=(0.0, 0.0, 0.052), ok=True):
        self.poses, self.k, self.mass, self.cog, self.ok = list(poses), 0, mass, np.array(cog), ok
        self.calls: list[tuple] = []
        self.tcp, self.payload = np.zeros(6), (0.0, np.zeros(3))
        outer = self

        class Control:
            def getActualToolFlangePose(self):
                outer.calls.append(("getActualToolFlangePose",))
                return list(outer.poses[outer.k])

            def teachMode(self):
                outer.calls.append(("teachMode",))
                return outer.ok

            def endTeachMode(self):
                outer.calls.append(("endTeachMode",))
                return True

            def setTcp(self, pose):
                outer.calls.append(("setTcp", list(pose)))
                outer.tcp = np.array(pose)
                return True

            def setPayload(self, mass, cog):
                outer.calls.append(("setPayload", mass, list(cog)))
                outer.payload = (mass, np.array(cog))
                return True

            def disconnect(self):
                outer.calls.append(("control.disconnect",))

        class Receive:
            def getActualTCPForce(self):
                R, _ = pose_to_rt(outer.poses[outer.k])
                t = outer.tcp[:3]
                return list(gravity_wrench(R, outer.mass, outer.cog, t) - gravity_wrench(R, *outer.payload, t))

            def disconnect(self):
                outer.calls.append(("receive.disconnect",))

        self.control, self.receive = Control(), Receive()

    def advance(self, _action=None):
        self.k = min(self.k + 1, len(self.poses) - 1)

    def names(self):
        return [c[0] for c in self.calls]


def _touch_poses(rng, n, point=(0.25, -0.1, 0.0)):
    """UR poses (base frame) whose TRUE_TCP tip sits on `point`, tilted toward n sides."""
    Rs = _tilted(rng, n)
    return [rt_to_pose(R, np.asarray(point) - R @ TRUE_TCP) for R in Rs]


class ScriptedGuide:
    """A user who does each step at once: `on_step(action)` plays what their hands do."""

    def __init__(self, on_step=None, abort_at: int | None = None):
        self.on_step, self.abort_at, self.texts, self.steps = on_step, abort_at, [], 0

    def step(self, text, action=None):
        self.texts.append(text)
        if self.abort_at is not None and self.steps == self.abort_at:
            raise Aborted()
        self.steps += 1
        if self.on_step is not None:
            self.on_step(action)

    def info(self, text):
        self.texts.append(text)

    result = info


@pytest.mark.hardware
def test_ur_rig_arm_tcp_calibration_sends_the_tcp(rng):
    poses = _touch_poses(rng, 4)
    fake = FakeUR([poses[0]] + poses)  # the first step moves it to touch 1
    arm = UrRigArm(fake.control, fake.receive, name="left", sleep=lambda _s: None)
    assert isinstance(arm, RigArm)
    r = calibrate_tcp(arm, ScriptedGuide(on_step=fake.advance), n=4)
    assert np.allclose(r.tcp, TRUE_TCP, atol=1e-9)
    names = fake.names()
    assert names[0] == "teachMode" and names.count("getActualToolFlangePose") == 4
    assert names.index("endTeachMode") > names.index("getActualToolFlangePose") and names[-1] == "setTcp"
    assert fake.calls[-1][1] == pytest.approx([*TRUE_TCP, 0.0, 0.0, 0.0], abs=1e-9) and len(fake.calls[-1][1]) == 6
    arm.close()
    assert names[-1] == "setTcp" and fake.names()[-2:] == ["control.disconnect", "receive.disconnect"]


@pytest.mark.hardware
def test_ur_rig_arm_abort_and_refusals(rng):
    fake = FakeUR(_touch_poses(rng, 4))
    arm = UrRigArm(fake.control, fake.receive, name="left", sleep=lambda _s: None)
    with pytest.raises(Aborted):
        calibrate_tcp(arm, ScriptedGuide(on_step=fake.advance, abort_at=2), n=4)
    assert fake.names()[-1] == "endTeachMode" and "setTcp" not in fake.names()
    # the controller says no (not in remote control, protective stop)
    fake = FakeUR(_touch_poses(rng, 4), ok=False)
    arm = UrRigArm(fake.control, fake.receive, name="right")
    with pytest.raises(RigArmError, match="the right arm refused teachMode"):
        calibrate_tcp(arm, ScriptedGuide(on_step=fake.advance), n=4)
    # close() leaves freedrive when it was left on
    fake = FakeUR(_touch_poses(rng, 1))
    arm = UrRigArm(fake.control, fake.receive)
    arm.freedrive(True)
    arm.close()
    assert fake.names() == ["teachMode", "endTeachMode", "control.disconnect", "receive.disconnect"]


@pytest.mark.hardware
def test_ur_rig_arm_payload_estimate_sends_mass_and_cog(rng):
    Rs = _tilted(rng, 6, tilt=(0.8, 1.5))
    poses = [rt_to_pose(R, [0.2, -0.1, 0.3]) for R in Rs]
    fake = FakeUR([poses[0]] + poses, mass=0.41, cog=(0.002, -0.001, 0.061))
    arm = UrRigArm(fake.control, fake.receive, name="left", samples=5, sleep=lambda _s: None)
    moves = lambda action: fake.advance() if action.kind == "orient" else None  # noqa: E731
    r = estimate_payload(arm, ScriptedGuide(on_step=moves), TRUE_TCP, n=6, restore=(0.348, [0, 0, 0.05]))
    assert r.mass == pytest.approx(0.41, abs=1e-9) and np.allclose(r.cog, [0.002, -0.001, 0.061], atol=1e-9)
    sent = [c for c in fake.calls if c[0] in ("setTcp", "setPayload")]
    assert sent[0] == ("setTcp", pytest.approx([*TRUE_TCP, 0, 0, 0]))
    assert sent[1] == ("setPayload", 0.0, [0.0, 0.0, 0.0])
    assert sent[-1] == ("setPayload", pytest.approx(0.41), pytest.approx([0.002, -0.001, 0.061], abs=1e-9))
    assert fake.names().count("teachMode") == 6 and fake.names()[-1] == "setPayload"
    assert fake.names().count("endTeachMode") == 6  # each orientation read out of freedrive


@pytest.mark.hardware
def test_ur_rig_arm_wrench_averages_and_checks(rng):
    fake = FakeUR(_touch_poses(rng, 1))
    readings = iter([[1.0, 0, 0, 0, 0, 0], [3.0, 0, 0, 0, 0, 0.2]])
    fake.receive.getActualTCPForce = lambda: next(readings)
    slept = []
    arm = UrRigArm(fake.control, fake.receive, samples=2, sample_dt=0.01, sleep=slept.append)
    assert np.allclose(arm.wrench(), [2.0, 0, 0, 0, 0, 0.1]) and slept == [0.01]
    fake.receive.getActualTCPForce = lambda: [1.0, 2.0]
    with pytest.raises(RigArmError, match="not 6 numbers"):
        arm.wrench()

    def boom():
        raise RuntimeError("RTDE connection lost")

    fake.control.getActualToolFlangePose = boom
    with pytest.raises(RigArmError, match="getActualToolFlangePose failed .RTDE connection lost"):
        arm.flange_pose()


def _modules(monkeypatch, control_factory, receive_factory=None):
    import types

    monkeypatch.setitem(__import__("sys").modules, "rtde_control",
                        types.SimpleNamespace(RTDEControlInterface=control_factory))
    monkeypatch.setitem(__import__("sys").modules, "rtde_receive",
                        types.SimpleNamespace(RTDEReceiveInterface=receive_factory or (lambda ip: object())))


@pytest.mark.hardware
def test_connect_arm(monkeypatch, tmp_path):
    from roboscope_gym.rig.file import load_rig, template

    path = tmp_path / "rig.toml"
    path.write_text(template())
    rig = load_rig(path)
    monkeypatch.setitem(__import__("sys").modules, "rtde_control", None)  # ur_rtde not installed
    with pytest.raises(RigArmError, match=r"pip install 'roboscope-gym\[ur\]'"):
        connect_arm(rig, "left")

    def refuse(ip):
        raise RuntimeError("Could not connect to robot")

    _modules(monkeypatch, refuse)
    with pytest.raises(RigArmError, match=r"could not connect to the right arm at 192\.168\.1\.102 \(Could not connect"):
        connect_arm(rig, "right")
    fake = FakeUR([[0.1, 0.2, 0.3, 0.0, 0.0, 0.0]])
    seen = []
    _modules(monkeypatch, lambda ip: seen.append(ip) or fake.control, lambda ip: seen.append(ip) or fake.receive)
    a = connect_arm(rig, "left")
    assert isinstance(a, UrRigArm) and a.name == "left" and seen == ["192.168.1.101"] * 2
    assert np.allclose(a.flange_pose()[1], [0.1, 0.2, 0.3])
    path.write_text(template("standin"))
    with pytest.raises(RigArmError, match="the stand-in arm"):
        connect_arm(load_rig(path), "left")


# ---------------------------------------------------------------------------------------------
# The commands
# ---------------------------------------------------------------------------------------------

import typer  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from roboscope_gym.cli.rig import app as rig_app  # noqa: E402
from roboscope_gym.rig.file import load_rig, template  # noqa: E402

app = typer.Typer()
app.add_typer(rig_app, name="rig")


def _run(*args, input=None):
    return CliRunner().invoke(app, ["rig", *map(str, args)], input=input)


@pytest.fixture
def rig_path(tmp_path):
    path = tmp_path / "rig.toml"
    assert _run("init", path).exit_code == 0
    return path


def test_cli_init_and_check(tmp_path, rig_path):
    assert rig_path.read_text() == template()
    r = _run("check", rig_path)
    assert r.exit_code == 0 and "valid" in r.output and "192.168.1.101" in r.output and "295.00" in r.output
    # init refuses to overwrite; --force keeps the old file as .bak
    rig_path.write_text(rig_path.read_text().replace("192.168.1.101", "10.0.0.5"))
    edited = rig_path.read_bytes()
    r = _run("init", rig_path)
    assert r.exit_code == 1 and "exists" in r.output and "--force" in r.output and rig_path.read_bytes() == edited
    r = _run("init", rig_path, "--force", "--standin")
    assert r.exit_code == 0 and load_rig(rig_path).robot.interface == "standin"
    assert rig_path.with_name("rig.toml.bak").read_bytes() == edited
    # a bad file: exit 1 and the RigError's message
    bad = tmp_path / "bad.toml"
    bad.write_text(template().replace('ip = "192.168.1.102"', 'ip = ""'))
    r = _run("check", bad)
    assert r.exit_code == 1 and "[arms.right] ip must be" in r.output
    r = _run("check", tmp_path / "missing.toml")
    assert r.exit_code == 1 and "not found" in r.output


def test_cli_tcp_on_the_sim_writes_and_keeps_the_rest(rig_path):
    original = rig_path.read_bytes()
    r = _run("tcp", rig_path, "--arm", "left", "--backend", "sim", "--sim-tcp", *TRUE_TCP, "--seed", "3")
    assert r.exit_code == 0, r.output
    assert "simulation" in r.output and "TCP = [" in r.output and "wrote arms.left.tcp" in r.output
    rig = load_rig(rig_path)
    assert np.linalg.norm(np.array(rig.arm("left").tcp) - TRUE_TCP) < 0.001
    assert rig.arm("right").tcp == (0.0, 0.0, round(DEFAULT.tool.tip_offset, 4))  # the other arm untouched
    text = rig_path.read_text()
    assert "# roboscope rig tcp" in text and "# The RoboScope trainer's rig file" in text  # comments kept
    assert rig_path.with_name("rig.toml.bak").read_bytes() == original
    # a dry run writes nothing
    before = rig_path.read_bytes()
    r = _run("tcp", rig_path, "--arm", "right", "--backend", "sim", "--dry-run")
    assert r.exit_code == 0 and "not written" in r.output and rig_path.read_bytes() == before


def test_cli_refusals_leave_the_file_byte_identical(rig_path):
    _run("tcp", rig_path, "--arm", "left", "--backend", "sim", "--seed", "1")  # a .bak to compare with
    before, bak = rig_path.read_bytes(), rig_path.with_name("rig.toml.bak").read_bytes()
    cases = [
        (("tcp", "--arm", "left", "--sim-noise-mm", "3"), "the touches disagree"),
        (("tcp", "--arm", "left", "--max-residual-mm", "0.05"), "the touches disagree"),
        (("tcp", "--arm", "left", "--min-condition-deg", "60"), "touch from more different angles"),
        (("port", "--arm", "right", "--sim-noise-mm", "3"), "spread"),
    ]
    for args, why in cases:
        r = _run(args[0], rig_path, *args[1:], "--backend", "sim")
        assert r.exit_code == 1 and why in r.output and "nothing was written" in r.output, (args, r.output)
        assert rig_path.read_bytes() == before and rig_path.with_name("rig.toml.bak").read_bytes() == bak
    for args in (("--mass", "4", "--cog", "0", "0", "0.05"), ("--mass", "0.3"), (), ("--estimate", "--mass", "0.3"),
                 ("--mass", "0.3", "--cog", "0", "0", "0.9")):
        r = _run("payload", rig_path, "--arm", "left", "--backend", "sim", *args)
        assert r.exit_code == 2 and rig_path.read_bytes() == before, (args, r.output)
    r = _run("tcp", rig_path, "--arm", "middle", "--backend", "sim")
    assert r.exit_code == 2 and "not an arm" in r.output and rig_path.read_bytes() == before


def test_cli_port_and_payload_on_the_sim(rig_path):
    r = _run("port", rig_path, "--arm", "right", "--backend", "sim", "--seed", "2")
    assert r.exit_code == 0 and "pivot = [" in r.output and "wrote arms.right.port" in r.output, r.output
    port = np.array(load_rig(rig_path).arm("right").port)
    assert np.linalg.norm(port - DEFAULT.box.port_position("right")) < 0.0005
    r = _run("payload", rig_path, "--arm", "left", "--backend", "sim", "--estimate", "--seed", "5")
    assert r.exit_code == 0 and "payload = " in r.output, r.output
    a = load_rig(rig_path).arm("left")
    m, cog = tool_payload(DEFAULT, "left")
    assert abs(a.payload_mass / m - 1) < 0.05 and np.linalg.norm(np.array(a.payload_cog) - cog) < 0.005
    r = _run("payload", rig_path, "--arm", "right", "--backend", "sim", "--mass", "0.41", "--cog", "0", "0.001", "0.06")
    assert r.exit_code == 0, r.output
    a = load_rig(rig_path).arm("right")
    assert a.payload_mass == 0.41 and a.payload_cog == (0.0, 0.001, 0.06)
    assert np.allclose(a.port, port)  # the port written before is still there


def test_cli_refuses_a_result_the_rig_file_cannot_take(rig_path):
    """A pivot that would leave the two ports more than 2 mm apart in height: Rig.update refuses,
    the file stays as it was."""
    text = rig_path.read_text().replace("0.1525]", "0.1550]")  # both ports 2.5 mm above the twin's
    rig_path.write_text(text)
    load_rig(rig_path)
    before = rig_path.read_bytes()
    r = _run("port", rig_path, "--arm", "left", "--backend", "sim", "--sim-noise-mm", "0")
    assert r.exit_code == 1 and "differ in height" in r.output and "not changed" in r.output, r.output
    assert rig_path.read_bytes() == before and not rig_path.with_name("rig.toml.bak").exists()


@pytest.mark.hardware
def test_cli_real_arm_through_ur_rtde(monkeypatch, rig_path, rng):
    """The default backend of an ur_rtde rig is the real arm: the terminal guide prompts, Enter per
    touch; q or the end of input aborts with nothing written; a failed connection names the arm and its IP."""
    poses = _touch_poses(rng, 4)
    fakes = []

    def control(ip):
        fakes.append(FakeUR(poses))
        fakes[-1].ip = ip
        return fakes[-1].control

    _modules(monkeypatch, control, lambda ip: fakes[-1].receive)
    original = rig_path.read_bytes()
    r = _run("tcp", rig_path, "--arm", "left", input="q\n")
    assert r.exit_code == 1 and "aborted" in r.output and "Press Enter when the tip touches the point" in r.output
    assert rig_path.read_bytes() == original
    f = fakes[-1]
    assert f.ip == "192.168.1.101" and f.names()[-3:] == ["endTeachMode", "control.disconnect", "receive.disconnect"]
    # the end of input (Ctrl-D, or no terminal) aborts the same way, the arm released
    r = _run("tcp", rig_path, "--arm", "left", input="\n")
    assert r.exit_code == 1 and "aborted: nothing was written" in r.output, r.output
    assert rig_path.read_bytes() == original and fakes[-1].names()[-2:] == ["control.disconnect", "receive.disconnect"]

    # each Enter: the user has moved to the next touch (the fake's pose advances on each read)
    class Advancing(FakeUR):
        def __init__(self, poses):
            super().__init__(poses)
            get = self.control.getActualToolFlangePose

            def read():
                pose = get()
                self.advance()
                return pose

            self.control.getActualToolFlangePose = read

    def control2(ip):
        fakes.append(Advancing(poses))
        return fakes[-1].control

    _modules(monkeypatch, control2, lambda ip: fakes[-1].receive)
    r = _run("tcp", rig_path, "--arm", "left", input="\n\n\n\n")
    assert r.exit_code == 0, r.output
    assert np.allclose(load_rig(rig_path).arm("left").tcp, TRUE_TCP, atol=1e-6)
    assert ("setTcp", pytest.approx([*TRUE_TCP, 0, 0, 0], abs=1e-6)) in fakes[-1].calls
    r = _run("payload", rig_path, "--arm", "right", "--backend", "ur", "--mass", "0.5", "--cog", "0", "0", "0.07")
    assert r.exit_code == 0 and ("setPayload", 0.5, [0.0, 0.0, 0.07]) in fakes[-1].calls

    def refuse(ip):
        raise RuntimeError("Could not connect to robot")

    _modules(monkeypatch, refuse)
    before = rig_path.read_bytes()
    r = _run("port", rig_path, "--arm", "right")
    assert r.exit_code == 1 and "could not connect to the right arm at 192.168.1.102" in r.output
    assert rig_path.read_bytes() == before


@pytest.mark.hardware
def test_cli_standin_rig_is_the_hook(tmp_path):
    path = tmp_path / "rig.toml"
    _run("init", path, "--standin")
    r = _run("tcp", path, "--arm", "left")
    assert r.exit_code == 1 and "the stand-in arm" in r.output
    assert _run("tcp", path, "--arm", "left", "--backend", "sim").exit_code == 0  # the sim needs no stand-in
