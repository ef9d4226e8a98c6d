"""3D Systems Touch haptic devices through OpenHaptics (pyOpenHaptics, extra `touch`).

The system paper (Teleoperation Controllers): "the motion of the stylus was mapped to control the
tool tip's movement within the world frame. A dead zone was introduced for both linear and
rotational motions [...] Commands are only transmitted when the stylus moves beyond a defined
threshold [...] Within the dead zone, the stylus buttons allow the user to control the laparoscopic
tool's grasp and rotation functions. Pressing both buttons simultaneously temporarily halts command
transmission, putting the stylus in a free state."

How this module reads that (rate control about an anchor):
- The anchor is the stylus pose (position, roll) when the device starts and whenever the free state
  (both buttons) is released. Displacement from the anchor, mapped to the box frame, is the tip
  velocity: nothing within `touch_dead_zone` (5 mm); beyond it the rate grows by
  `touch_rate_gain` per metre past the dead zone and saturates at 1, along the displacement
  direction; it is projected on the tool's in / right / up basis for action[0:3].
- Grasp and rotation work **only inside the linear dead zone** (the stylus held at its centre, not
  translating): button 1 (front) held = grasp (close, +1), button 2 (rear) held = release (open,
  -1); stylus roll relative to the anchor, beyond `touch_roll_dead_zone` (10 deg), rolls the tool
  (rate, full 45 deg past the dead zone). Outside the dead zone only the tip moves.
- Both buttons = the free state: no command (all five zero), the stylus can be moved or turned
  freely, and the anchor is re-set where the stylus is when the buttons are let go. A single button
  counts only after `touch_chord_window` (80 ms) alone, and after the free state only once both
  were released, so entering or leaving it does not nudge the jaws.

Frames: OpenHaptics' device frame has its origin at the workspace centre, x to the user's right,
y up, z toward the user (mm). The Touch stands in front of the trainee facing the box, so the box
frame (x right, y away from the trainee, z up) is box = R @ device with
R = [[1, 0, 0], [0, 0, -1], [0, 1, 0]] (box x = dev x, box y = -dev z, box z = dev y).

Force feedback: the tool's contact force (world frame, N) is rendered on the stylus in the same
direction (the tissue pushes the tool back, the stylus pushes the hand back, toward the anchor,
which lowers the rate): device force = R^T (scale * force), clamped in magnitude to
`touch_force_limit` (0.88 N, the Touch's continuous force) and never above `touch_force_peak`.

pyOpenHaptics API relied on (mikelitu/pyOpenHaptics 1.0.1, pyOpenHaptics/hd.py, hd_callback.py,
hd_define.py): `hd.init_device(name) -> handle`, `hd.make_current_device(h)`, `hd.enable_force()`,
`hd.start_scheduler()`, `hd.stop_scheduler()`, `hd.close_device(h)`, `hd.begin_frame(h)`,
`hd.end_frame(h)`, `hd.get_transform()` (4x4 column-major, translation in [3][0:3], mm),
`hd.get_gimbals()` (3 gimbal angles, rad; [2] = stylus roll), `hd.get_buttons()` (bitmask:
HD_DEVICE_BUTTON_1 = 1, HD_DEVICE_BUTTON_2 = 2), `hd.set_force([fx, fy, fz])` (N, device frame),
`hd.get_error() -> bool`, and `hd_callback.hdAsyncSheduler(cfunc)` with a
`CFUNCTYPE(c_uint, POINTER(c_void_p))` servo callback returning HD_CALLBACK_CONTINUE (1). The
package's `HapticDevice` class is not used: it handles one device per process scheduler, and two
Touches need one servo callback that frames both.
"""

from __future__ import annotations

import ctypes
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from roboscope_gym.config import ARM_NAMES, DEFAULT, TeleopConfig
from roboscope_gym.kernels import wrap
from roboscope_gym.rcm.action import ACTION_DIM, TOOL_DOF, tip_basis
from roboscope_gym.teleop.device import DeviceInput, DeviceUnavailable, InputDevice, ToolView

#: box frame from the Touch's device frame (see the module docstring)
R_BOX_FROM_DEVICE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: OpenHaptics constants (hd_define.py)
HD_DEVICE_BUTTON_1, HD_DEVICE_BUTTON_2 = 1 << 0, 1 << 1
HD_CALLBACK_DONE, HD_CALLBACK_CONTINUE = 0, 1
HD_INVALID_HANDLE, HD_BAD_HANDLE = 0xFFFFFFFF, 0x0104
#: the tool basis used when the loop passes no ToolView: shaft vertical (in = down)
VERTICAL_BASIS = tip_basis(np.array([0.0, 0.0, -1.0]))

MISSING_MESSAGE = (
    "3D Systems Touch needs the OpenHaptics SDK and `pip install roboscope-gym[touch]` "
    "(pyopenhaptics); the keyboard works without it"
)


@dataclass
class TouchState:
    """One servo-loop sample of a stylus."""

    position: np.ndarray  # (3,) stylus tip, device frame, mm
    roll: float  # rad, stylus roll gimbal (OpenHaptics gimbal angle 3)
    buttons: int  # HD_CURRENT_BUTTONS bitmask
    time: float = 0.0  # perf_counter, s


@dataclass
class TouchAnchor:
    """The centre of the dead zones: stylus position (device frame, mm) and roll (rad)."""

    position: np.ndarray
    roll: float

    @staticmethod
    def at(state: TouchState) -> TouchAnchor:
        return TouchAnchor(np.array(state.position, dtype=float), float(state.roll))


def is_free(buttons: int) -> bool:
    """Both stylus buttons: the free (clutch) state."""
    return bool(buttons & HD_DEVICE_BUTTON_1) and bool(buttons & HD_DEVICE_BUTTON_2)


def touch_to_tool_command(state: TouchState, anchor: TouchAnchor, basis: np.ndarray,
                          cfg: TeleopConfig = DEFAULT.teleop) -> tuple[np.ndarray, bool]:
    """One stylus -> (the tool's 5 rates in [-1, 1], free state).

    `basis`: (3, 3), columns the tool's in / right / up unit vectors (world = box frame). See the
    module docstring for the rules: both buttons = free (zeros, True); outside the linear dead zone
    the displacement gives the tip velocity; inside it the roll and the buttons act.
    """
    cmd = np.zeros(TOOL_DOF)
    if is_free(state.buttons):
        return cmd, True
    d = R_BOX_FROM_DEVICE @ ((np.asarray(state.position, dtype=float) - anchor.position) * 1e-3)  # m, box
    r = float(np.linalg.norm(d))
    if r > cfg.touch_dead_zone:
        rate = min(1.0, cfg.touch_rate_gain * (r - cfg.touch_dead_zone))
        cmd[0:3] = np.asarray(basis, dtype=float).T @ (d * (rate / r))
    else:
        dth = wrap(float(state.roll) - anchor.roll)
        if abs(dth) > cfg.touch_roll_dead_zone:
            cmd[3] = cfg.touch_roll_sign * math.copysign(
                min(1.0, cfg.touch_roll_gain * (abs(dth) - cfg.touch_roll_dead_zone)), dth)
        cmd[4] = float(bool(state.buttons & HD_DEVICE_BUTTON_1)) - float(bool(state.buttons & HD_DEVICE_BUTTON_2))
    return np.clip(cmd, -1.0, 1.0), False


def contact_to_device_force(force_world: np.ndarray, cfg: TeleopConfig = DEFAULT.teleop) -> np.ndarray:
    """Tool contact force (3,), world frame, N -> force to render on the stylus (3,), device
    frame, N: scaled by `touch_force_scale`, magnitude clamped to the Touch's limit."""
    f = R_BOX_FROM_DEVICE.T @ (cfg.touch_force_scale * np.asarray(force_world, dtype=float))
    if not np.all(np.isfinite(f)):
        return np.zeros(3)
    limit = min(cfg.touch_force_limit, cfg.touch_force_peak)
    n = float(np.linalg.norm(f))
    return f * (limit / n) if n > limit else f


class TouchTool:
    """One stylus driving one tool: the anchor (set at the first sample and on leaving the free
    state) and the button chord filter around `touch_to_tool_command`."""

    def __init__(self, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.anchor: TouchAnchor | None = None
        self.free = False
        self._await_release = False  # after the free state: buttons count once all are up
        self._single_since: float | None = None  # time a single button went down

    def _buttons(self, state: TouchState) -> int:
        b = state.buttons & (HD_DEVICE_BUTTON_1 | HD_DEVICE_BUTTON_2)
        if is_free(b):
            self._single_since = None
            return b
        if b == 0:
            self._await_release = False
            self._single_since = None
            return 0
        if self._await_release:
            return 0
        if self._single_since is None:
            self._single_since = state.time
        return b if state.time - self._single_since >= self.cfg.touch_chord_window else 0

    def step(self, state: TouchState, basis: np.ndarray) -> tuple[np.ndarray, bool]:
        """(5 rates, free) for this sample."""
        eff = replace(state, buttons=self._buttons(state))
        free = is_free(eff.buttons)
        if self.anchor is None or (self.free and not free):
            self.anchor = TouchAnchor.at(state)
            if self.free:
                self._await_release = state.buttons != 0
                eff = replace(eff, buttons=0)
        self.free = free
        return touch_to_tool_command(eff, self.anchor, basis, self.cfg)


def _import_openhaptics():
    """(hd module, schedule function) from pyOpenHaptics, or DeviceUnavailable."""
    try:
        # deferred: pyOpenHaptics is optional (the touch extra): without it this device is a clear error
        from pyOpenHaptics import hd
    except (ImportError, OSError, AttributeError, NameError) as e:  # OSError: libHD.so not found
        raise DeviceUnavailable(f"{MISSING_MESSAGE} ({type(e).__name__}: {e})") from None
    try:
        # deferred: as above (hd_callback loads libHD.so by name)
        from pyOpenHaptics.hd_callback import hdAsyncSheduler as schedule
    except (ImportError, OSError, AttributeError) as e:
        lib = getattr(hd, "_lib_hd", None)  # hd_callback loads libHD.so by name, even on Windows
        if lib is None:
            raise DeviceUnavailable(f"{MISSING_MESSAGE} ({type(e).__name__}: {e})") from None

        def schedule(cb):
            lib.hdScheduleAsynchronous(cb, ctypes.byref(ctypes.c_void_p()), (1 << 16) - 1)
    return hd, schedule


_SERVO_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.POINTER(ctypes.c_void_p))


class TouchDevice(InputDevice):
    """One or two Touch devices, each driving one tool. `devices`: OpenHaptics device names (as
    set in Touch Setup); `tools`: the tool each drives (default left, then right).

    The OpenHaptics servo thread (1 kHz) samples the styluses and renders the forces; `poll` maps
    the newest samples with the tools' frames from the `ToolView` (vertical shafts without one).
    `sample_time` is the oldest of the devices' newest samples, so the watchdog stops both tools
    when either stylus stops reporting.
    """

    name = "touch"

    def __init__(self, devices: Sequence[str] = ("Left Device", "Right Device"),
                 tools: Sequence[str] | None = None, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        self.devices = tuple(devices)
        if not 1 <= len(self.devices) <= 2:
            raise ValueError(f"TouchDevice drives one or two tools; got {len(self.devices)} device names")
        tools = tuple(tools) if tools is not None else ARM_NAMES[: len(self.devices)]
        if len(tools) != len(self.devices) or len(set(tools)) != len(tools) or not set(tools) <= set(ARM_NAMES):
            raise ValueError(f"tools must name a distinct tool of {ARM_NAMES} per device; got {tools}")
        self.tools = tuple(ARM_NAMES.index(t) for t in tools)
        self.cfg = cfg
        self._lock = threading.Lock()
        self._tool_state = [TouchTool(cfg) for _ in self.devices]
        self._handles: list[int] = []
        self._samples: list[TouchState | None] = [None] * len(self.devices)
        self._forces = [np.zeros(3) for _ in self.devices]
        self._free = [False] * len(self.devices)
        self._last_action = np.zeros(ACTION_DIM)
        self._event_time = 0.0
        self._callback: Any = None  # the servo loop's ctypes callback, kept alive while scheduled
        self._running = False
        self._scheduler = False
        self.fault: str | None = None

    # -- the servo thread ------------------------------------------------------------------------
    def _servo(self, _user_data) -> int:
        hd = self._hd
        try:
            for i, h in enumerate(self._handles):
                hd.make_current_device(h)
                hd.begin_frame(h)
                tf = hd.get_transform()
                gimbals = hd.get_gimbals()
                buttons = int(hd.get_buttons())
                with self._lock:
                    force = self._forces[i]
                hd.set_force([float(force[0]), float(force[1]), float(force[2])])
                hd.end_frame(h)
                s = TouchState(np.array([tf[3][0], tf[3][1], tf[3][2]], dtype=float), float(gimbals[2]),
                               buttons, time.perf_counter())
                with self._lock:
                    self._samples[i] = s
            if hd.get_error():
                self.fault = "OpenHaptics reported an error in the servo loop"
                return HD_CALLBACK_DONE
        except Exception as e:  # noqa: BLE001 - an exception must not cross the C callback
            self.fault = f"{type(e).__name__}: {e}"
            return HD_CALLBACK_DONE
        return HD_CALLBACK_CONTINUE if self._running else HD_CALLBACK_DONE

    # -- InputDevice -----------------------------------------------------------------------------
    def open(self) -> None:
        hd, schedule = _import_openhaptics()
        self._hd = hd
        try:
            for name in self.devices:
                try:
                    h = hd.init_device(name)
                except Exception as e:  # noqa: BLE001 - the library's error, shown as DeviceUnavailable
                    raise DeviceUnavailable(
                        f"Touch {name!r} could not be initialised ({type(e).__name__}: {e}); check the "
                        "Touch driver and Touch Setup"
                    ) from None
                if h is None or h in (HD_INVALID_HANDLE, HD_BAD_HANDLE):
                    raise DeviceUnavailable(
                        f"Touch {name!r} not found: check it is connected and named so in Touch Setup "
                        f"(names given: {list(self.devices)})"
                    )
                self._handles.append(h)
                hd.make_current_device(h)
                hd.enable_force()
            hd.start_scheduler()
            self._scheduler = True
            self._running = True
            self._callback = _SERVO_CALLBACK(self._servo)  # kept alive: the scheduler holds a C pointer
            schedule(self._callback)
        except BaseException:
            self.close()
            raise
        self.reset()

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        with self._lock:
            samples = list(self._samples)
        action = np.zeros(ACTION_DIM)
        free = [False, False]
        times = []
        for i, (s, tool) in enumerate(zip(samples, self.tools, strict=True)):
            if s is None:
                times.append(0.0)
                continue
            times.append(s.time)
            basis = view.basis[tool] if view is not None else VERTICAL_BASIS
            cmd, f = self._tool_state[i].step(s, basis)
            action[TOOL_DOF * tool: TOOL_DOF * (tool + 1)] = cmd
            free[tool] = f
            self._free[i] = f
        sample_time = min(times) if times else 0.0
        if not np.array_equal(action, self._last_action):
            self._event_time = max(times) if times else sample_time
            self._last_action = action.copy()
        return DeviceInput(action, sample_time, self._event_time, clutch=(free[0], free[1]))

    def feedback(self, forces: np.ndarray) -> None:
        forces = np.asarray(forces, dtype=float).reshape(2, 3)
        with self._lock:
            for i, tool in enumerate(self.tools):
                free = self._free[i]
                self._forces[i] = np.zeros(3) if free else contact_to_device_force(forces[tool], self.cfg)

    def reset(self) -> None:
        for t in self._tool_state:
            t.reset()
        with self._lock:
            self._forces = [np.zeros(3) for _ in self.devices]
        self._free = [False] * len(self.devices)

    def close(self) -> None:
        if not self._handles and not self._scheduler:
            return
        with self._lock:
            self._forces = [np.zeros(3) for _ in self.devices]
        self._running = False
        hd = self._hd
        try:
            if self._scheduler:
                hd.stop_scheduler()
                self._scheduler = False
        finally:
            for h in self._handles:
                hd.close_device(h)
            self._handles = []
            self._callback = None
