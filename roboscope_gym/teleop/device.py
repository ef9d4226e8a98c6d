"""What every input device gives the teleoperation loop: one `DeviceInput` per poll.

A device (keyboard, Touch, gamepad, SpaceMouse, a scripted expert or trained policy) turns its raw
state into the shared 10-D action of `roboscope_gym.rcm.action` (5 rates per tool in [-1, 1]),
plus the events that are not action dimensions: speed up / down steps, the clutch (free state) of
each tool and episode control (next, re-record, stop). Each device's mapping is a small pure
function from raw device state to this, tested on its own; the device classes only read hardware.

Devices that work in the box frame (a Touch stylus moves in space, not along the shaft) need the
tools' current frames: the loop passes a `ToolView` to `poll` every tick.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from roboscope_gym.rcm.action import ACTION_DIM

#: episode-control events, as in LeRobot's recorder (right arrow, left arrow, Esc there)
NEXT, RERECORD, STOP = "next", "rerecord", "stop"
#: end the attempt in progress (saved, as NEXT) and go on with the session: Esc, on site and on the
#: remote console alike. Between attempts it ends the session when the device's person runs it
#: (`InputDevice.owns_session`: on site, Esc again on the scorecard), and does nothing for the remote
#: console's trainee (only the supervisor ends a remote session)
END = "end"
EPISODE_EVENTS = (NEXT, RERECORD, STOP, END)
#: a hold (`DeviceInput.hold`) whose reason starts with this is an emergency stop (the remote
#: console's): the loop's stop event for it is labelled as one, not as the input watchdog
ESTOP_REASON = "emergency stop"


def dead_zone(v: float, dz: float) -> float:
    """A deflection in [-1, 1] with a symmetric dead zone `dz`, rescaled to start from 0 at its
    edge and reach 1 at full deflection (sticks, triggers, SpaceMouse axes)."""
    v = float(v)
    m = abs(v)
    return 0.0 if m <= dz else float(np.copysign(min(1.0, (m - dz) / (1.0 - dz)), v))


class DeviceUnavailable(RuntimeError):
    """The device or its library is not there. The message names what is missing and how to get
    it; the keyboard works without any extra."""


@dataclass
class ToolView:
    """The tools as the loop sees them this tick (world = box frame, m)."""

    #: (2, 3, 3): per tool, columns in / right / up unit vectors of the tip (`rcm.action.tip_basis`)
    basis: np.ndarray
    #: (2, 3): tool-tip positions (m)
    tips: np.ndarray


@dataclass
class DeviceInput:
    """One poll of a device."""

    #: (10,) the shared action, rates in [-1, 1]; zero where a tool is clutched
    action: np.ndarray
    #: perf_counter time (s) of the newest sample the device read from its hardware or OS: the
    #: watchdog stops both tools when this is older than its timeout
    sample_time: float
    #: perf_counter time (s) of the newest raw event that changed `action` (a key pressed or
    #: released, a stylus sample): the latency benchmark measures from here to the joint command
    event_time: float = 0.0
    #: per tool (left, right): speed setting steps since the last poll, +n faster, -n slower (the
    #: paper's per-tool speed keys)
    speed_steps: tuple[int, int] = (0, 0)
    #: per tool: a speed setting chosen outright since the last poll (the on-screen slider), or None
    speed_set: tuple[float | None, float | None] = (None, None)
    #: per tool: the free (clutch) state, where device motion does not move the tool
    clutch: tuple[bool, bool] = (False, False)
    #: episode control events since the last poll (NEXT, RERECORD, STOP, END)
    events: tuple[str, ...] = ()
    #: why the device holds both tools now, or "": the remote console's emergency stop, its
    #: operator's dropped connection, the lock taken back. The loop stops the tools as its watchdog
    #: does (one stop event, then zero rates) for as long as it is set
    hold: str = ""

    @staticmethod
    def idle(now: float | None = None) -> DeviceInput:
        t = time.perf_counter() if now is None else now
        return DeviceInput(np.zeros(ACTION_DIM), t, t)


class InputDevice(ABC):
    """An input device. Use as a context manager (`with device: ...`) or call open / close."""

    #: short name, as given to `roboscope record --device`
    name: str = "device"
    #: the person at this device runs the session (on site): their END between attempts (Esc on the
    #: scorecard or in the countdown) ends the session. False for the remote console's trainee: only
    #: the supervisor ends a remote session
    owns_session: bool = True

    def open(self) -> None:  # noqa: B027 - optional: a device overrides it or it does nothing
        """Connect to the hardware or library; raise `DeviceUnavailable` with a clear message."""

    @abstractmethod
    def poll(self, view: ToolView | None = None) -> DeviceInput:
        """The device's state now, without blocking (the loop calls this every control tick)."""

    def observe(self, obs: dict) -> None:  # noqa: B027 - optional: a device overrides it or it does nothing
        """The environment's observation after each step (and after reset): policies act on it."""

    def feedback(self, forces: np.ndarray) -> None:  # noqa: B027 - optional: the loop looks for an override
        """Render tool contact forces (2, 3; N, world frame) on the device, if it can. The loop
        computes the forces every tick only for devices that override this."""

    def commanded(self, t: float) -> None:  # noqa: B027 - optional: the loop looks for an override
        """Called by the loop after each tick whose command went out (`t`: perf_counter after the
        tick's physics or servoJ), for devices that override it: the remote console acknowledges
        each key to the browser that pressed it, with the time the tool moved."""

    def reset(self) -> None:  # noqa: B027 - optional: a device overrides it or it does nothing
        """Forget held state between episodes (keys, clutch anchors)."""

    def close(self) -> None:  # noqa: B027 - optional: a device overrides it or it does nothing
        """Release the hardware."""

    def __enter__(self) -> InputDevice:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
