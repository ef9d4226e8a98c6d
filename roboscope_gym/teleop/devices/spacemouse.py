"""A 3Dconnexion SpaceMouse (pyspacemouse, extra `spacemouse`) driving one tool.

pyspacemouse's default (legacy) axes: x = push the cap right, y = push it away from you, z = pull
it up (each in [-1, 1]); yaw = twist about the vertical. With the SpaceMouse in front of the box:

| cap motion                 | tool rate (index within the tool) |
|----------------------------|-----------------------------------|
| push right (+x)            | right (+1)                        |
| push away (+y)             | up (+2): up the screen, box +y    |
| push down (-z)             | in (+0); pull up = out            |
| twist (yaw)                | roll (3), sign `spacemouse_roll_sign` |
| button 0 / button 1        | grasp (+4) / release (-4)         |

Each axis has a dead zone (`TeleopConfig.spacemouse_dead_zone`, fraction of full deflection) and
is rescaled so the rate starts from 0 at its edge. The cap is spring-centred, so deflection is a
rate, like a held key.

pyspacemouse API relied on (JakubAndrysek/PySpaceMouse; README and pyspacemouse/api.py,
types.py): `pyspacemouse.open(device=None)` returns a device object with `read()` and
`close()` (1.x returns None when no device is found, 2.x raises RuntimeError); `read()` returns a
state with `t, x, y, z, roll, pitch, yaw` (floats in [-1, 1]) and `buttons` (list of 0/1).
"""

from __future__ import annotations

import time

import numpy as np

from roboscope_gym.config import ARM_NAMES, DEFAULT, TeleopConfig
from roboscope_gym.rcm.action import ACTION_DIM, TOOL_DOF
from roboscope_gym.teleop.device import DeviceInput, DeviceUnavailable, InputDevice, ToolView, dead_zone

MISSING_MESSAGE = (
    "the 3Dconnexion SpaceMouse needs `pip install roboscope-gym[spacemouse]` (pyspacemouse) and the "
    "hidapi library (Debian/Ubuntu: `apt install libhidapi-dev`); the keyboard works without it"
)


def spacemouse_to_action(state, tool: str = "left", cfg: TeleopConfig = DEFAULT.teleop) -> np.ndarray:
    """The (10,) action from a pyspacemouse state (x, y, z, yaw in [-1, 1]; buttons), driving the
    `tool` ("left" or "right"); the other tool's five entries are zero."""
    if tool not in ARM_NAMES:
        raise ValueError(f"tool must be one of {ARM_NAMES}, got {tool!r}")
    dz = cfg.spacemouse_dead_zone
    buttons = list(getattr(state, "buttons", None) or [])
    b0 = 1.0 if len(buttons) > 0 and buttons[0] else 0.0
    b1 = 1.0 if len(buttons) > 1 and buttons[1] else 0.0
    a = np.zeros(ACTION_DIM)
    k = TOOL_DOF * ARM_NAMES.index(tool)
    a[k: k + TOOL_DOF] = (
        -dead_zone(state.z, dz),
        dead_zone(state.x, dz),
        dead_zone(state.y, dz),
        cfg.spacemouse_roll_sign * dead_zone(state.yaw, dz),
        b0 - b1,
    )
    return np.clip(a, -1.0, 1.0)


class SpaceMouseDevice(InputDevice):
    """One SpaceMouse driving `tool`; `device`: pyspacemouse's device name (None: the first found)."""

    name = "spacemouse"

    def __init__(self, tool: str = "left", device: str | None = None, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        if tool not in ARM_NAMES:
            raise ValueError(f"tool must be one of {ARM_NAMES}, got {tool!r}")
        self.tool, self.device, self.cfg = tool, device, cfg
        self._dev = None
        self._last = np.zeros(ACTION_DIM)
        self._event_time = 0.0

    def open(self) -> None:
        try:
            # deferred: pyspacemouse is optional (the spacemouse extra): without it this device is a clear error
            import pyspacemouse
        except Exception as e:  # noqa: BLE001 - ImportError, or easyhid failing to load hidapi (OSError, AttributeError)
            raise DeviceUnavailable(f"{MISSING_MESSAGE} ({type(e).__name__}: {e})") from None
        try:
            dev = pyspacemouse.open(device=self.device) if self.device else pyspacemouse.open()
        except Exception as e:  # noqa: BLE001 - any failure of the library's open is shown to the user
            dev, err = None, f"{type(e).__name__}: {e}"
        else:
            err = "pyspacemouse.open() found none"
        if not dev:
            raise DeviceUnavailable(
                f"no SpaceMouse found ({err}). Plug it in and check it can be read (Linux: a udev rule "
                "giving your user access to /dev/hidraw*), or use `--device keyboard`"
            )
        self._dev = dev
        self.reset()

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        if self._dev is None:
            raise RuntimeError("SpaceMouseDevice.poll before open(); use `with device:` or call open()")
        state = self._dev.read()
        now = time.perf_counter()
        action = spacemouse_to_action(state, self.tool, self.cfg)
        if not np.array_equal(action, self._last):
            self._event_time, self._last = now, action
        return DeviceInput(action, now, self._event_time)

    def reset(self) -> None:
        self._last = np.zeros(ACTION_DIM)

    def close(self) -> None:
        if self._dev is not None:
            try:
                self._dev.close()
            finally:
                self._dev = None
