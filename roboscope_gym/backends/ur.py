"""The `ur` backend: both UR3s through ur_rtde (the real arms, URSim, or the stand-in).

Per arm an `RTDEControlInterface` and an `RTDEReceiveInterface` by the rig file's IP. The servo loop
is ur_rtde's: `initPeriod` at the start of each control tick (`begin_period`, which first waits out
the previous period with `waitPeriod`), `servoJ(q, 0, 0, period, lookahead_time, gain)` and
`kickWatchdog` in `send`, the state read back in `read` (actual joints and velocities, the TCP
force less its value at the episode's start, low-passed, in the world frame). The controller-side
watchdog (`setWatchdog`) stops an arm whose host goes silent.

Every tick `read` also checks each arm's connection, safety status bits (protective stop,
emergency stops, violation, fault), robot mode (running) and the age of its state (the controller
timestamp must advance within `stale_s`): anything wrong raises `HardwareError` with the reason and
what to do; the period (`tick`) then stops both tools (`halt`: servoStop on both arms, the jaws
held) and returns the fault in its outcome (the environment ends the episode as truncated with
``info["hardware_stop"]``), and the next episode is refused until `recover` (a guided recovery:
reconnect, the operator's steps at the teach pendant, the control script uploaded again, the
watchdog, TCP and payload set again).

The twin (`model.twin.Twin`) mirrors the arms' measured joints every period and predicts each
command before it is sent: a command it predicts too forceful is held back, and an arm that
leaves the twin's prediction (something the twin does not know of) is a divergence stop.

An episode starts where the tools are (`home`): the arms never make a joint-space move (moveJ)
with the tools through the ports, which would drag each shaft across its port; the return to the
start pose streams servoJ through the RCM controller and the guard (`home`: the tip first retracts
along its shaft to the start's depth, then goes in a straight line to the start tip, the roll
turning meanwhile, at `home_speed`), with every check of a period on.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from datetime import timedelta
from typing import ClassVar

import numpy as np

from roboscope_gym.backends.base import TickOutcome, judge
from roboscope_gym.config import ARM_NAMES, JOINT_NAMES, RoboScopeConfig
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.hardware.jaw import make_jaw
from roboscope_gym.hardware.recovery import TerminalGuide
from roboscope_gym.hardware.standins.jaw import StandinDynamixelSDK, StandinSerialModule
from roboscope_gym.hardware.standins.ur_rtde import StandInWorld
from roboscope_gym.model.mjcf import rot_z
from roboscope_gym.model.scene import build_model
from roboscope_gym.model.twin import MeasuredState, Twin
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rig import Rig, load_rig
from roboscope_gym.safety import SafetyEvent

# ur_rtde (the ur extra, the real arms' library) is imported by `import_ur_rtde`, where the arms are
# connected: the stand-in needs none, and without it a real connection is a clear error

#: RTDE safety status bits (getSafetyStatusBits): bit -> what it means
SAFETY_BITS = {0: "normal", 1: "reduced", 2: "protective stop", 3: "recovery", 4: "safeguard stop",
               5: "system emergency stop", 6: "robot emergency stop", 7: "emergency stop", 8: "violation",
               9: "fault", 10: "stopped due to safety"}
_OK_BITS = (1 << 0) | (1 << 1)  # normal or reduced mode
_ESTOP_BITS = (1 << 5) | (1 << 6) | (1 << 7)
#: RTDE robot modes (getRobotMode)
ROBOT_MODES = {-1: "no controller", 0: "disconnected", 1: "confirm safety", 2: "booting", 3: "power off",
               4: "power on", 5: "idle", 6: "backdrive", 7: "running", 8: "updating firmware"}
ROBOT_MODE_RUNNING = 7
#: how close (m) both tips must come to the start tips before an episode starts
HOME_TOL = 5e-4
#: N a tool's measured force may rise over its value at the start of the return to the start pose
#: (a tool withdrawn from what it pressed: the filtered force falls; more is a new contact)
HOME_FORCE_SLACK = 1.0
#: how long the recovery waits for a cleared stop to show in the arm's state after the user confirms (s)
RECOVER_WAIT_S = 3.0
#: rule names of the ur backend's own events: the twin's check of a command before it is sent, and
#: a hardware stop (fault, stale link, divergence)
TWIN_RULE, HARDWARE_RULE = "twin", "hardware"


def import_ur_rtde():
    """The real `rtde_control` and `rtde_receive` modules, or a clear error."""
    try:
        # deferred: ur_rtde is optional (the ur extra); the simulation never needs it
        import rtde_control
        import rtde_receive
    except ImportError as e:
        raise HardwareError("import", f"the ur backend needs ur_rtde ({e}): pip install 'roboscope-gym[ur]' "
                            "(or set interface = \"standin\" in the rig file to run without a robot)") from None
    return rtde_control, rtde_receive


def make_jaws(rig) -> list:
    """The rig's jaw drivers (`hardware.jaw.make_jaw`: a Dynamixel, the Arduino, their stand-ins, or
    none), one per arm, not yet connected."""
    return [make_jaw(rig.jaws.get(a, {"driver": "none"}), a) for a in ARM_NAMES]


def silence_standin_jaw(jaw) -> bool:
    """Make a stand-in jaw servo stop answering (the stand-in's `jaw_no_answer` fault); False
    where the driver is not on a stand-in."""
    if isinstance(getattr(jaw, "sdk", None), StandinDynamixelSDK):
        jaw.sdk.servo(jaw.device, jaw.servo_id).not_answering = True
        return True
    if isinstance(getattr(jaw, "serial", None), StandinSerialModule):
        jaw.serial.board(jaw.device).not_answering = True
        return True
    return False


class UrBackend:
    """Both UR3s of `rig` (a `roboscope_gym.rig.Rig`) at `cfg`'s control rate (`rig.config()`),
    mirrored into `twin` (the task's twin; None: the bare scene of `cfg`). `objects_xml`: the task's
    objects, for the stand-in's simulated world. `modules`: a (rtde_control, rtde_receive) pair to
    use instead of the rig's interface (tests)."""

    name: ClassVar[str] = "ur"
    rule_names: ClassVar[tuple[str, ...]] = (TWIN_RULE, HARDWARE_RULE)

    def __init__(self, twin: Twin | None, cfg: RoboScopeConfig, rig, objects_xml: str = "", modules=None, jaws=None):
        self.rig, self.cfg = rig, cfg
        #: the MuJoCo twin that mirrors the real arms' actual joints and predicts each command
        #: before it is sent
        self.twin = twin if twin is not None else Twin(cfg, build_model(cfg, objects=objects_xml))
        #: per tick: the largest joint difference between the twin's prediction and the actual
        #: state beyond the last two periods' commanded motion (rad; `tick`)
        self.divergence = 0.0
        self._cmd_step = np.zeros((2, 6))  # |this period's command - the last|, per joint (rad)
        self._cmd_step_before = np.zeros((2, 6))  # the period before's
        self._wrist_force = np.zeros((2, 3))
        self.settings = rig.robot
        self.control_dt = cfg.control.dt
        #: the stand-in's simulated controllers (interface = "standin"), else None
        self.world = None
        if modules is None:
            if self.settings.interface == "standin":
                self.world = StandInWorld(cfg, rig.standin, tuple(a.ip for a in rig.arms), objects_xml)
                modules = self.world.modules()
            else:
                modules = import_ur_rtde()
        self._control_mod, self._receive_mod = modules
        #: the host's clock (s): the stand-in's own where it plays the robots
        self.clock: Callable[[], float] = self.world.now if self.world is not None else time.monotonic
        self._R_base = [rot_z(a.base_yaw) for a in rig.arms]
        self.ctrl: list = [None, None]
        self.recv: list = [None, None]
        self.jaws = jaws if jaws is not None else make_jaws(rig)
        if self.world is not None:  # the stand-in's jaw fault silences the arm's stand-in jaw servo
            self.world.on_jaw_fault = lambda k: silence_standin_jaw(self.jaws[k])
        self._t_start = None
        self._period = timedelta(seconds=self.control_dt)
        self._force0 = np.zeros((2, 3))
        self._zeroed = False  # the TCP force zeroed once (`reset`), then at each start pose (`home`)
        self._force = np.zeros((2, 3))
        fc = self.settings.force_cutoff_hz
        self._alpha = 1.0 - math.exp(-2 * math.pi * fc * self.control_dt)  # one-pole low-pass per tick
        #: per arm: the smallest host-minus-controller clock offset seen (s): the link's best
        #: latency; a state older than that by more than `stale_s` is stale
        self._offset = [math.inf, math.inf]
        self._t0 = 0.0
        self._q_sent: np.ndarray | None = None
        #: the fault that stopped the tools, until `recover`
        self.fault: HardwareError | None = None
        #: host times of the last `halt` (the tests check the tools stop within one period)
        self.halted_at: float | None = None
        self.connect()

    # --- connection and set-up -------------------------------------------------------------------

    def connect(self) -> None:
        """Connect both arms and set them up (watchdog, TCP, payload) and the jaw servos; a refused
        connection is a `HardwareError` ("connect") that names the arm and its IP."""
        rate = self.settings.rate_hz
        for k, arm in enumerate(self.rig.arms):
            try:
                self.ctrl[k] = self._control_mod.RTDEControlInterface(arm.ip, rate)
                self.recv[k] = self._receive_mod.RTDEReceiveInterface(arm.ip, rate)
            except RuntimeError as e:
                self._disconnect_all()
                raise HardwareError("connect", f"could not connect to the {arm.name} UR3 at {arm.ip} ({e}). Check that "
                                    "the arm is powered on, its brakes released and in remote control; that "
                                    f"[arms.{arm.name}] ip in {self.rig.path or 'the rig file'} is its address; the "
                                    "network cable; and that no other program holds its RTDE connection.",
                                    arm.name) from None
            self._setup(k)
        for jaw in self.jaws:
            jaw.connect()

    def _setup(self, k: int) -> None:
        arm, c = self.rig.arms[k], self.ctrl[k]
        steps = (("setWatchdog", lambda: c.setWatchdog(self.settings.watchdog_hz)),
                 ("setTcp", lambda: c.setTcp([*arm.tcp, 0.0, 0.0, 0.0])),
                 ("setPayload", lambda: c.setPayload(arm.payload_mass, list(arm.payload_cog))))
        for name, call in steps:
            if not call():
                raise self._diagnose(k, f"{name} was refused")

    def _disconnect_all(self) -> None:
        for objs in (self.ctrl, self.recv):
            for o in objs:
                if o is not None:
                    with contextlib.suppress(Exception):  # closing what may already be gone
                        o.disconnect()

    # --- the Backend protocol ---------------------------------------------------------------------

    @classmethod
    def configure(cls, cfg: RoboScopeConfig, rig, control_rate_hz: float | None):
        """The rig (loaded from a path) and the configuration it implies: the twin is built where
        the rig says things are, and the rig sets the servo rate."""
        if rig is None:
            raise ValueError("backend='ur' needs rig=: the trainer's rig file (a template: `roboscope rig init "
                             "rig.toml`)")
        rig = rig if isinstance(rig, Rig) else load_rig(rig)
        if control_rate_hz is not None and control_rate_hz != rig.robot.rate_hz:
            raise ValueError(f"control_rate_hz={control_rate_hz} but the rig's controllers servo at "
                             f"{rig.robot.rate_hz:g} Hz ([robot] rate_hz): leave control_rate_hz out on the ur backend")
        return rig.config(cfg), rig

    def start(self, system, q0: np.ndarray) -> np.ndarray:
        """The tools return to the start through their ports (`home`: servoJ through the RCM
        controller); control starts from where they are."""
        q = system.reset(self.home(system, q0).q)
        self._cmd_step[:] = 0.0
        self._cmd_step_before[:] = 0.0
        self._wrist_force[:] = 0.0
        return q

    def placed(self) -> None:
        if self.world is not None:
            self.world.set_up_like(self.twin)  # the stand-in's box set up as the task's layout

    def tick(self, system, action: np.ndarray, speed=None, stop: bool = False) -> TickOutcome:
        """One control period in the order of a real-time loop: the period starts
        (`begin_period`: ur_rtde's waitPeriod / initPeriod); the arms' actual state is read (it
        reflects the commands up to the last period's: a state packet is one controller period
        old) and compared with what the twin predicted for it (the divergence); the twin is set to
        it (it mirrors the real arms) and the measured rules judge it; then the command path runs
        as on the sim (its guard checks the command on the twin's geometry: collisions, limits,
        RCM, reach, tilt), the twin predicts the period and its predicted tool forces are judged
        before anything is sent, and the command goes to both arms. A hardware fault or a
        divergence stops both tools (the outcome's `fault`; the episode ends: truncated,
        ``info["hardware_stop"]``)."""
        out = TickOutcome()
        if self.fault is not None:
            self.begin_period()  # stopped: the rest of the step's periods pass with the tools held
            return out
        try:
            self.begin_period()
            state = self.read()
        except HardwareError as e:
            return self._stopped(system, e, out)
        # the twin's prediction of this state, less twice the commanded motion of the last two
        # periods: the state packet may reflect anything from before the last command to a period
        # past it (the controller's cycle and the host's are not in phase, and a controller that
        # gets no new target in a period goes on at the last rate, as servoJ's lookahead does; an
        # arm told to hold is still slowing from the period before): no divergence
        twin = self.twin
        gap = np.abs(twin.arm_q() - state.q) - 2.0 * np.maximum(self._cmd_step, self._cmd_step_before)
        self.divergence = float(max(gap.max(), 0.0))
        if self.divergence > self.settings.divergence_rad:
            k, j = (int(i) for i in np.unravel_index(int(np.argmax(gap)), gap.shape))
            return self._stopped(system, HardwareError(
                "divergence", f"the {ARM_NAMES[k]} arm's joint {JOINT_NAMES[j]} is {gap[k, j]:.4f} rad from where the "
                f"twin predicted (at most {self.settings.divergence_rad:g} rad: divergence_rad in the rig file); both "
                "tools stopped. Something the twin does not know of may block the arm, or the rig file's base or TCP "
                "is off.", ARM_NAMES[k]), out)
        twin.set_arms(state.q, state.qd)  # the twin mirrors the real arms
        self._wrist_force = state.force
        # the wrist force cannot tell the port's part from the rest: the port's part is unknown (NaN)
        out.other_sq = np.einsum("ij,ij->i", state.force, state.force)
        out.port_sq = np.full(2, np.nan)
        judge(system, state, out)
        if stop:
            system.stop()
        res = system.tick(action, speed)
        out.events.extend(res.events)
        twin.keep()
        twin.send(res.q, res.qd, res.jaw)  # the twin's prediction of this period
        q_cmd, qd_cmd = res.q, res.qd
        pred = twin.read()
        worst = np.einsum("ij,ij->i", pred.force, pred.force)
        limit = self.cfg.safety.force_stop
        if (worst > limit * limit).any():
            k = int(np.argmax(worst))
            q_cmd, qd_cmd = self.last_sent, np.zeros_like(res.qd)
            system.hold_at(q_cmd)  # the command is not sent: both tools hold their last sent command
            # the twin predicts what the arms will do instead (the next period's divergence is
            # measured against it: the prediction of the command not sent would read as one)
            twin.take_back()
            twin.send(q_cmd, qd_cmd, res.jaw)
            out.events.append(SafetyEvent(TWIN_RULE, ARM_NAMES[k], "stop", float(np.sqrt(worst[k])), limit,
                                          f"the twin predicts {np.sqrt(worst[k]):.1f} N on the {ARM_NAMES[k]} tool (> "
                                          f"{limit:g} N): the command was not sent; both tools held", system.ticks))
        self._cmd_step_before = self._cmd_step
        self._cmd_step = np.abs(q_cmd - self.last_sent)
        try:
            self.send(q_cmd, qd_cmd, res.jaw)
        except HardwareError as e:
            self._stopped(system, e, out)
        return out

    def _stopped(self, system, e: HardwareError, out: TickOutcome) -> TickOutcome:
        """Stop both tools now (`halt`, which keeps the fault until the recovery) and report it in
        `out`: the fault, and an event with a short message (the window's line; the whole message
        is in ``info['hardware_stop']``)."""
        first = self.fault is None
        self.halt(e)
        system.stop()
        if first:
            out.fault = e
            where = f"the {e.arm} arm" if e.arm else "the arms"
            out.events.append(SafetyEvent(HARDWARE_RULE, e.arm or "both", "stop", float("nan"), float("nan"),
                                          f"{e.reason.replace('_', ' ')} on {where}: both tools stopped "
                                          "(what to do: the recorder's prompt, or info['hardware_stop'])",
                                          system.ticks))
        return out

    def twin_unstable(self, system, reason: str) -> TickOutcome:
        """The twin can check no command: both tools stop (a `twin_unstable` fault)."""
        return self._stopped(system, HardwareError("twin_unstable", f"the twin became unstable ({reason}): it can "
                                                   "check no command; both tools stopped"), TickOutcome())

    def tool_forces(self) -> np.ndarray:
        """The wrist's force reading (the TCP force, less its value at the episode's start,
        low-passed; world frame), which the Touch device scales and clamps as in the sim."""
        return self._wrist_force.copy()

    def prepare(self) -> None:
        """Before an episode: refused while a fault is not recovered; each arm's status checked,
        servoStop, and the control script started again where the controller's watchdog stopped it
        (the host pauses between episodes while the arms are still servoing)."""
        if self.fault is not None:
            raise HardwareError(self.fault.reason, f"{self.fault.message} — the tools are stopped until the fault is "
                                "cleared: run the guided recovery (env.unwrapped.runtime.recover(), or answer the "
                                "recorder's "
                                "prompt)", self.fault.arm)
        for k in range(2):
            self._check(k)
            self.ctrl[k].servoStop()
            if not self.ctrl[k].isProgramRunning():
                self.ctrl[k].reuploadScript()
                self._setup(k)
        self._t_start = None
        self._offset = [math.inf, math.inf]
        self._t0 = self.clock()

    def reset(self, q: np.ndarray) -> MeasuredState:
        """The Backend protocol's reset: `prepare`, then the state where the arms are (the ur
        backend does not move them: `home` brings the tools to a start pose through their ports).
        The TCP force is zeroed here the first time only; after that `home` zeroes it at the start
        pose, where the tools touch nothing: zeroed here, a tool still pressed into something after
        a force stop (22 N in the stand-in's bench) read as a growing force as it was withdrawn, and
        every return to the start was refused. The force's filter starts at the reading."""
        self.prepare()
        if not self._zeroed:
            self._force0 = self._raw_force()
            self._zeroed = True
        self._force[:] = self._raw_force() - self._force0
        state = self.read()
        self._q_sent = state.q.copy()
        return state

    def home(self, system, q_home: np.ndarray) -> MeasuredState:
        """Bring both tools to the start pose `q_home` (2 x 6) through their ports and return the
        state there. `system` (an `RCMSystem` on this rig's configuration) is reset to the actual
        joints and streams servoJ each period toward the start tips and rolls: each tip first
        retracts along its shaft to the start's insertion depth (if deeper), then moves in a
        straight line to the start tip (inside the box, a convex space), at `home_speed`, the roll
        turning at `home_roll_rate`. The measured rules and every period's checks run; a tool not
        through its port (its shaft more than 2 mm from the pivot) is refused with what to do."""
        s = self.settings
        state = self.reset(q_home)

        def rcm(q):
            return [float(geo.rcm_error(*system.kin[i].flange(q[i]), system.ports[i])) for i in range(2)]

        start_rcm = rcm(state.q)
        start_force = np.linalg.norm(state.force, axis=1)
        for i, err in enumerate(start_rcm):
            if err > 0.002:
                arm = self.rig.arms[i].name
                raise HardwareError("not_in_port", f"the {arm} tool's shaft passes {1e3 * err:.1f} mm from its port's "
                                    "pivot: it is not through the port. Put it through by hand (freedrive on the teach "
                                    f"pendant), or check [arms.{arm}] port and base_pos in the rig file; then reset "
                                    "again.", arm)
        system.reset(state.q)
        goal = [system._tool_at(i, q_home[i]) for i in range(2)]
        goal_tips = np.array([tip for tip, _ in goal])
        tips = [t.tip.copy() for t in system.targets]
        rolls = [float(t.roll) for t in system.targets]
        waypoints = []  # per tool: retracted along its shaft to the start's depth, then the start tip
        for i, port in enumerate(system.ports):
            out = tips[i] - port
            depth = min(float(np.linalg.norm(out)), float(np.linalg.norm(goal_tips[i] - port)))
            waypoints.append([port + depth * out / max(float(np.linalg.norm(out)), 1e-9), goal_tips[i]])
        step, roll_step = s.home_speed * self.control_dt, s.home_roll_rate * self.control_dt
        end = self.clock() + s.home_timeout_s
        while True:
            done = True
            for i in range(2):
                while waypoints[i] and np.linalg.norm(waypoints[i][0] - tips[i]) <= 1e-9:
                    waypoints[i].pop(0)
                if waypoints[i]:
                    gap = waypoints[i][0] - tips[i]
                    tips[i] = tips[i] + gap * min(1.0, step / float(np.linalg.norm(gap)))
                    done = False
                dr = (goal[i][1] - rolls[i] + math.pi) % (2 * math.pi) - math.pi
                rolls[i] += max(-roll_step, min(roll_step, dr))
                done = done and abs(dr) <= roll_step
            self.begin_period()
            state = self.read()
            seen = system.observe(state.q, state.force)
            stops = [] if seen is None else [e for e in seen.events if e.level == "stop"]
            # an episode that ended with a shaft off its pivot (an RCM stop) or a tool pressed into
            # something (a force stop) starts the return there: the first periods bring the shaft
            # back and withdraw the tool, and those stops act only if the error or the force grows
            # past its start
            relieving = all(e.rule in ("rcm_measured", "tool_force") for e in stops) and all(
                now <= start + 2e-4 for now, start in zip(rcm(state.q), start_rcm, strict=True)) and all(
                now <= start + HOME_FORCE_SLACK
                for now, start in zip(np.linalg.norm(state.force, axis=1), start_force, strict=True))
            if stops and not relieving:
                self.halt()
                raise HardwareError("homing", f"the move back to the start pose was stopped: {stops[0].message}. Clear "
                                    "the box (a task object in the way?), then reset again.", stops[0].arm)
            actual = np.array([system.kin[i].tip(state.q[i]) for i in range(2)])
            if done and np.abs(actual - goal_tips).max() < HOME_TOL and np.abs(state.qd).max() < 1e-3:
                # at the start pose, touching nothing: the TCP force's zero (as zeroFtSensor would)
                self._force0 = self._raw_force()
                self._force[:] = 0.0
                return self.read()
            if self.clock() > end:
                self.halt()
                raise HardwareError("homing", f"the tools did not reach the start pose within {s.home_timeout_s:g} s "
                                    "(home_timeout_s in the rig file); both tools stopped.")
            res = system.track(np.array(tips), np.array(rolls))
            self.send(res.q, res.qd, res.jaw)

    def begin_period(self) -> None:
        """Start a control period: wait out the last one (`waitPeriod`). The periods keep a fixed
        schedule (each starts one period after the last one's start, not after its `initPeriod`,
        which would drift by the call's own time every period); one that starts more than a period
        late re-anchors the schedule on `initPeriod` (a stall is skipped, never caught up)."""
        c = self.ctrl[0]
        if self._t_start is None:
            self._t_start = c.initPeriod()
            return
        c.waitPeriod(self._t_start)
        due = self._t_start + self._period
        now = c.initPeriod()
        self._t_start = due if now - due < self._period else now

    def send(self, q: np.ndarray, qd: np.ndarray, jaw: np.ndarray) -> None:
        """servoJ both arms to `q` for one period (`qd` is not sent: servoJ takes positions) and
        command the jaws; a refused command is a `HardwareError` with its cause."""
        s, dt = self.settings, self.control_dt
        for k in range(2):
            if not self.ctrl[k].servoJ([float(x) for x in q[k]], 0.0, 0.0, dt, s.lookahead_time, s.gain):
                raise self._diagnose(k, "servoJ was refused")
            self.ctrl[k].kickWatchdog()
        for k, j in enumerate(self.jaws):
            j.command(float(jaw[k]))
        if self.world is not None:
            self.world.jaw_target = np.array(jaw, float)  # the stand-in's forceps close as commanded
        self._q_sent = np.asarray(q, float).copy()

    def read(self) -> MeasuredState:
        now = self.clock()
        q = np.zeros((2, 6))
        qd = np.zeros((2, 6))
        for k in range(2):
            self._check(k, age=True)
            r = self.recv[k]
            q[k] = r.getActualQ()
            qd[k] = r.getActualQd()
        raw = self._raw_force() - self._force0
        self._force += self._alpha * (raw - self._force)
        jaw = np.array([j.read() for j in self.jaws])
        return MeasuredState(q=q, qd=qd, jaw=jaw, time=now - self._t0, force=self._force.copy(),
                            force_port=np.full((2, 3), np.nan))

    @property
    def last_sent(self) -> np.ndarray:
        """The joints last sent (2 x 6; after a reset, where the arms are): holding them holds still."""
        if self._q_sent is None:
            raise RuntimeError("the ur backend has sent nothing yet: reset it first")
        return self._q_sent.copy()

    def stop(self) -> None:
        """Hold still: servoStop on both arms (the jaws keep their opening)."""
        for c in self.ctrl:
            c.servoStop()

    # --- faults ------------------------------------------------------------------------------------

    def _raw_force(self) -> np.ndarray:
        return np.array([self._R_base[k] @ np.asarray(self.recv[k].getActualTCPForce()[:3], float) for k in range(2)])

    def _check(self, k: int, age: bool = False) -> None:
        """Arm `k`'s connection, safety status, robot mode and (`age`) the age of its state."""
        arm = self.rig.arms[k].name
        r = self.recv[k]
        if not (r.isConnected() and self.ctrl[k].isConnected()):
            raise HardwareError("connection_lost", f"lost the connection to the {arm} UR3 ({self.rig.arms[k].ip}); "
                                "both tools stopped. Check the network cable and the robot's power; the recovery "
                                "reconnects.", arm)
        bits = int(r.getSafetyStatusBits())
        if bits & ~_OK_BITS:
            names = [n for b, n in SAFETY_BITS.items() if bits & (1 << b) and b > 1]
            if bits & _ESTOP_BITS:
                raise HardwareError("emergency_stop", f"the {arm} UR3 is emergency-stopped ({', '.join(names)}); both "
                                    "tools stopped. Find out why it was pressed; release the button, then power the "
                                    "arm on and release its brakes on the teach pendant.", arm)
            if bits & (1 << 2):
                raise HardwareError("protective_stop", f"the {arm} UR3 is in a protective stop; both tools stopped. "
                                                       "Look "
                                    "at what it hit or which limit it met (the teach pendant says), clear it, then "
                                    "unlock the protective stop on the teach pendant.", arm)
            raise HardwareError("safety", f"the {arm} UR3 reports {', '.join(names)} (safety status bits {bits:#x}); "
                                "both tools stopped. Read the teach pendant's message and clear it there.", arm)
        mode = int(r.getRobotMode())
        if mode != ROBOT_MODE_RUNNING:
            raise HardwareError("robot_mode", f"the {arm} UR3's robot mode is '{ROBOT_MODES.get(mode, mode)}', not "
                                "running; both tools stopped. Power it on and release the brakes on the teach pendant.",
                                arm)
        if age:
            # the state's age: host time less the controller's timestamp, beyond the best seen (the
            # two clocks' offset plus the link's least latency); a stream that stops, or a link
            # that slows, ages it
            ts = float(r.getTimestamp())
            offset = self.clock() - ts  # the host's clock read after the packet's
            self._offset[k] = min(self._offset[k], offset)
            old = offset - self._offset[k]
            if old > self.settings.stale_s:
                raise HardwareError("stale_state", f"the {arm} UR3's state is {1e3 * old:.0f} ms older than its link "
                                    f"delivers (at most {1e3 * self.settings.stale_s:.0f} ms: stale_s in the rig "
                                    "file); "
                                    "both tools stopped. The link stalls, drops packets or slowed down: check the "
                                    "cable and that nothing else loads the network or this computer.", arm)

    def _diagnose(self, k: int, what: str) -> HardwareError:
        """Why arm `k` refused a command: its status, or the refusal itself."""
        try:
            self._check(k)
        except HardwareError as e:
            return e
        arm = self.rig.arms[k].name
        running = self.ctrl[k].isProgramRunning()
        return HardwareError("script_stopped" if not running else "refused",
                             f"{what} on the {arm} UR3" + ("" if running else " (its control script is not running: "
                             "the controller's watchdog stopped it, or another program took over)") + "; both tools "
                                                                                                  "stopped.",
                             arm)

    def restart_periods(self) -> None:
        """The next `begin_period` anchors the periods' schedule afresh."""
        self._t_start = None

    def halt(self, fault: HardwareError | None = None) -> None:
        """Stop both tools now, whatever state the link is in: servoStop each arm that answers, the
        jaws held where they are. A `fault` is kept (`fault`, the first until `recover`): the next
        episode waits for `recover`."""
        if fault is not None and self.fault is None:
            self.fault = fault
        for c in self.ctrl:
            with contextlib.suppress(Exception):  # the other arm must stop even if this one's link is gone
                c.servoStop()
        for j in self.jaws:
            with contextlib.suppress(Exception):  # and each jaw holds, whatever the other's state
                j.hold()
        self.halted_at = self.clock()
        self._t_start = None

    def recover(self, guide=None) -> None:
        """Guided recovery after `fault`: `guide.step(text)` shows an instruction and waits for the
        user's confirmation (it raises to abort), `guide.info(text)` reports. Reconnects, waits for
        the operator to clear stops at the teach pendant, uploads the control script again, sets
        the watchdog, TCP and payload again, reconnects the jaws. Raises `HardwareError` if the
        arms are still not ready after the steps. `guide` defaults to the terminal's."""
        if guide is None:
            guide = TerminalGuide()
        fault = self.fault
        if fault is not None:
            guide.info(f"Stopped: {fault.message}")
            if fault.reason == "divergence":
                guide.step("Check that nothing blocks the arm and that the rig file's bases and TCPs are right "
                           "(roboscope rig check); confirm to continue.")
        for k, arm in enumerate(self.rig.arms):
            c, r = self.ctrl[k], self.recv[k]
            for _ in range(3):
                if c.isConnected() and r.isConnected():
                    break
                guide.info(f"Reconnecting to the {arm.name} UR3 at {arm.ip} ...")
                if not (c.reconnect() and r.reconnect()):
                    guide.step(f"The {arm.name} UR3 at {arm.ip} does not answer: check its power and network cable, "
                               "then confirm to try again.")
            for _ in range(3):
                if r.isEmergencyStopped():
                    guide.step(f"The {arm.name} UR3 is emergency-stopped: find out why, release the e-stop button, "
                               "then power the arm on and release its brakes on the teach pendant. Confirm when done.")
                elif r.isProtectiveStopped():
                    guide.step(f"The {arm.name} UR3 is in a protective stop: look at what it hit, clear the workspace, "
                               "then unlock the protective stop on the teach pendant. Confirm when done.")
                else:
                    break
                # the pendant's action reaches the RTDE state within a few periods: wait for it
                self._wait_for(lambda r=r: not (r.isEmergencyStopped() or r.isProtectiveStopped()), RECOVER_WAIT_S)
            for _ in range(3):  # the state must arrive again (a stalled link, dropped packets)
                if self._wait_for(lambda k=k: self._fresh(k), RECOVER_WAIT_S):
                    break
                guide.step(f"The {arm.name} UR3's state does not arrive ({arm.ip}): check the network cable and "
                           "that nothing else loads the network or this computer, then confirm to try again.")
            if not c.isProgramRunning():
                guide.info(f"Uploading the control script to the {arm.name} UR3 again ...")
                c.reuploadScript()
            self._setup(k)
            self._check(k)
        for j in self.jaws:
            j.connect()
        self.fault = None
        self._t_start = None
        guide.info("Both arms are ready.")

    def _fresh(self, k: int) -> bool:
        """Arm `k`'s state advances: its controller timestamp moves within three periods."""
        r = self.recv[k]
        t0 = float(r.getTimestamp())
        return self._wait_for(lambda: float(r.getTimestamp()) > t0, 3 * self.control_dt)

    def _wait_for(self, ready, timeout_s: float) -> bool:
        """Poll `ready()` every 50 ms for up to `timeout_s` (on the stand-in's clock where it plays)."""
        end = self.clock() + timeout_s
        while not ready():
            if self.clock() >= end:
                return False
            if self.world is not None:
                self.world.sleep_until(self.world.now() + 0.05)
            else:
                time.sleep(0.05)
        return True

    def close(self) -> None:
        for c in self.ctrl:
            if c is not None:
                try:
                    c.servoStop()
                    c.stopScript()
                except Exception:  # noqa: BLE001 (closing)
                    pass
        for j in self.jaws:
            with contextlib.suppress(Exception):  # closing
                j.close()
        self._disconnect_all()


BACKEND = UrBackend
