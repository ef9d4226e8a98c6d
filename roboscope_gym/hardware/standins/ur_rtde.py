"""A stand-in for ur_rtde: MuJoCo plays both UR3s behind `RTDEControlInterface` and `RTDEReceiveInterface`.

Used where there is no robot (the tests, CI, a dry run of the whole `ur` path): the classes carry
ur_rtde 1.6's method names, signatures and return conventions for every method the `ur` backend
and the set-up procedures call (`tests/backends/test_ur_backend.py` checks them against the real library
when it is installed): getters return lists of floats, commands return a bool (False when the
control script is not running, as after a protective stop), `initPeriod` returns a
`datetime.timedelta` and `waitPeriod` takes it, a bad IP raises the real library's RuntimeError
("Could not connect to: <ip> at 30004"), servoJ's lookahead and gain are range-checked.

Behind them a `StandInWorld`: one simulation of the trainer (the same MuJoCo model as the twin,
`model.twin.Twin`) plays the controllers. It runs in whole controller periods on its own clock: "real"
(wall time: the simulation catches up with the clock at every call, so a silent host finds the
robot moved on, and the watchdog fires) or "virtual" (`waitPeriod` advances the clock: fast and
deterministic). The link can delay every packet (`latency_s`, plus up to `jitter_s`), and the
faults of `rig.StandInSettings.faults` (or `inject`) happen at their controller time: a protective
stop, an emergency stop, a dropped connection, dropped state packets, a stalled link, a joint
blocked by something the twin does not know of, a jaw servo that stops answering.

Simplifications (named): servoJ's lookahead and gain are checked but not modelled (the arm follows
each target with the twin's own servo: `model.twin`); a stop holds the arm with that servo
(a UR's category 1/2 stop decelerates along its path); the TCP force is the simulated contact
force on the tool (no estimate noise, no torque); moveJ follows a minimum-jerk joint path.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import timedelta
from types import SimpleNamespace

import mujoco
import numpy as np
import pinocchio as pin

from roboscope_gym.config import ARM_NAMES, RoboScopeConfig
from roboscope_gym.model.mjcf import rot_z
from roboscope_gym.model.placement import home_configuration
from roboscope_gym.model.scene import build_model
from roboscope_gym.model.twin import Twin

#: ur_rtde's servoJ ranges (its header's checks)
_LOOKAHEAD = (0.03, 0.2)
_GAIN = (100.0, 2000.0)
#: RTDE robot modes (ur_rtde's getRobotMode) and safety modes / status bits (getSafetyMode, getSafetyStatusBits)
ROBOT_MODE_POWER_OFF, ROBOT_MODE_RUNNING = 3, 7
SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP, SAFETY_ROBOT_EMERGENCY_STOP = 1, 3, 7
BIT_NORMAL, BIT_PROTECTIVE, BIT_ROBOT_ESTOP, BIT_ESTOP = 1 << 0, 1 << 2, 1 << 6, 1 << 7
#: MuJoCo joint type -> (qpos, qvel) sizes: free, ball, slide, hinge
_JOINT_SIZE = {0: (7, 6), 1: (4, 3), 2: (1, 1), 3: (1, 1)}


def _refused(hostname: str) -> RuntimeError:
    # the real library's message for a host that refuses (seen with ur_rtde 1.6.5)
    return RuntimeError(f"Error: Could not connect to: {hostname} at 30004, verify the IPconnect: Connection refused")


@dataclass
class _Arm:
    """One controller's state as the world keeps it."""

    connected: bool = False  # a control interface is connected
    link_up: bool = True  # the network (a dropped connection takes it down)
    link_back_at: float = math.inf  # when a dropped connection can be re-established
    program: bool = False  # the control script runs (servoJ and moves are obeyed)
    protective: bool = False
    estop: bool = False
    watchdog_hz: float | None = None
    last_input: float = 0.0
    servo_target: np.ndarray | None = None  # the latest delivered servoJ target
    servo_velocity: np.ndarray | None = None  # its rate from the one before (rad/s)
    servo_at: float = 0.0  # when it arrived (controller time)
    fresh: bool = False  # a target arrived in this period
    hold: np.ndarray | None = None  # where a stop holds the arm
    move: tuple | None = None  # moveJ: (t0, T, q0, q1)
    blocked: int | None = None  # a joint blocked by an obstacle the twin does not know of
    blocked_at: float = 0.0
    drop_state: int = 0  # state packets still to lose
    stall_until: float = -math.inf
    teach: bool = False
    tcp: list = field(default_factory=lambda: [0.0] * 6)
    payload: tuple = (0.0, (0.0, 0.0, 0.0))
    log: list = field(default_factory=list)  # (controller time, what arrived): the tests read it


class StandInWorld:
    """The two stand-in controllers: one MuJoCo simulation of the trainer (see the module docstring).

    `ips` are the arms' addresses in `ARM_NAMES` order; `settings` a `rig.StandInSettings`."""

    def __init__(self, cfg: RoboScopeConfig, settings, ips: tuple[str, str], objects_xml: str = ""):
        self.cfg = cfg
        #: the simulation that plays the real arms (the twin's model: the same scene)
        self.sim = Twin(cfg, build_model(cfg, objects=objects_xml))
        self.period = cfg.control.dt
        self.virtual = settings.clock == "virtual"
        self.latency, self.jitter = float(settings.latency_s), float(settings.jitter_s)
        self.rng = np.random.default_rng(settings.seed)
        self.ips = tuple(ips)
        self.answering = tuple(settings.robots) if settings.robots is not None else self.ips
        self.arms = [_Arm(), _Arm()]
        q0 = np.array([home_configuration(a, cfg) for a in ARM_NAMES])
        self.sim.reset(q0)
        self._q_cmd = q0.copy()
        #: the jaw servos' targets (rad per jaw): the world's forceps follow what the jaws are sent
        self.jaw_target: np.ndarray = np.zeros(2)
        self.t = 0.0  # controller time (s), in whole periods
        self._vt = 0.0
        self._wall0 = time.monotonic()
        self._faults = sorted(settings.faults, key=lambda f: f.at_s)
        #: (controller time, arm, what): the operator's actions at the pendant, scheduled by a fault's duration_s
        self._clear: list[tuple[float, int, str]] = []
        #: called with the arm's index when a `jaw_no_answer` fault fires (the backend silences that
        #: arm's stand-in jaw servo: the jaw servos are not the robot's)
        self.on_jaw_fault: Callable[[int], object] | None = None
        #: controller time of the first servoJ: scheduled faults count their `at_s` from it
        self.t_origin: float | None = None
        self._inbox: list[tuple[float, int, str, object]] = []  # (deliver at, arm, kind, payload)
        #: published state packets per arm: (visible at, packet); the newest visible is what reads see
        self._packets: list[deque[tuple[float, dict]]] = [deque(maxlen=256), deque(maxlen=256)]

        self._base_R = [rot_z(m.base_yaw) for m in cfg.mounts]
        self._base_p = [np.asarray(m.base_pos, float) for m in cfg.mounts]
        self._publish()

    # --- the clock ----------------------------------------------------------------------------

    def now(self) -> float:
        return self._vt if self.virtual else time.monotonic() - self._wall0

    def sleep_until(self, t: float) -> None:
        if self.virtual:
            self._vt = max(self._vt, t)
        else:
            while (left := t - self.now()) > 0:
                if left > 0.002:
                    time.sleep(left - 0.001)  # sleep, then spin the last millisecond (as waitPeriod does)
        self.advance()

    def _delay(self) -> float:
        return self.latency + (self.jitter * float(self.rng.random()) if self.jitter else 0.0)

    def set_up_like(self, twin) -> None:
        """The person at the trainer sets the box up for an episode as the twin's task placed it:
        every object's pose copied from `twin` (a `Twin` of the same scene), at rest; the arms
        and jaws are left where they are. The real box does not reset itself: without this the
        stand-in's objects stay where the last episode left them."""
        self.advance()
        m, d, td = self.sim.model, self.sim.data, twin.data
        tool = {int(a) for j in self.sim.index for a in (*j.qpos, *j.jaw_qpos)}
        for jid in range(m.njnt):
            qa, va = m.jnt_qposadr[jid], m.jnt_dofadr[jid]
            if qa in tool:
                continue
            nq, nv = _JOINT_SIZE[int(m.jnt_type[jid])]
            d.qpos[qa:qa + nq] = td.qpos[qa:qa + nq]
            d.qvel[va:va + nv] = 0.0
        d.mocap_pos[:], d.mocap_quat[:] = td.mocap_pos, td.mocap_quat
        mujoco.mj_forward(m, d)

    # --- faults ---------------------------------------------------------------------------------

    def inject(self, kind: str, arm: str = "left", duration_s: float = 0.0, count: int = 1, joint: int = 1) -> None:
        """A fault now (what `StandInSettings.faults` schedule): see `rig.FAULT_KINDS`."""
        self.advance()
        self._fire(kind, ARM_NAMES.index(arm), duration_s, count, joint)

    def _fire(self, kind: str, k: int, duration_s: float, count: int, joint: int) -> None:
        a = self.arms[k]
        a.log.append((self.t, f"fault:{kind}"))
        if kind == "protective_stop":
            a.protective, a.program = True, False
            self._stop_arm(k)
            if duration_s > 0:  # the operator at the pendant clears it after duration_s
                self._clear.append((self.t + duration_s, k, "operator:unlock"))
        elif kind == "emergency_stop":
            a.estop, a.program = True, False
            self._stop_arm(k)
            if duration_s > 0:
                self._clear.append((self.t + duration_s, k, "operator:estop_released"))
        elif kind == "drop_connection":
            a.link_up, a.link_back_at = False, self.t + duration_s
        elif kind == "drop_packets":
            a.drop_state += count
        elif kind == "stall":
            a.stall_until = self.t + duration_s
        elif kind == "push_joint":  # something the twin does not know of knocks the joint by 0.03 rad
            j = self.sim.index[k]
            self.sim.data.qpos[j.qpos[joint]] += 0.03
        elif kind == "block_joint":
            a.blocked, a.blocked_at = joint, float(self.sim.read().q[k, joint])
        elif kind == "jaw_no_answer":
            if self.on_jaw_fault is not None:
                self.on_jaw_fault(k)
        else:
            raise ValueError(f"unknown stand-in fault {kind!r}")

    # --- the operator at the teach pendant (recovery) -------------------------------------------

    def operator_unlock(self, arm: str) -> None:
        """The operator clears a protective stop on the teach pendant (after checking why)."""
        self.advance()
        a = self.arms[ARM_NAMES.index(arm)]
        a.protective = False
        a.log.append((self.t, "operator:unlock"))

    def operator_release_estop(self, arm: str) -> None:
        """The operator releases the emergency stop, powers the arm on and releases its brakes."""
        self.advance()
        a = self.arms[ARM_NAMES.index(arm)]
        a.estop = False
        a.log.append((self.t, "operator:estop_released"))

    # --- the controllers' cycle -------------------------------------------------------------------

    def advance(self) -> None:
        """Run every controller period that has passed on the clock, including those that pass
        while catching up (a real controller keeps publishing: the newest state is never older than
        a period when the call returns)."""
        while self.t + self.period <= self.now() + 1e-9:
            self._cycle()

    def _stop_arm(self, k: int) -> None:
        a = self.arms[k]
        a.hold = self.sim.read().q[k].copy()
        a.servo_target, a.servo_velocity, a.move = None, None, None

    def _cycle(self) -> None:
        t1 = self.t + self.period
        while self._faults and self.t_origin is not None and self.t_origin + self._faults[0].at_s <= t1 + 1e-12:
            f = self._faults.pop(0)
            self._fire(f.kind, ARM_NAMES.index(f.arm), f.duration_s, f.count, f.joint)
        for a in self.arms:
            if not a.link_up and t1 >= a.link_back_at:
                a.link_up = True
        for item in [c for c in self._clear if c[0] <= t1 + 1e-12]:
            self._clear.remove(item)
            _, k, what = item
            self.arms[k].protective = self.arms[k].protective and what != "operator:unlock"
            self.arms[k].estop = self.arms[k].estop and what != "operator:estop_released"
            self.arms[k].log.append((t1, what))
        keep: list[tuple[float, int, str, object]] = []
        for msg in self._inbox:
            deliver, k, kind, payload = msg
            if deliver > t1 + 1e-12 or self.arms[k].stall_until > t1 or not self.arms[k].link_up:
                if self.arms[k].link_up or deliver > t1:
                    keep.append(msg)  # in flight (a dropped link loses what was in flight)
                continue
            self._apply(k, kind, payload, t1)
        self._inbox = keep
        q_now = self.sim.read().q
        q = self._q_cmd.copy()
        for k, a in enumerate(self.arms):
            if a.program and a.watchdog_hz and t1 - a.last_input > 1.0 / a.watchdog_hz and a.servo_target is not None:
                a.program = False  # the watchdog: no input in time, the control script shuts down
                a.log.append((t1, "watchdog_stop"))
                self._stop_arm(k)
            if a.move is not None:
                t0, T, q0, qg = a.move
                s = min(1.0, (t1 - t0) / T)
                q[k] = q0 + (qg - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
                if s >= 1.0:
                    a.move, a.hold = None, qg.copy()
            elif a.servo_target is not None and a.program:
                q[k] = a.servo_target
                if not a.fresh and a.servo_velocity is not None:
                    # no command this period (the host was late): the target goes on at its last rate,
                    # for at most one period (what servoJ's lookahead smooths; a named simplification)
                    q[k] = a.servo_target + a.servo_velocity * min(t1 - a.servo_at, self.period)
            elif a.hold is not None:
                q[k] = a.hold
            else:
                q[k] = q_now[k]
            a.fresh = False
            if a.blocked is not None:
                q[k, a.blocked] = a.blocked_at
        qd = (q - self._q_cmd) / self.period
        self.sim.send(q, qd, self.jaw_target)
        if any(a.blocked is not None for a in self.arms):  # the obstacle holds the joint where it is
            d = self.sim.data
            for k, a in enumerate(self.arms):
                if a.blocked is not None:
                    j = self.sim.index[k]
                    d.qpos[j.qpos[a.blocked]] = a.blocked_at
                    d.qvel[j.dof[a.blocked]] = 0.0
        self._q_cmd = q
        self.t = t1
        self._publish()

    def _apply(self, k: int, kind: str, payload, t: float) -> None:
        a = self.arms[k]
        a.log.append((t, kind))
        if kind == "servoJ":
            if self.t_origin is None:
                self.t_origin = t
            if a.program and not (a.protective or a.estop or a.teach):
                new = np.asarray(payload, float)
                if a.servo_target is not None and t > a.servo_at:
                    a.servo_velocity = (new - a.servo_target) / max(t - a.servo_at, self.period)
                a.servo_target, a.servo_at, a.fresh, a.move = new, t, True, None
            a.last_input = t
        elif kind == "kick":
            a.last_input = t
        elif kind == "servoStop":
            if a.servo_target is not None:
                self._stop_arm(k)
        elif kind == "moveJ":
            q1, speed = payload
            q0 = self.sim.read().q[k].copy()
            T = max(self.period, 1.875 * float(np.max(np.abs(q1 - q0))) / speed)  # min-jerk peak speed = 1.875 d / T
            a.move, a.servo_target = (t, T, q0, np.asarray(q1, float)), None
        elif kind == "watchdog":
            a.watchdog_hz, a.last_input = payload, t
        elif kind == "stopScript":
            a.program = False
            self._stop_arm(k)

    def _publish(self) -> None:
        s = self.sim.read()
        for k, a in enumerate(self.arms):
            if a.drop_state > 0:
                a.drop_state -= 1
                continue
            if a.stall_until > self.t or not a.link_up:
                continue
            R, p = self.sim.site_pose(self.sim.index[k].flange_site)
            Rb = self._base_R[k].T @ R
            pb = self._base_R[k].T @ (p - self._base_p[k])
            packet = {
                "timestamp": self.t, "q": s.q[k].tolist(), "qd": s.qd[k].tolist(),
                "flange": (Rb, pb), "force": [*(self._base_R[k].T @ s.force[k]).tolist(), 0.0, 0.0, 0.0],
                "target_q": self._q_cmd[k].tolist(),
            }
            self._packets[k].append((self.t + self._delay(), packet))

    def packet(self, k: int) -> dict:
        """The newest state packet that has reached the host by now."""
        now = self.now()
        best = None
        for visible, p in self._packets[k]:
            if visible <= now + 1e-12:
                best = p
        return best if best is not None else self._packets[k][0][1]

    def send(self, k: int, kind: str, payload=None) -> None:
        """A command from the host to arm `k`'s controller: it arrives after the link's delay and
        takes effect at the first controller period after that."""
        self._inbox.append((self.now() + self._delay(), k, kind, payload))

    def modules(self) -> tuple[SimpleNamespace, SimpleNamespace]:
        """Module-like objects to use in place of `rtde_control` and `rtde_receive`."""
        world = self

        class _Control(RTDEControlInterface):
            def __init__(self, hostname: str, frequency: float = -1.0, flags: int = 1, ur_cap_port: int = 50002,
                         rt_priority: int = 0):
                super().__init__(world, hostname, frequency, flags, ur_cap_port, rt_priority)

        class _Receive(RTDEReceiveInterface):
            def __init__(self, hostname: str, frequency: float = -1.0, variables: list = [],  # noqa: B006 (ur_rtde's signature; never mutated)
                         verbose: bool = False, use_upper_range_registers: bool = False, rt_priority: int = 0):
                super().__init__(world, hostname, frequency, variables, verbose, use_upper_range_registers, rt_priority)

        _Control.__name__, _Receive.__name__ = "RTDEControlInterface", "RTDEReceiveInterface"
        return (SimpleNamespace(RTDEControlInterface=_Control, __name__="rtde_control (stand-in)"),
                SimpleNamespace(RTDEReceiveInterface=_Receive, __name__="rtde_receive (stand-in)"))


def _rotvec(R: np.ndarray) -> list[float]:
    return pin.log3(R).tolist()


def _rotmat(v) -> np.ndarray:
    return pin.exp3(np.asarray(v, float))


class RTDEControlInterface:
    """ur_rtde's `rtde_control.RTDEControlInterface`, played by a `StandInWorld` (get one from
    `StandInWorld.modules`, which binds the world: then the constructor is the real one's)."""

    def __init__(self, world: StandInWorld, hostname: str, frequency: float = -1.0, flags: int = 1,
                 ur_cap_port: int = 50002, rt_priority: int = 0):
        world.advance()
        if hostname not in world.answering or hostname not in world.ips:
            raise _refused(hostname)
        self._w, self._host = world, hostname
        self._k = world.ips.index(hostname)
        a = world.arms[self._k]
        if not a.link_up:
            raise _refused(hostname)
        self._dt = 1.0 / frequency if frequency > 0 else world.period
        a.connected = True
        a.program = not (a.protective or a.estop)
        a.log.append((world.t, "connect"))

    @property
    def _arm(self) -> _Arm:
        return self._w.arms[self._k]

    def _live(self) -> bool:
        self._w.advance()
        a = self._arm
        return a.connected and a.link_up and a.program and not (a.protective or a.estop)

    # --- the servo loop ----------------------------------------------------------------------------
    def initPeriod(self) -> timedelta:
        self._w.advance()
        return timedelta(seconds=self._w.now())

    def waitPeriod(self, t_cycle_start: timedelta) -> None:
        self._w.sleep_until(t_cycle_start.total_seconds() + self._dt)

    def servoJ(self, q: list, speed: float, acceleration: float, time: float, lookahead_time: float,
               gain: float) -> bool:
        if not _LOOKAHEAD[0] <= lookahead_time <= _LOOKAHEAD[1]:
            raise ValueError(f"lookahead_time {lookahead_time} is outside the range [0.03, 0.2]")
        if not _GAIN[0] <= gain <= _GAIN[1]:
            raise ValueError(f"gain {gain} is outside the range [100, 2000]")
        if len(q) != 6:
            raise TypeError("servoJ(): q must be a list of 6 joint positions")
        if not self._live():
            return False
        self._w.send(self._k, "servoJ", np.asarray(q, float))
        return True

    def servoStop(self, a: float = 10.0) -> bool:
        self._w.advance()
        if not (self._arm.connected and self._arm.link_up):
            return False
        self._w.send(self._k, "servoStop")
        return True

    def stopJ(self, a: float = 2.0, asynchronous: bool = False) -> None:
        self.servoStop()

    def moveJ(self, q: list, speed: float = 1.05, acceleration: float = 1.4, asynchronous: bool = False) -> bool:
        if not self._live():
            return False
        self._w.send(self._k, "moveJ", (np.asarray(q, float), float(speed)))
        if not asynchronous:  # blocks until the move is done (or stopped)
            w, a = self._w, self._arm
            deadline = w.now() + 60.0
            w.sleep_until(w.now() + w.period)
            while (a.move is not None
                   or any(i[1] == self._k and i[2] == "moveJ" for i in w._inbox)) and w.now() < deadline:
                if not self._live():
                    return False
                w.sleep_until(w.now() + w.period)
        return self._live()

    # --- the watchdog -------------------------------------------------------------------------------
    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        if not self._live():
            return False
        self._w.send(self._k, "watchdog", float(min_frequency))
        return True

    def kickWatchdog(self) -> bool:
        if not self._live():
            return False
        self._w.send(self._k, "kick")
        return True

    # --- set-up ---------------------------------------------------------------------------------------
    def setTcp(self, tcp_offset: list) -> bool:
        if not self._live():
            return False
        self._arm.tcp = [float(x) for x in tcp_offset]
        return True

    def getTCPOffset(self) -> list:
        return list(self._arm.tcp)

    def setPayload(self, mass: float, cog: list = []) -> bool:  # noqa: B006 (ur_rtde's signature; never mutated)
        if not self._live():
            return False
        if not 0.0 <= mass <= 3.0:
            return False
        self._arm.payload = (float(mass), tuple(float(c) for c in cog) if cog else self._arm.payload[1])
        return True

    def teachMode(self) -> bool:
        if not self._live():
            return False
        self._arm.teach = True
        return True

    def endTeachMode(self) -> bool:
        self._arm.teach = False
        return True

    def getActualToolFlangePose(self) -> list:
        self._w.advance()
        R, p = self._w.packet(self._k)["flange"]
        return [*p.tolist(), *_rotvec(R)]

    # --- the connection and the script -------------------------------------------------------------
    def isConnected(self) -> bool:
        self._w.advance()
        return self._arm.connected and self._arm.link_up

    def reconnect(self) -> bool:
        self._w.advance()
        a = self._arm
        if not a.link_up:
            return False
        a.connected = True
        a.program = not (a.protective or a.estop)  # reconnecting uploads the control script again
        a.log.append((self._w.t, "reconnect"))
        return True

    def reuploadScript(self) -> bool:
        self._w.advance()
        a = self._arm
        if not (a.connected and a.link_up) or a.protective or a.estop:
            return False
        a.program, a.hold = True, self._w.sim.read().q[self._k].copy()
        a.log.append((self._w.t, "reupload"))
        return True

    def isProgramRunning(self) -> bool:
        self._w.advance()
        return self._arm.program and self._arm.link_up

    def stopScript(self) -> None:
        self._w.send(self._k, "stopScript")

    def disconnect(self) -> None:
        self._w.advance()
        self._arm.connected = False
        self._arm.log.append((self._w.t, "disconnect"))

    def triggerProtectiveStop(self) -> bool:
        self._w.inject("protective_stop", ARM_NAMES[self._k])
        return True


class RTDEReceiveInterface:
    """ur_rtde's `rtde_receive.RTDEReceiveInterface`, played by a `StandInWorld` (see
    `RTDEControlInterface`)."""

    def __init__(self, world: StandInWorld, hostname: str, frequency: float = -1.0, variables: list = [],  # noqa: B006 (ur_rtde's signature; never mutated)
                 verbose: bool = False, use_upper_range_registers: bool = False, rt_priority: int = 0):
        world.advance()
        if (hostname not in world.answering or hostname not in world.ips
                or not world.arms[world.ips.index(hostname)].link_up):
            raise _refused(hostname)
        self._w, self._k = world, world.ips.index(hostname)
        self._connected = True

    def _p(self) -> dict:
        self._w.advance()
        return self._w.packet(self._k)

    def getActualQ(self) -> list:
        return list(self._p()["q"])

    def getActualQd(self) -> list:
        return list(self._p()["qd"])

    def getTargetQ(self) -> list:
        return list(self._p()["target_q"])

    def getActualTCPPose(self) -> list:
        R, p = self._p()["flange"]
        tcp = self._w.arms[self._k].tcp
        R_tcp = R @ _rotmat(tcp[3:])
        return [*(p + R @ np.asarray(tcp[:3])).tolist(), *_rotvec(R_tcp)]

    def getActualTCPForce(self) -> list:
        return list(self._p()["force"])

    def getTimestamp(self) -> float:
        return float(self._p()["timestamp"])

    def getRobotMode(self) -> int:
        self._w.advance()
        return ROBOT_MODE_POWER_OFF if self._w.arms[self._k].estop else ROBOT_MODE_RUNNING

    def getSafetyMode(self) -> int:
        self._w.advance()
        a = self._w.arms[self._k]
        return SAFETY_ROBOT_EMERGENCY_STOP if a.estop else SAFETY_PROTECTIVE_STOP if a.protective else SAFETY_NORMAL

    def getSafetyStatusBits(self) -> int:
        self._w.advance()
        a = self._w.arms[self._k]
        if a.estop:
            return BIT_ROBOT_ESTOP | BIT_ESTOP
        if a.protective:
            return BIT_PROTECTIVE
        return BIT_NORMAL

    def isProtectiveStopped(self) -> bool:
        self._w.advance()
        return self._w.arms[self._k].protective

    def isEmergencyStopped(self) -> bool:
        self._w.advance()
        return self._w.arms[self._k].estop

    def getSpeedScaling(self) -> float:
        return 1.0

    def isConnected(self) -> bool:
        self._w.advance()
        return self._connected and self._w.arms[self._k].link_up

    def reconnect(self) -> bool:
        self._w.advance()
        self._connected = self._w.arms[self._k].link_up
        return self._connected

    def disconnect(self) -> None:
        self._connected = False
