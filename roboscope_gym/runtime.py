"""The trainer runtime: the RCM system (command path, controller, guard) and one backend, stepped
one control period at a time, with what each environment step of them produced.

`TrainerRuntime` owns the RCM system (`rcm.system.RCMSystem`: the tools' targets, the controllers,
the guard and the tools' speed settings), one backend (`backends`: the MuJoCo twin, or the real
UR3s mirrored into it) and the step's record: its safety events, its measured stop, the hardware
fault of the episode, the tools' force peaks, the clock. An environment step is `begin_step`,
`ticks_per_step` calls of `tick` (one per control period) and `finish_step`; what the step means
to a learner (observation, reward, termination) is the Gymnasium environment's
(`envs.base.RoboScopeEnv`, a facade over this runtime). The teleoperation loop drives the runtime
tick by tick in real time, and asks the environment only for the step's result; replay drives it
with the recorded ticks; the learned assistance forecasts on a copy of it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from roboscope_gym.backends import TickOutcome, backend_class
from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.model.scene import build_model
from roboscope_gym.model.twin import Twin
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.safety import WATCHDOG_RULE, SafetyEvent, SafetyRule

#: a simulation this far out of bounds is unstable (rad/s, m/s)
MAX_QVEL = 1e3


class ResetNeeded(RuntimeError):
    """The trainer was stepped before its first `reset` (a fresh or unpickled environment)."""


@dataclass
class StepOutcome:
    """How an environment step ended, on the trainer's side."""

    #: why the twin became unstable ("" when all is well): the episode ends cleanly (truncated)
    unstable: str
    #: the step's first measured stop (`safety.measured`): the tools were stopped
    stop: SafetyEvent | None
    #: the hardware fault that stopped the tools this episode (the ur backend), if any
    fault: HardwareError | None


class TrainerRuntime:
    """Both tools through their ports on one backend; see the module docstring.

    `cfg`'s rates are replaced by `control_rate_hz` / `env_rate_hz` where given, after the backend's
    own configuration (the ur backend's rig sets the servo rate and where things are); the result
    is `self.cfg`. `objects_xml` is the task's objects (MJCF) in the twin. `speed` is both tools'
    starting speed setting (one number or a (left, right) pair). `safety_rules` are extra
    `SafetyRule`s the guard runs after its own. `backend` names the backend (`backends.BACKENDS`);
    `rig` is the ur backend's rig file (a path or a `roboscope_gym.rig.Rig`)."""

    def __init__(self, cfg: RoboScopeConfig = DEFAULT, *, controller: str = DEFAULT_CONTROLLER, objects_xml: str = "",
                 safety_rules: Sequence[SafetyRule] = (), speed: float | tuple[float, float] = 1.0,
                 backend: str = "sim", rig=None, control_rate_hz: float | None = None,
                 env_rate_hz: float | None = None, label: str = "trainer"):
        backend_cls = backend_class(backend)
        cfg, rig = backend_cls.configure(cfg, rig, control_rate_hz)
        #: the configuration this runtime runs: every rate and duration derives from `cfg.control`
        self.cfg = cfg = cfg.with_rates(control_rate_hz, env_rate_hz)  # checks the rates
        #: what a `ResetNeeded` names (the environment and its task)
        self.label = label
        self.system = RCMSystem(controller, cfg, rules=safety_rules)
        self.system.set_speed(speed)  # one owner of speed: the system's per-tool settings
        #: the backend (`backends.base.Backend`) and its MuJoCo twin: the simulation itself on the
        #: sim backend; on the ur backend the twin that mirrors the real arms' actual joints and
        #: predicts each command before it is sent
        self.backend = backend_cls(Twin(cfg, build_model(cfg, objects=objects_xml)), cfg, rig, objects_xml)
        self.twin: Twin = self.backend.twin
        self.rig = rig
        self.ticks_per_step = cfg.control.ticks_per_step
        self.dt = cfg.control.env_dt  # s per environment step
        #: s since the episode's reset (whole environment steps)
        self.elapsed = 0.0
        #: this step's safety events (every warning, clip and stop, as `SafetyEvent`s)
        self.events: list[SafetyEvent] = []
        #: the hardware fault that stopped the tools this episode (`HardwareError`), or None
        self.fault: HardwareError | None = None
        #: this step's peak squared force on each tool (N^2): row 0 from the port, row 1 from
        #: everything else (NaN where the backend cannot tell them apart)
        self.force_peak = np.zeros((2, 2))
        #: (2,) this step's largest distance of each shaft from its port (m) the measured rules
        #: judged (every physics step on the sim backend): `info["rcm_error"]` is the step's worst
        self.rcm_peak = np.zeros(2)
        #: (2, 3) each tool tip's velocity over the last step (m/s, world)
        self.tip_velocity = np.zeros((2, 3))
        self._step_tips = np.zeros((2, 3))
        self._stop: SafetyEvent | None = None
        self._unstable = ""
        self._needs_reset = True

    # --- the episode and its steps -------------------------------------------------------------------

    def reset(self, place: Callable[[], None] | None = None) -> np.ndarray:
        """Start an episode: the tools at their start (home; on the ur backend they return there
        through their ports), the twin reset there, then `place()` (the task places its objects in
        the twin) and the twin's kinematics. Returns the joints control starts from (2 x 6 rad)."""
        q0 = self.system.reset()
        for t in self.system.targets:
            t.opening = 0.0
        q0 = self.backend.start(self.system, q0)
        self.fault = None
        self.twin.reset(q0)
        if place is not None:
            place()
        mujoco.mj_forward(self.twin.model, self.twin.data)
        self.backend.placed()
        self.elapsed = 0.0
        self.events = []
        self.force_peak[:] = 0.0
        self.rcm_peak[:] = 0.0
        self.tip_velocity[:] = 0.0
        self._stop = None
        self._unstable = ""
        self._needs_reset = False
        return q0

    def begin_step(self, events: Sequence[SafetyEvent] = ()) -> None:
        """Start an environment step: its safety events start with `events` (e.g. the action's
        clips)."""
        if self._needs_reset:
            raise ResetNeeded(f"call reset() before stepping this {self.label}: a new or unpickled environment has no "
                              "episode yet")
        self.events = list(events)
        self.force_peak[:] = 0.0
        self.rcm_peak[:] = 0.0
        self._step_tips[:] = (self.tool_tip(0), self.tool_tip(1))  # for the tips' velocities (a few us)
        self._unstable = ""

    def tick(self, action: np.ndarray, speed=None, stop: bool = False) -> str:
        """One control period on the backend for the 10-D `action` at the tools' speed settings,
        or at `speed` (one number or a (left, right) pair, which becomes the setting: replay).
        `stop` first halts both tools where they are (the teleoperation watchdog). Returns why the
        twin became unstable, or "" when all is well (then the step should end)."""
        out = self.backend.tick(self.system, action, speed, stop)
        self._take(out)
        if out.unstable:
            self._unstable = out.unstable
        return out.unstable

    def _take(self, out: TickOutcome) -> None:
        if out.events:
            self.events.extend(out.events)
        if out.port_sq is not None and out.other_sq is not None:  # the two come together
            np.maximum(self.force_peak[0], out.port_sq, out=self.force_peak[0])
            np.maximum(self.force_peak[1], out.other_sq, out=self.force_peak[1])
        if out.rcm_peak is not None:
            np.maximum(self.rcm_peak, out.rcm_peak, out=self.rcm_peak)
        if out.stop is not None and self._stop is None:
            self._stop = out.stop
        if out.fault is not None and self.fault is None:
            self.fault = out.fault

    def finish_step(self) -> StepOutcome:
        """End the step: the clock and the tips' velocities move on, the twin's state is checked
        (an unstable twin is reset to the commanded joints, so the last observation is finite, and
        stops the real arms where there are any), and the step's measured stop is handed over."""
        unstable = self._unstable or self._instability()  # the state itself: once per step
        self.elapsed += self.dt
        self.tip_velocity[:] = ((self.tool_tip(0), self.tool_tip(1)) - self._step_tips) / self.dt
        if unstable:
            out = self.backend.twin_unstable(self.system, unstable)
            if out is not None:
                self._take(out)
            self.twin.reset(self.system.q)
        stop, self._stop = self._stop, None
        return StepOutcome(unstable, stop, self.fault)

    def _instability(self) -> str:
        """The twin's state itself (MuJoCo's divergence flags are the backend's, every tick)."""
        d = self.twin.data
        v = float(np.abs(d.qvel).max())  # NaN fails the comparison below
        if not v <= MAX_QVEL or not np.isfinite(d.qpos).all():
            return f"simulation state not finite or too fast (|qvel| max {v:.3g}): an exploding contact"
        return ""

    def note(self, event: SafetyEvent) -> None:
        """Add an event from outside the command path to this step's (the loop's watchdog)."""
        self.events.append(event)

    @property
    def ticks(self) -> int:
        """Control ticks since the episode's reset."""
        return self.system.ticks

    @property
    def safety_rules(self) -> tuple[str, ...]:
        """Names of every rule this runtime's events can come from (the guard's, the system's own,
        the teleoperation loop's watchdog and the backend's own), in a fixed order: what a
        recording stores per tick."""
        return (*self.system.rule_names, WATCHDOG_RULE, *self.backend.rule_names)

    # --- the tools' speed: one setting per tool, owned by the system ----------------------------------

    @property
    def speeds(self) -> tuple[float, float]:
        """The tools' speed settings (left, right), in the slider's range."""
        return self.system.speed_values()

    def set_speed(self, speed, arm: int | None = None) -> tuple[float, float]:
        """Set tool `arm`'s speed (None: both, one number or a (left, right) pair); raises
        `ValueError` outside the slider's range. Returns both settings."""
        return self.system.set_speed(speed, arm)

    def step_speed(self, steps: tuple[int, int]) -> tuple[float, float]:
        """Move each tool's speed by whole speed steps (the speed keys), stopping at the range's
        ends. Returns both settings."""
        return self.system.step_speed(steps)

    # --- the tools as the twin has them ---------------------------------------------------------------

    def tool_tip(self, arm: int) -> np.ndarray:
        """Tool tip (the jaw tip) of arm 0 (left) or 1 (right) in the twin, world frame (m)."""
        return self.twin.data.site_xpos[self.twin.index[arm].tip_site].copy()

    def tool_axis(self, arm: int) -> np.ndarray:
        """Unit vector along the twin's shaft, toward the tip (world)."""
        return self.twin.data.site_xmat[self.twin.index[arm].flange_site].reshape(3, 3)[:, 2].copy()

    def jaw_angle(self, arm: int) -> float:
        """The twin's jaw opening (rad per jaw)."""
        return float(self.twin.data.qpos[self.twin.index[arm].jaw_qpos[0]])

    def step_rcm_error(self) -> np.ndarray:
        """(2,) each shaft's largest distance from its port's pivot over the step (m): the worst
        the measured rules judged (every physics step on the sim backend) and the state now."""
        return np.maximum(self.rcm_peak, [self.rcm_error(0), self.rcm_error(1)])

    def rcm_error(self, arm: int) -> float:
        """The twin's shaft's distance from its port's pivot now (m)."""
        idx = self.twin.index[arm]
        R = self.twin.data.site_xmat[idx.flange_site].reshape(3, 3)
        return float(geo.rcm_error(R, self.twin.data.site_xpos[idx.flange_site], self.system.ports[arm]))

    def tool_forces(self) -> np.ndarray:
        """(2, 3) the force (N, world) on each tool that a Touch device renders as feedback: the
        jaws' contact forces in the twin, or the wrist's force reading of the real arms."""
        return self.backend.tool_forces()

    # --- the backend's own ---------------------------------------------------------------------------

    def restart_periods(self) -> None:
        """The next control period starts the backend's periods' schedule afresh (the teleoperation
        loop anchors its own schedule and calls this, so the two agree)."""
        self.backend.restart_periods()

    def recover(self, guide=None) -> None:
        """The guided recovery after a hardware stop (the ur backend's); `guide` shows each step
        and waits for the user (default: the terminal). Then `reset` works again."""
        self.backend.recover(guide)
        self.fault = None

    def copy_from(self, other: TrainerRuntime) -> None:
        """Take `other`'s state (same configuration and scene): the twin's simulation state, a copy
        of its command path (controllers, targets, speeds, guard), its clock and tips' velocities;
        then step this copy without touching `other` (the learned assistance's forecast)."""
        self.twin.copy_state(other.twin)
        self.system = copy.deepcopy(other.system)
        self.elapsed = other.elapsed
        self.tip_velocity[:] = other.tip_velocity
        self._needs_reset = False

    def close(self) -> None:
        self.backend.close()
