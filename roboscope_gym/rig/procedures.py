"""The three set-up procedures of the real trainer, on any arm that honours `RigArm`: the real UR3
(`UrRigArm`, over ur_rtde) or the twin (`SimRigArm`: MuJoCo and Pinocchio play the arm, and a
simulated operator, `SimOperator`, moves it "by hand").

- `calibrate_tcp`: the 4-point method (the RoboScope paper, docs/paper.md): in freedrive the user
  touches one fixed point with the tool tip from n >= 4 orientations; the TCP solves
  R_i t + p_i = c (`calibration.tcp_from_touches`); refused when the touches disagree (residual)
  or were made from too alike angles (conditioning).
- `register_port`: the calibrated tip at the port's pivot a few times; the mean, in the world frame.
- `set_payload` / `estimate_payload`: the end effector's mass and cog sent to the controller, given
  or estimated from the wrist's wrench held still in several orientations.

Each procedure talks to the user through a `Guide`: `step(text, action)` shows one instruction and
returns when the user has done it (raises `Aborted` if they give up), `info` and `result` only
show. A refused result raises `Refused` with a message that says why and what to do; nothing is
written by the procedures themselves (the CLI writes the rig file on success).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from roboscope_gym.config import ARM_NAMES, DEFAULT, RoboScopeConfig
from roboscope_gym.rig.calibration import (
    G,
    PayloadResult,
    PivotResult,
    TcpResult,
    gravity_wrench,
    payload_from_wrenches,
    pivot_from_touches,
    pose_to_rt,
    rt_to_pose,
    tcp_from_touches,
)
from roboscope_gym.rig.file import TCP_OFF_AXIS_TOL, UR3_PAYLOAD_MAX, Rig

#: refusal thresholds (the CLI's defaults)
TCP_MAX_RESIDUAL = 0.001  # m, the largest touch's distance from the fitted point
#: rad (see `TcpResult.condition`): the touches' orientations must differ by about this much in
#: every direction; at 0.2 mm touch error and 4 touches the TCP's error along the worst direction
#: is then at most about 0.2 mm / (0.15 * 2) = 0.7 mm
TCP_MIN_CONDITION = 0.15
PORT_MAX_SPREAD = 0.001  # m, the largest touch's distance from the touches' mean
PAYLOAD_MAX_FORCE_RMS = 1.0  # N (a CB3 estimates its wrench from joint currents: coarse)
PAYLOAD_MAX_TORQUE_RMS = 0.1  # N m
PAYLOAD_MIN_CONDITION = 0.2  # see `PayloadResult.condition`
PAYLOAD_MAX_COG = 0.5  # m from the flange
#: a pose read before and after the wrench must agree this well (the arm held still)
STILL_POS = 0.001  # m
STILL_ANGLE = math.radians(0.5)


class Aborted(Exception):
    """The user gave up a procedure (nothing was written)."""


class Refused(Exception):
    """A procedure's result is not good enough to use: the message says why and what to do."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class RigArmError(RuntimeError):
    """The arm could not be reached or refused a call: the message names the arm and what to do."""


class SimOperatorError(RuntimeError):
    """The simulated operator found no reachable pose for what it was asked."""


@dataclass(frozen=True)
class Action:
    """What a step asks the user to do, for a guide that acts instead of a user (`SimGuide`).

    kind: "touch" (the calibration point from a new orientation), "pivot" (the tip at the port's
    pivot), "orient" (the wrist in a new orientation, in the air), "let_go" (hands off the arm)."""

    kind: str
    index: int = 0


class Guide(Protocol):
    def step(self, text: str, action: Action | None = None) -> None:
        """Show one instruction; return when the user has done it; raise `Aborted` to give up."""

    def info(self, text: str) -> None: ...

    def result(self, text: str) -> None: ...


@runtime_checkable
class RigArm(Protocol):
    """One arm as the set-up procedures see it. Poses and wrenches in the arm's BASE frame (the
    UR controller's base: DH frame 0)."""

    name: str

    def flange_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(R 3 x 3, p (3,) m): the tool flange in the base frame."""

    def freedrive(self, on: bool) -> None:
        """Freedrive (teach mode) on or off: the user moves the arm by hand."""

    def set_tcp(self, pose6) -> None:
        """The controller's TCP, [x, y, z, rx, ry, rz] from the flange (m, rotation vector)."""

    def set_payload(self, mass: float, cog) -> None:
        """The controller's payload: kg, and its cog (m from the flange, flange frame)."""

    def wrench(self) -> np.ndarray:
        """(6,) the TCP's force (N) and torque about the TCP (N m), base axes."""

    def close(self) -> None: ...


# ---------------------------------------------------------------------------------------------
# The real arm: ur_rtde
# ---------------------------------------------------------------------------------------------


class UrRigArm:
    """A UR arm through already-connected ur_rtde interfaces (`rtde_control.RTDEControlInterface`,
    `rtde_receive.RTDEReceiveInterface`, or anything with their method names). `wrench` averages
    `samples` readings `sample_dt` s apart (the arm held still)."""

    def __init__(self, control, receive, name: str = "arm", samples: int = 25, sample_dt: float = 0.008,
                 sleep: Callable[[float], None] = time.sleep):
        self.control, self.receive, self.name = control, receive, name
        self.samples, self.sample_dt, self._sleep = max(1, int(samples)), sample_dt, sleep
        self._teach = False

    def _call(self, what: str, fn, *args):
        try:
            ok = fn(*args)
        except RuntimeError as e:
            raise RigArmError(f"the {self.name} arm: {what} failed ({e})") from None
        if ok is False:
            raise RigArmError(f"the {self.name} arm refused {what}: is it in remote control, powered on, "
                              "brakes released and not protective-stopped? (see the teach pendant)")
        return ok

    def flange_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pose = self._call("getActualToolFlangePose", self.control.getActualToolFlangePose)
        return pose_to_rt(pose)

    def freedrive(self, on: bool) -> None:
        if on:
            self._call("teachMode (freedrive)", self.control.teachMode)
        else:
            self._call("endTeachMode", self.control.endTeachMode)
        self._teach = bool(on)

    def set_tcp(self, pose6) -> None:
        pose = [float(x) for x in pose6]
        if len(pose) != 6:
            raise ValueError(f"a TCP is 6 numbers [x, y, z, rx, ry, rz], got {pose}")
        self._call("setTcp", self.control.setTcp, pose)

    def set_payload(self, mass: float, cog) -> None:
        self._call("setPayload", self.control.setPayload, float(mass), [float(x) for x in cog])

    def wrench(self) -> np.ndarray:
        out = np.zeros(6)
        for k in range(self.samples):
            if k:
                self._sleep(self.sample_dt)
            w = np.asarray(self._call("getActualTCPForce", self.receive.getActualTCPForce), dtype=float)
            if w.shape != (6,):
                raise RigArmError(f"the {self.name} arm: getActualTCPForce gave {w.tolist()}, not 6 numbers")
            out += w
        return out / self.samples

    def close(self) -> None:
        try:
            if self._teach:
                self.freedrive(False)
        finally:
            for iface in (self.control, self.receive):
                disconnect = getattr(iface, "disconnect", None)
                if disconnect is not None:
                    with contextlib.suppress(RuntimeError):
                        disconnect()


def connect_ur(ip: str, arm: str) -> UrRigArm:
    """The ur_rtde interfaces to the arm at `ip`, wrapped: a `RigArmError` that says what to do when
    ur_rtde is missing or the arm does not answer."""
    try:
        # deferred: ur_rtde is optional (the ur extra); only the real arms need it
        import rtde_control
        import rtde_receive
    except ImportError:
        raise RigArmError("the real arms need ur_rtde: pip install 'roboscope-gym[ur]' "
                          "(or practise with --backend sim)") from None
    try:
        control = rtde_control.RTDEControlInterface(ip)
    except RuntimeError as e:
        raise RigArmError(f"could not connect to the {arm} arm at {ip} ({e}): is it powered on, in remote control "
                          f"mode, and is {ip} the arm's address (arms.{arm}.ip in the rig file)?") from None
    try:
        receive = rtde_receive.RTDEReceiveInterface(ip)
    except RuntimeError as e:
        with contextlib.suppress(RuntimeError, AttributeError):
            control.disconnect()
        raise RigArmError(f"could not read the {arm} arm's state at {ip} ({e}): check the network and the "
                          "controller's RTDE settings") from None
    return UrRigArm(control, receive, name=arm)


def connect_arm(rig: Rig, arm: str) -> RigArm:
    """The rig's arm `arm` as a `RigArm`, by the rig's `robot.interface`: "ur_rtde" connects to
    the real arm (or URSim) at its `ip`; "standin" is the MuJoCo stand-in of ur_rtde."""
    a = rig.arm(arm)
    if rig.robot.interface == "standin":
        # the ur_rtde stand-in cannot be moved by hand (no freedrive) and its wrist force has no
        # gravity in it: the procedures' practice run is the twin's (--backend sim)
        raise RigArmError(
            "the stand-in arm (robot.interface = \"standin\") cannot be guided by hand: practise the procedure with "
            "--backend sim, or run it on the real arms (interface = \"ur_rtde\")")
    return connect_ur(a.ip, arm)


# ---------------------------------------------------------------------------------------------
# The twin: MuJoCo and Pinocchio play the arm, a simulated operator moves it by hand
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimNoise:
    """The simulated errors: each touch lands off its point by a Gaussian of `touch` m per axis
    (the user's hand); the wrench reads with Gaussian noise of `force` N and `torque` N m per axis."""

    touch: float = 0.0002
    force: float = 0.05
    torque: float = 0.005


def tool_payload(cfg: RoboScopeConfig = DEFAULT, arm: str = "left", model=None) -> tuple[float, np.ndarray]:
    """The twin's forceps as a payload: the mass of the tool's bodies (housing, shaft, jaws closed)
    and their centre of mass in the flange frame, from the MuJoCo model."""
    # deferred: MuJoCo (~0.2 s) that `roboscope --help`, which imports this module, does not need
    import mujoco

    from roboscope_gym.model.scene import build_model

    m = model if model is not None else build_model(cfg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    b = m.body(f"{arm}/forceps").id
    R = d.xmat[b].reshape(3, 3)
    return float(m.body_subtreemass[b]), R.T @ (d.subtree_com[b] - d.xpos[b])


class SimRigArm:
    """One arm of the twin behind the `RigArm` interface. The sim has its own tool, which may
    differ from the rig's nominal one: `true_tcp` (flange frame; default the twin's tip,
    (0, 0, tool.tip_offset)) and `true_payload` ((kg, cog); default the twin's forceps from its
    MuJoCo model). `operator` (a `SimOperator`) moves it in freedrive; `wrench` is the true
    payload's weight less the payload declared with `set_payload`, plus `noise` (at the wrist,
    as a wrist sensor's), shifted to the TCP declared with `set_tcp` (torque about it). `calls`
    records what the procedures sent."""

    def __init__(self, arm: str = "left", cfg: RoboScopeConfig = DEFAULT, true_tcp=None, true_payload=None,
                 noise: SimNoise | None = None, seed: int = 0, operator: dict | None = None):
        # deferred: the kinematics and the twin pull in Pinocchio, numba and MuJoCo (~2 s) that `roboscope --help`,
        # which imports this module, does not need
        from roboscope_gym.model.kinematics import ArmKinematics, solve_pose
        from roboscope_gym.model.placement import home_tip, tool_flange_pose
        from roboscope_gym.model.twin import Twin

        self.name, self.cfg = arm, cfg
        self.index = ARM_NAMES.index(arm)
        self.kin = ArmKinematics(arm, cfg)
        self.sim = Twin(cfg)
        self.true_tcp = np.array(true_tcp if true_tcp is not None else (0.0, 0.0, cfg.tool.tip_offset), dtype=float)
        if true_payload is None:
            true_payload = tool_payload(cfg, arm, self.sim.model)
        self.true_mass, self.true_cog = float(true_payload[0]), np.array(true_payload[1], dtype=float)
        self.noise = noise if noise is not None else SimNoise()
        self.rng = np.random.default_rng(seed)
        # both arms at home (the other one stays there)
        self._q = np.zeros((2, 6))
        for k, name in enumerate(ARM_NAMES):
            m = cfg.mount(name)
            kin = self.kin if name == arm else ArmKinematics(name, cfg)
            R, p = tool_flange_pose(cfg, cfg.box.port_position(m.port), home_tip(cfg, name))
            self._q[k], _ = solve_pose(kin, R, p, np.array(m.home))
        self.sim.reset(self._q)
        self.freedrive_on = False
        self.tcp: np.ndarray = np.zeros(6)  # the controller's TCP (a fresh UR: the flange)
        self.payload: tuple[float, np.ndarray] = (0.0, np.zeros(3))  # the declared payload
        self.calls: list[tuple] = []
        self.closed = False
        self.operator = SimOperator(self, **(operator or {}))

    # --- what the operator and the tests use -----------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self._q[self.index].copy()

    def move_to(self, q) -> None:
        """Put the arm at joints `q` (what the operator's hands do in freedrive)."""
        self._q[self.index] = q
        self.sim.reset(self._q)

    def world_flange(self) -> tuple[np.ndarray, np.ndarray]:
        """The flange (R, p) in the world frame, from MuJoCo."""
        return self.sim.site_pose(self.sim.index[self.index].flange_site)

    def true_tip(self) -> np.ndarray:
        """Where the sim's own tool tip is (world frame)."""
        R, p = self.world_flange()
        return R @ self.true_tcp + p

    def to_base(self, R, p) -> tuple[np.ndarray, np.ndarray]:
        b = self.kin.base
        return b.rotation.T @ R, b.rotation.T @ (p - b.translation)

    # --- RigArm ---------------------------------------------------------------------------------
    def flange_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.to_base(*self.world_flange())

    def freedrive(self, on: bool) -> None:
        self.freedrive_on = bool(on)
        self.calls.append(("freedrive", bool(on)))

    def set_tcp(self, pose6) -> None:
        pose = np.array([float(x) for x in pose6])
        if pose.shape != (6,):
            raise ValueError(f"a TCP is 6 numbers [x, y, z, rx, ry, rz], got {pose.tolist()}")
        self.tcp = pose
        self.calls.append(("set_tcp", pose.tolist()))

    def set_payload(self, mass: float, cog) -> None:
        self.payload = (float(mass), np.array([float(x) for x in cog]))
        self.calls.append(("set_payload", float(mass), self.payload[1].tolist()))

    def wrench(self) -> np.ndarray:
        """The wrench at the wrist (about the flange) with the sensor's noise, shifted to the TCP."""
        R, _ = self.flange_pose()
        w = gravity_wrench(R, self.true_mass, self.true_cog) - gravity_wrench(R, self.payload[0], self.payload[1])
        n = self.noise
        w = w + np.concatenate([self.rng.normal(0.0, n.force, 3), self.rng.normal(0.0, n.torque, 3)])
        return np.concatenate([w[:3], w[3:] - np.cross(R @ self.tcp[:3], w[:3])])

    def close(self) -> None:
        self.freedrive_on = False
        self.closed = True


def _roll(R: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class SimOperator:
    """The simulated user moving a `SimRigArm` by hand in freedrive (it refuses to move the arm
    otherwise). Asked to touch a world point from a new orientation it tilts the shaft by `tilt`
    (rad, a range) about the point toward the next side (front, right, back, left, then between
    them), rolls the wrist to alternate sides by `roll` (a range), solves the arm's IK
    (`solve_pose`) so that the sim's TRUE tip lands on the point plus touch noise, and leaves the
    arm there. Only reachable poses are used (IK converged within the joint limits); no collision
    is checked.

    point: the calibration point (world; default a mark on the table 4.5 cm in front of the box,
    midway between the arm's base and its port). misses: {touch index: (dx, dy, dz)} touches that
    land that far off the point (a touch of another point). Pivot touches: the tip at the port's
    pivot, tilted by `pivot_tilt`. Wrist orientations for the payload: the flange `height` m above
    the table, three quarters of the way from the arm's base to its port (where a UR3 turns its
    wrist every way), the tool hanging straight down first, then tilted by `orient_tilt` toward
    spread directions, the wrist rolled up to 90 degrees either way."""

    def __init__(self, arm: SimRigArm, point=None, tilt=(math.radians(15), math.radians(35)),
                 roll=(math.radians(20), math.radians(60)), pivot_tilt=(0.0, math.radians(15)),
                 orient_tilt=(math.radians(45), math.radians(90)), height: float = 0.40, misses: dict | None = None):
        self.arm = arm
        cfg = arm.cfg
        self.port = cfg.box.port_position(cfg.mount(arm.name).port)
        if point is None:  # on the table in front of the box, midway between the arm's base and its port
            base = cfg.mount(arm.name).base_pos
            point = ((base[0] + self.port[0]) / 2, -(cfg.box.interior[1] / 2 + cfg.box.wall) - 0.045, 0.0)
        self.point = np.array(point, dtype=float)
        self.tilt, self.roll, self.pivot_tilt, self.orient_tilt = tilt, roll, pivot_tilt, orient_tilt
        self.height = height
        self.misses = {int(k): np.asarray(v, dtype=float) for k, v in (misses or {}).items()}
        self.rng = arm.rng
        self._azimuth0 = float(self.rng.uniform(0.0, 2 * math.pi))
        self.log: list[tuple[str, int, np.ndarray]] = []  # (kind, index, where the true tip went)

    def act(self, action: Action) -> None:
        if action.kind == "let_go":
            if self.arm.freedrive_on:
                raise RuntimeError("the operator was told to let go while the arm is in freedrive (it would sag)")
            return
        if not self.arm.freedrive_on:
            raise RuntimeError(f"the operator cannot move the {self.arm.name} arm by hand: freedrive is off")
        if action.kind == "touch":
            target = self.point + self.misses.get(action.index, 0.0)
            self._tip_at(target, action.index, self.tilt, self.roll)
        elif action.kind == "pivot":
            self._tip_at(self.port, action.index, self.pivot_tilt, self.roll)
        elif action.kind == "orient":
            self._orient(action.index)
        else:
            raise ValueError(f"unknown action {action.kind!r}")

    def _azimuth(self, index: int, attempt: int) -> float:
        """Toward the four sides in turn (as a user does: front, right, back, left), the next four
        between them, and so on; an unreachable pose is tried again with another tilt and roll,
        then a little further round each way."""
        ring, k = divmod(index, 4)
        shift = 0.25 * ((attempt // 4 + 1) // 2) * (1 if (attempt // 4) % 2 else -1)
        return self._azimuth0 + k * math.pi / 2 + ring * math.pi / 4 / (1 + ring // 2) + shift

    def _solve(self, R: np.ndarray, p: np.ndarray) -> bool:
        from roboscope_gym.model.kinematics import solve_pose  # deferred: Pinocchio and numba, as in SimRigArm

        home = np.array(self.arm.cfg.mount(self.arm.name).home)
        seeds = [self.arm.q, home] + [home + self.rng.normal(0.0, 0.5, 6) for _ in range(3)]
        for q0 in seeds:
            q, err = solve_pose(self.arm.kin, R, p, q0, iters=300)
            if err < 1e-9 and np.all(q > self.arm.kin.lower) and np.all(q < self.arm.kin.upper):
                self.arm.move_to(q)
                return True
        return False

    def _tip_at(self, target: np.ndarray, index: int, tilt, roll) -> None:
        from roboscope_gym.model.kinematics import tool_axis_rotation  # deferred: Pinocchio and numba, as in SimRigArm

        noisy = target + self.rng.normal(0.0, self.arm.noise.touch, 3)
        for attempt in range(40):
            th = self.rng.uniform(*tilt)
            az = self._azimuth(index, attempt)
            d = np.array([math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), -math.cos(th)])
            # the wrist rolled to alternate sides of its start, by an amount within `roll`
            psi = (1.0 if index % 2 else -1.0) * abs(self.rng.uniform(*roll))
            R = _roll(tool_axis_rotation(d), psi)
            if self._solve(R, noisy - R @ self.arm.true_tcp):
                self.log.append(("tip", index, self.arm.true_tip()))
                return
        raise SimOperatorError("the simulated operator found no reachable pose touching "
                               f"{np.round(target, 4).tolist()} m: "
                               "the point or the rig's arm base is out of the arm's reach")

    def _orient(self, index: int) -> None:
        from roboscope_gym.model.kinematics import tool_axis_rotation  # deferred: Pinocchio and numba, as in SimRigArm

        base = np.asarray(self.arm.cfg.mount(self.arm.name).base_pos, dtype=float)
        p = base + 0.75 * (self.port - base)
        p[2] = self.height
        for attempt in range(24):
            th = 0.0 if index == 0 and attempt == 0 else self.rng.uniform(*self.orient_tilt)
            az = self._azimuth(index, attempt)
            d = np.array([math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), -math.cos(th)])
            R = _roll(tool_axis_rotation(d), self.rng.uniform(-math.pi / 2, math.pi / 2))
            if self._solve(R, p):
                self.log.append(("orient", index, self.arm.world_flange()[0]))
                return
        raise SimOperatorError("the simulated operator found no reachable wrist orientation: is the rig's arm base "
                               "where the twin's arm can turn its wrist above its port?")


class SimGuide:
    """The guide of a simulated run: shows each step (through `echo`) and has the operator do it."""

    def __init__(self, operator: SimOperator, echo: Callable[[str], None] = print):
        self.operator, self.echo = operator, echo

    def step(self, text: str, action: Action | None = None) -> None:
        self.echo(text)
        if action is not None:
            self.operator.act(action)
            self.echo(f"  (sim: the operator did it: {action.kind} {action.index + 1})")

    def info(self, text: str) -> None:
        self.echo(text)

    def result(self, text: str) -> None:
        self.echo(text)


# ---------------------------------------------------------------------------------------------
# The procedures
# ---------------------------------------------------------------------------------------------


def check_tcp(res: TcpResult, max_residual: float = TCP_MAX_RESIDUAL, min_condition: float = TCP_MIN_CONDITION) -> None:
    """Refuse a TCP (`Refused`) that is undetermined, inconsistent or not one the twin can take."""
    if not res.condition >= min_condition:
        raise Refused(
            f"the touches were made from too alike orientations (conditioning {math.degrees(res.condition):.1f} deg, "
            f"at least {math.degrees(min_condition):.1f} deg needed): touch from more different angles: tilt the "
            "shaft 15-35 degrees toward a different side each time and roll the wrist between touches", res)
    if not res.max <= max_residual:
        worst = int(np.argmax(res.residuals)) + 1
        raise Refused(
            f"the touches disagree: residual RMS {1e3 * res.rms:.2f} mm, max {1e3 * res.max:.2f} mm (touch {worst}) "
            f"> {1e3 * max_residual:.2f} mm: keep the tip exactly on the point (a sharp point in a dimple helps), "
            "check that the tool does not bend or slip in its mount, and run it again", res)
    off = math.hypot(res.tcp[0], res.tcp[1])
    if off > TCP_OFF_AXIS_TOL:
        raise Refused(
            f"the tip lies {1e3 * off:.1f} mm off the flange axis (tcp {np.round(1e3 * res.tcp, 2).tolist()} mm; the "
            "twin's "
            f"forceps lie on it, at most {1e3 * TCP_OFF_AXIS_TOL:.0f} mm): check the shaft's mount and run it again",
            res)
    if not 0.1 <= res.tcp[2] <= 0.5:
        raise Refused(f"the tip lies {1e3 * res.tcp[2]:.1f} mm along the flange axis: a forceps' tip lies 100 to 500 "
                      "mm from the flange; check the touches and run it again", res)


def calibrate_tcp(arm: RigArm, guide: Guide, n: int = 4, max_residual: float = TCP_MAX_RESIDUAL,
                  min_condition: float = TCP_MIN_CONDITION, apply: bool = True) -> TcpResult:
    """The 4-point TCP calibration: freedrive, n >= 4 touches of one fixed point from different
    orientations, the least-squares TCP, checked (`check_tcp`, raises `Refused`) and, with `apply`,
    sent to the controller (`set_tcp`)."""
    if n < 4:
        raise ValueError(f"the 4-point method needs at least 4 touches, got {n}")
    guide.info(f"TCP calibration of the {arm.name} arm: {n} touches of one fixed point (a sharp point or a dimple "
               "fixed to the table or the box) with the forceps' tip, each from a different orientation.")
    Rs, ps = [], []
    arm.freedrive(True)
    try:
        for i in range(n):
            guide.step(f"Touch {i + 1}/{n}: in freedrive, put the tip on the point with the shaft tilted 15-35 degrees "
                       f"toward a new side{' and the wrist rolled differently' if i else ''}; hold it still there.",
                       Action("touch", i))
            R, p = arm.flange_pose()
            Rs.append(R)
            ps.append(p)
    finally:
        arm.freedrive(False)
    res = tcp_from_touches(Rs, ps)
    check_tcp(res, max_residual, min_condition)
    if apply:
        arm.set_tcp([*res.tcp.tolist(), 0.0, 0.0, 0.0])
    return res


def _base_to_world(base_pos, base_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(base_pos, dtype=float)


def register_port(arm: RigArm, guide: Guide, tcp, base_pos, base_yaw: float, n: int = 3,
                  max_spread: float = PORT_MAX_SPREAD) -> PivotResult:
    """The port's pivot: freedrive, the tip (the calibrated `tcp`, flange frame) at the centre of
    the port's ring n times; the mean, in the WORLD frame (the arm's base at `base_pos`, turned
    `base_yaw` about z, as the rig file says). Refused (`Refused`) when the touches spread more
    than `max_spread`."""
    if n < 1:
        raise ValueError(f"the port needs at least one touch, got {n}")
    guide.info(f"Port registration of the {arm.name} arm: the tip at the port's pivot (the centre of the port's "
               f"ring, half way through its thickness) {n} times.")
    Rb, pb = _base_to_world(base_pos, base_yaw)
    Rs, ps = [], []
    arm.freedrive(True)
    try:
        for i in range(n):
            how = "the shaft upright or tilted a little" if i == 0 else "the shaft tilted a little differently"
            guide.step(f"Touch {i + 1}/{n}: in freedrive, put the tip in the centre of the port's ring, {how}; "
                       "hold it still.", Action("pivot", i))
            R, p = arm.flange_pose()
            Rs.append(Rb @ R)
            ps.append(Rb @ p + pb)
    finally:
        arm.freedrive(False)
    res = pivot_from_touches(Rs, ps, tcp)
    if not res.max <= max_spread:
        raise Refused(f"the touches spread {1e3 * res.max:.2f} mm from their mean (RMS {1e3 * res.rms:.2f} mm; at most "
                      f"{1e3 * max_spread:.2f} mm): centre the tip in the ring each time and run it again; if it keeps "
                      "spreading, recalibrate the TCP (`roboscope rig tcp`)", res)
    return res


def validate_payload(mass: float, cog) -> tuple[float, np.ndarray]:
    """(mass, cog) if a UR3 can carry it: 0 < mass <= 3 kg (its rated payload), |cog| <= 0.5 m;
    a ValueError that says what is wrong otherwise."""
    cog = np.asarray(cog, dtype=float)
    if cog.shape != (3,) or not np.all(np.isfinite(cog)):
        raise ValueError(f"the cog is 3 numbers (m from the flange, flange frame), got {cog.tolist()}")
    if not (math.isfinite(mass) and 0.0 < mass <= UR3_PAYLOAD_MAX):
        raise ValueError(f"the payload's mass must be more than 0 and at most {UR3_PAYLOAD_MAX:g} kg "
                         f"(a UR3's rated payload), got {mass:g} kg")
    if np.linalg.norm(cog) > PAYLOAD_MAX_COG:
        raise ValueError(f"the cog {cog.tolist()} m is {np.linalg.norm(cog):.3f} m from the flange "
                         f"(at most {PAYLOAD_MAX_COG} m): give it in metres, flange frame")
    return float(mass), cog


def set_payload(arm: RigArm, mass: float, cog) -> tuple[float, np.ndarray]:
    """Send a given payload (validated, `validate_payload`) to the controller."""
    mass, cog = validate_payload(mass, cog)
    arm.set_payload(mass, cog.tolist())
    return mass, cog


def _rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return math.acos(float(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


#: the guide's words for every payload orientation after the first
ANOTHER_ORIENTATION = "another way (tilt it 45-90 degrees toward a new side, roll the wrist)"


def estimate_payload(arm: RigArm, guide: Guide, tcp, n: int = 6, restore: tuple[float, Any] | None = None,
                     max_force_rms: float = PAYLOAD_MAX_FORCE_RMS, max_torque_rms: float = PAYLOAD_MAX_TORQUE_RMS,
                     min_condition: float = PAYLOAD_MIN_CONDITION, g: float = G, apply: bool = True,
                     retries: int = 3) -> PayloadResult:
    """The payload from the wrist's wrench: the controller's TCP set to `tcp` (flange frame) and its
    payload to zero, the arm held still (freedrive off, hands off) in n >= 3 wrist orientations,
    the wrench read in each; mass and cog by least squares (`payload_from_wrenches`, sensor offsets
    fitted), checked (raises `Refused`), and with `apply` sent to the controller. On any failure,
    and at the end without `apply`, the controller's payload goes back to `restore` (the rig's
    (mass, cog)) when given."""
    if n < 3:
        raise ValueError(f"the payload estimate needs at least 3 orientations, got {n}")
    tcp = np.asarray(tcp, dtype=float)
    guide.info(f"Payload estimate of the {arm.name} arm: the payload set to zero, the arm held still in {n} wrist "
               "orientations, the tool in the air touching nothing. While in freedrive with no payload set the arm "
               "sags: keep a hand on it.")
    arm.set_tcp([*tcp.tolist(), 0.0, 0.0, 0.0])
    arm.set_payload(0.0, [0.0, 0.0, 0.0])
    done = freedrive = False
    try:
        Rs, W = [], []
        i = tries = 0
        while i < n:
            arm.freedrive(True)
            freedrive = True
            guide.step(f"Orientation {i + 1}/{n}: in freedrive, turn the wrist so the tool points "
                       f"{'straight down' if i == 0 else ANOTHER_ORIENTATION}, "
                       "in the air, touching nothing; hold it there.", Action("orient", i))
            arm.freedrive(False)
            freedrive = False
            guide.step("Let go: hands off the arm and the tool, nothing touching them.", Action("let_go", i))
            R0, p0 = arm.flange_pose()
            w = arm.wrench()
            R1, p1 = arm.flange_pose()
            if np.linalg.norm(p1 - p0) > STILL_POS or _rotation_angle(R0, R1) > STILL_ANGLE:
                tries += 1
                if tries >= retries:
                    raise Refused(f"the arm kept moving while its wrench was read ({tries} times): make sure it is out "
                                  "of freedrive and nothing touches it, and run it again")
                guide.info("the arm moved while its wrench was read: hold that orientation again")
                continue
            Rs.append(R1)
            W.append(w)
            i += 1
        res = payload_from_wrenches(Rs, W, g=g, tcp=tcp)
        if not res.condition >= min_condition:
            raise Refused(f"the orientations were too alike (conditioning {res.condition:.2f}, at least "
                          f"{min_condition:.2f}): "
                          "tilt the tool 45-90 degrees toward different sides (turning wrist 3 alone with the tool "
                          "hanging down tells nothing), and run it again", res)
        if not (res.force_rms <= max_force_rms and res.torque_rms <= max_torque_rms):
            raise Refused(f"the wrenches do not fit one payload: residual RMS {res.force_rms:.3f} N (at most "
                          f"{max_force_rms:g}), "
                          f"{res.torque_rms:.4f} N m (at most {max_torque_rms:g}): was the arm still and nothing "
                          "touching the tool or its cable? Run it again", res)
        if not res.mass > 0:
            raise Refused(f"the fitted mass is {res.mass:.3f} kg: the wrench reads the weight pointing up: was a "
                          "payload still set on the controller? (the estimate sets it to zero first)", res)
        try:
            validate_payload(res.mass, res.cog)
        except ValueError as e:
            raise Refused(f"the estimate is not a payload a UR3 takes: {e}", res) from None
        if apply:
            arm.set_payload(res.mass, res.cog.tolist())
        done = True
        return res
    finally:
        if freedrive:
            arm.freedrive(False)
        if (not done or not apply) and restore is not None:
            arm.set_payload(float(restore[0]), [float(x) for x in restore[1]])


def format_tcp(res: TcpResult) -> str:
    t = 1e3 * res.tcp
    return (f"TCP = [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm (+- {np.round(1e3 * res.tcp_std, 2).tolist()} mm), "
            f"{res.n} touches: residual RMS {1e3 * res.rms:.3f} mm, max {1e3 * res.max:.3f} mm, "
            f"conditioning {math.degrees(res.condition):.1f} deg")


def format_pivot(res: PivotResult) -> str:
    p = 1e3 * res.point
    return (f"pivot = [{p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}] mm (world), {res.n} touches: spread RMS "
            f"{1e3 * res.rms:.3f} mm, max {1e3 * res.max:.3f} mm")


def format_payload(res: PayloadResult) -> str:
    c = 1e3 * res.cog
    return (f"payload = {1e3 * res.mass:.1f} g (+- {1e3 * res.mass_std:.1f} g), cog = [{c[0]:.1f}, {c[1]:.1f}, "
            f"{c[2]:.1f}] mm "
            f"(+- {np.round(1e3 * res.cog_std, 1).tolist()} mm), {res.n} orientations: residual RMS "
            f"{res.force_rms:.3f} N, "
            f"{res.torque_rms:.4f} N m, conditioning {res.condition:.2f}")


__all__ = [
    "Aborted",
    "Action",
    "Guide",
    "Refused",
    "RigArm",
    "RigArmError",
    "SimGuide",
    "SimNoise",
    "SimOperator",
    "SimOperatorError",
    "SimRigArm",
    "UrRigArm",
    "calibrate_tcp",
    "check_tcp",
    "connect_arm",
    "connect_ur",
    "estimate_payload",
    "format_payload",
    "format_pivot",
    "format_tcp",
    "register_port",
    "rt_to_pose",
    "set_payload",
    "tool_payload",
    "validate_payload",
]
