"""The teleoperation loop: a fixed-rate control loop from any input device through the command path.

Every control tick (125 Hz, the UR3 CB3's servoJ rate; 500 Hz for the e-Series) the loop polls the
device, applies the speed steps, runs one tick of the environment's trainer runtime (RCM controller,
safety guard, the backend's period) and waits for the next tick's deadline. Every `ticks_per_step` ticks it
closes an environment step (observation, reward, success) and hands a `Frame` to its caller: the
recorder and the on-site window run at the environment rate (25 Hz) between ticks.

The **watchdog** stops both tools (`RCMSystem.stop`: targets where the tools are, no ramp) when the
device's newest sample is older than `watchdog_s` (100 ms): a frozen window, an unplugged stylus,
a stalled network client; and while the device holds them (`DeviceInput.hold`: the remote
console's emergency stop, its operator's dropped connection). The tools stay stopped until fresh
input arrives.

Each tick's exact command (the 10-D action as float32, both tools' speeds, the watchdog flag) is kept
in the frame, so a recorded episode replays through the same path tick for tick (`recording.replay`).

The loop needs of its environment only what `teleop.protocol.TeleopEnv` lists (`RoboScopeEnv` is one):
it drives the env's runtime (``env.runtime``) and asks the env for each step's result.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from roboscope_gym.rcm.action import ACTION_DIM, tip_basis
from roboscope_gym.rcm.system import checked_action
from roboscope_gym.runtime import TrainerRuntime
from roboscope_gym.safety import WATCHDOG_RULE, SafetyEvent
from roboscope_gym.teleop.device import DeviceInput, InputDevice, ToolView
from roboscope_gym.teleop.protocol import TeleopEnv

#: columns of a tick command: the 10-D action, the left and right tools' speed settings, the
#: watchdog stop flag
TICK_COMMAND_DIM = ACTION_DIM + 3
SPEED_COLUMNS = slice(ACTION_DIM, ACTION_DIM + 2)
STOP_COLUMN = ACTION_DIM + 2
#: recordings before per-tool speeds: one speed column for both tools, then the stop flag
LEGACY_TICK_COMMAND_DIM = ACTION_DIM + 2

@dataclass
class Frame:
    """One environment step of the loop (what the recorder and the window get, at 25 Hz)."""

    obs: dict
    #: (10,) float32: the action of the step's last tick (what a policy at the env rate learns)
    action: np.ndarray
    #: (ticks_per_step, 13) float32: every tick's action, both speeds and watchdog flag (replay)
    tick_commands: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict
    #: episode-control events the device raised during the step
    events: tuple[str, ...] = ()
    #: the task's object state after the step (`environment_state`), float32
    env_state: np.ndarray | None = None
    #: with `run_step(render=False)`: what the cameras see (`env.scene_state()`), to render later
    scene: tuple | None = None
    #: the control tick (since reset) the step started at: `info["safety_events"]` carry ticks
    first_tick: int = 0
    #: perf_counter time (s) the step ended: the scene its images show was taken then (the remote
    #: console's frame age counts from here)
    time: float = 0.0


@dataclass
class LoopStats:
    """What the loop measured (s). `jitter` is each tick's start minus its deadline."""

    period: float
    jitter: list[float] = field(default_factory=list)
    #: device event (`DeviceInput.event_time`) to the joint command that reflects it being sent
    latency: list[float] = field(default_factory=list)
    #: compute time of each tick (poll + controller + guard + physics)
    tick_time: list[float] = field(default_factory=list)
    overruns: int = 0  # ticks that started more than a period late (the schedule is re-anchored)
    watchdog_stops: int = 0

    def summary(self) -> dict:
        def q(xs, p):
            return float(np.percentile(xs, p)) if xs else float("nan")

        return {
            "period_ms": 1e3 * self.period, "ticks": len(self.jitter), "overruns": self.overruns,
            "watchdog_stops": self.watchdog_stops,
            "jitter_ms": {"median": 1e3 * q(self.jitter, 50), "p99": 1e3 * q(self.jitter, 99),
                          "max": 1e3 * max(self.jitter, default=float("nan"))},
            "tick_ms": {"median": 1e3 * q(self.tick_time, 50), "p99": 1e3 * q(self.tick_time, 99)},
            "latency_ms": {"n": len(self.latency), "median": 1e3 * q(self.latency, 50),
                           "p99": 1e3 * q(self.latency, 99), "max": 1e3 * max(self.latency, default=float("nan"))},
        }


class TeleopLoop:
    """Drive `env` (a `TeleopEnv`: `RoboScopeEnv` unwrapped) from `device` at the env's control rate.

    `realtime=False` runs as fast as the machine allows (headless demonstration generation with
    a policy device); there is no wall-clock schedule then, and no watchdog.
    """

    def __init__(self, env: TeleopEnv, device: InputDevice, realtime: bool = True, watchdog_s: float | None = None,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep):
        self.env = env
        self.runtime = env.runtime
        self.device = device
        self.realtime = realtime
        self.watchdog_s = env.cfg.teleop.watchdog_s if watchdog_s is None else float(watchdog_s)
        self.clock, self.sleep = clock, sleep
        self.period = env.cfg.control.dt
        self.stats = LoopStats(self.period)
        self._deadline: float | None = None
        self._last_event = -np.inf
        self._stopped = False  # the watchdog holds the tools until fresh input
        self._hold = ""  # the device's hold at the last tick (`DeviceInput.hold`)
        # the jaws' contact forces cost a pass over the contacts: only for devices that render them
        self._haptic = type(device).feedback is not InputDevice.feedback
        self._acks = type(device).commanded is not InputDevice.commanded

    def reset_stats(self) -> None:
        """Forget what the loop measured so far (a new episode, or after a warm-up)."""
        self.stats = LoopStats(self.period)

    def start(self) -> None:
        """Anchor the schedule: the next tick is due now (call after a reset)."""
        self._deadline = self.clock()
        self._last_event = self._deadline  # input from before the start is not this run's latency
        self._stopped = False
        self._hold = ""  # a hold that holds at the start is this run's event too
        # a backend that paces its own periods (the ur backend's waitPeriod) starts its schedule here too
        self.runtime.restart_periods()

    def view(self) -> ToolView:
        rt = self.runtime
        axes = [rt.tool_axis(k) for k in range(2)]
        return ToolView(np.array([tip_basis(a) for a in axes]), np.array([rt.tool_tip(k) for k in range(2)]))

    def _wait(self) -> None:
        if self._deadline is None:
            self.start()
        deadline = self._deadline
        assert deadline is not None  # start() sets it
        if self.realtime:
            now = self.clock()
            if deadline - now > 0:
                self.sleep(deadline - now)
            now = self.clock()
            late = now - deadline
            self.stats.jitter.append(late)  # overruns included: the figure hides no stall
            if late > self.period:  # a stall (the machine, a slow frame): skip, do not burst
                self.stats.overruns += 1
                deadline = now
        self._deadline = deadline + self.period

    def tick(self, view: ToolView | None = None) -> tuple[np.ndarray, DeviceInput, str]:
        """One control tick; returns (the 12-number tick command, the device input, instability)."""
        self._wait()
        t0 = self.clock()
        inp = self.device.poll(view)
        # the watchdog judges input age in wall time; a loop that is not real time has no stale input;
        # a device that holds the tools (`DeviceInput.hold`) is stopped the same way
        age = t0 - inp.sample_time
        stale = (self.realtime and age > self.watchdog_s) or bool(inp.hold)
        rt = self.runtime
        apply_speed_input(rt, inp)
        stop = stale and not self._stopped
        # a hold that begins while the tools are stopped already (stale input) is still an event of its
        # own: the emergency stop is never hidden behind a watchdog stop a tick before it
        new_hold = bool(inp.hold) and inp.hold != self._hold
        if stale:
            action = np.zeros(ACTION_DIM)
            if stop or new_hold:
                self.stats.watchdog_stops += 1
                why = inp.hold or f"input {1e3 * age:.0f} ms old (> {1e3 * self.watchdog_s:.0f} ms)"
                rt.note(SafetyEvent(WATCHDOG_RULE, "both", "stop", age, self.watchdog_s,
                                    f"{why}; both tools stopped", rt.ticks))
        else:
            # the command as recorded (float32), so that replay feeds exactly the same numbers
            action, clips = checked_action(inp.action, rt.ticks)
            action = action.astype(np.float32).astype(np.float64)
            for e in clips:
                rt.note(e)  # a device or policy out of [-1, 1]: clipped, and said so
        self._stopped = stale
        self._hold = inp.hold
        unstable = rt.tick(action, stop=stop)
        t1 = self.clock()
        if self._haptic:
            self.device.feedback(rt.tool_forces())  # haptics at the control rate (their servo runs at 1 kHz)
        if self._acks:
            self.device.commanded(t1)
        if self.realtime:
            self.stats.tick_time.append(t1 - t0)
            if inp.event_time > self._last_event and np.isfinite(inp.event_time) and inp.event_time > 0:
                self.stats.latency.append(t1 - inp.event_time)
        self._last_event = max(self._last_event, inp.event_time)
        cmd = np.concatenate([action, rt.speeds, [float(stop)]]).astype(np.float32)
        return cmd, inp, unstable

    def run_step(self, jobs: Sequence[Callable[[], object]] = (), render: bool = True) -> Frame:
        """`ticks_per_step` ticks and the environment step they make. `jobs` (the recorder's and
        the window's work for the previous frame) run one after each tick but the last, in the
        slack of the control period, so none of them delays a tick; a job that returns False is
        not ready yet and is tried again after the next tick. `render=False` leaves the
        cameras out of `frame.obs` and keeps `frame.scene` instead, for `env.render_scene` in a
        later slot: a 240 x 320 image takes ~5 ms, most of a period."""
        env, rt = self.env, self.runtime
        first_tick = rt.ticks
        rt.begin_step()
        n = rt.ticks_per_step
        # rows of ticks not run (an instability ended the step) keep a NaN speed: replay stops there
        cmds = np.zeros((n, TICK_COMMAND_DIM), np.float32)
        cmds[:, SPEED_COLUMNS] = np.nan
        events: list[str] = []
        unstable = ""
        view = self.view()
        last = ran = 0
        for j in range(n):
            cmds[j], inp, unstable = self.tick(view)
            last = j
            events.extend(inp.events)
            if unstable:
                break
            if ran < len(jobs) and j < n - 1 and jobs[ran]() is not False:
                ran += 1  # a job that returns False is not ready (it waits on another thread): next slot
        finish_jobs(jobs[ran:])  # what did not fit (more jobs than ticks, or a step cut short)
        obs, reward, term, trunc, info = env.step_result(render=render)
        self.device.observe(obs)
        state = env.environment_state()
        return Frame(obs, cmds[last, :ACTION_DIM].copy(), cmds, reward, term, trunc, info, tuple(events), state,
                     None if render else env.scene_state(), first_tick, self.clock())


def apply_speed_input(runtime: TrainerRuntime, inp: DeviceInput) -> None:
    """A device's speed changes on `runtime`'s tools: per tool, a slider setting outright (kept
    within the slider's range), then the speed keys' steps (which stop at its ends)."""
    if inp.speed_set != (None, None):
        c = runtime.cfg.command
        for tool, value in enumerate(inp.speed_set):
            if value is not None:
                runtime.set_speed(min(max(float(value), c.speed_min), c.speed_max), tool)
    if inp.speed_steps != (0, 0):
        runtime.step_speed(inp.speed_steps)


def finish_jobs(jobs: Sequence[Callable[[], object]]) -> None:
    """Run slack jobs now, in order, waiting for any that is not ready (returns False)."""
    for job in jobs:
        while job() is False:
            time.sleep(0.0005)


def replay_ticks(env: TeleopEnv, tick_commands: np.ndarray) -> tuple:
    """Re-run one recorded environment step from its tick commands (ticks x 13: action, left and
    right speed, watchdog flag; or the 12 columns of recordings from before per-tool speeds, one
    speed for both) through the same path as the loop; returns the Gymnasium 5-tuple."""
    rows = np.asarray(tick_commands, dtype=np.float32)
    if rows.ndim != 2 or rows.shape[1] not in (TICK_COMMAND_DIM, LEGACY_TICK_COMMAND_DIM):
        raise ValueError(f"tick commands must be (ticks, {TICK_COMMAND_DIM}) (or ({LEGACY_TICK_COMMAND_DIM}) from "
                         f"older recordings); got {rows.shape}")
    legacy = rows.shape[1] == LEGACY_TICK_COMMAND_DIM
    rt = env.runtime
    rt.begin_step()
    for row in rows:
        if not np.isfinite(row[ACTION_DIM]):
            break  # ticks the recorded step did not run
        speed = float(row[ACTION_DIM]) if legacy else (float(row[ACTION_DIM]), float(row[ACTION_DIM + 1]))
        if rt.tick(row[:ACTION_DIM].astype(np.float64), speed=speed, stop=bool(row[-1])):
            break
    return env.step_result()
