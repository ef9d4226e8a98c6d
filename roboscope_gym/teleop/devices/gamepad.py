"""A gamepad through pygame's joystick module. The layout mirrors the two hands:

| control                         | left tool              | right tool             |
|---------------------------------|------------------------|------------------------|
| stick x / y                     | left stick: right / up | right stick: right / up|
| in (analog) / out (full rate)   | LT / LB                | RT / RB                |
| roll CW / CCW                   | d-pad right / left     | B / X                  |
| grasp / release                 | d-pad up / down        | Y / A                  |

Speed: R3 (right stick click) +1, L3 (left stick click) -1, one step per press, both tools. Episode control:
Start = NEXT, Back = RERECORD, Guide = END (as Esc: the attempt ends; again between attempts, the
session). Stick up is "up" (the stick's y axis is inverted);
sticks have a radial dead zone (`TeleopConfig.gamepad_stick_dead_zone`) and are rescaled so the
rate starts from 0 at its edge; analog triggers rest at -1 and are mapped to [0, 1] with their own
dead zone.

Axis and button indices differ between drivers: the defaults (`GamepadLayout`) are an Xbox 360
pad under Linux's xpad driver, in evdev order (axes: LX 0, LY 1, LT 2, RX 3, RY 4, RT 5; buttons:
A 0, B 1, X 2, Y 3, LB 4, RB 5, Back 6, Start 7, Guide 8, L3 9, R3 10; d-pad = hat 0). Pass another
layout for other pads or systems (`python -m pygame.examples.joystick` shows the indices). Missing
axes read as rest, missing buttons as up.

The device calls `pygame.event.pump()` (which reads joystick state without taking events from
the queue, so it coexists with the window) and needs pygame's display initialised: the on-site
window does that; without one set SDL_VIDEODRIVER=dummy.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from roboscope_gym.config import DEFAULT, TeleopConfig
from roboscope_gym.rcm.action import ACTION_DIM
from roboscope_gym.teleop.device import END, NEXT, RERECORD, DeviceInput, DeviceUnavailable, InputDevice, ToolView
from roboscope_gym.teleop.device import dead_zone as rescale  # the parameters below are called dead_zone

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


@dataclass(frozen=True)
class GamepadLayout:
    """Axis, button and hat indices (default: Xbox 360 pad, Linux xpad driver)."""

    left_x: int = 0
    left_y: int = 1
    left_trigger: int = 2
    right_x: int = 3
    right_y: int = 4
    right_trigger: int = 5
    a: int = 0
    b: int = 1
    x: int = 2
    y: int = 3
    lb: int = 4
    rb: int = 5
    back: int = 6
    start: int = 7
    guide: int = 8
    l3: int = 9
    r3: int = 10
    hat: int = 0


XBOX_LINUX = GamepadLayout()


def _axis(axes: Sequence[float], i: int, rest: float = 0.0) -> float:
    return float(axes[i]) if 0 <= i < len(axes) else rest


def _button(buttons: Sequence[int], i: int) -> float:
    return 1.0 if 0 <= i < len(buttons) and buttons[i] else 0.0


def stick(x: float, y: float, dead_zone: float) -> tuple[float, float]:
    """A stick (pygame: y down) -> (right, up) rates: radial dead zone, rescaled, clipped to the
    unit disc."""
    up = -y
    r = float(np.hypot(x, up))
    if r <= dead_zone:
        return 0.0, 0.0
    s = rescale(r, dead_zone) / r
    return x * s, up * s


def trigger(raw: float, dead_zone: float) -> float:
    """An analog trigger (rest -1, full +1) -> [0, 1] with a dead zone at the rest end."""
    return max(0.0, rescale((float(raw) + 1.0) / 2.0, dead_zone))


def gamepad_to_action(axes: Sequence[float], buttons: Sequence[int], hats: Sequence[tuple[int, int]],
                      cfg: TeleopConfig = DEFAULT.teleop, layout: GamepadLayout = XBOX_LINUX) -> np.ndarray:
    """The (10,) action from a gamepad's axes ([-1, 1]), buttons (0/1) and hats ((x, y), y up)."""
    L = layout
    a = np.zeros(ACTION_DIM)
    hx, hy = hats[L.hat] if 0 <= L.hat < len(hats) else (0, 0)
    lr, lu = stick(_axis(axes, L.left_x), _axis(axes, L.left_y), cfg.gamepad_stick_dead_zone)
    rr, ru = stick(_axis(axes, L.right_x), _axis(axes, L.right_y), cfg.gamepad_stick_dead_zone)
    lt = trigger(_axis(axes, L.left_trigger, -1.0), cfg.gamepad_trigger_dead_zone)
    rt = trigger(_axis(axes, L.right_trigger, -1.0), cfg.gamepad_trigger_dead_zone)
    a[0:5] = (lt - _button(buttons, L.lb), lr, lu, float(np.sign(hx)), float(np.sign(hy)))
    a[5:10] = (
        rt - _button(buttons, L.rb),
        rr,
        ru,
        _button(buttons, L.b) - _button(buttons, L.x),
        _button(buttons, L.y) - _button(buttons, L.a),
    )
    return np.clip(a, -1.0, 1.0)


def gamepad_edges(prev: Sequence[int], buttons: Sequence[int],
                  layout: GamepadLayout = XBOX_LINUX) -> tuple[int, tuple[str, ...]]:
    """(speed steps, episode events) from the buttons pressed since `prev` (one per press)."""
    def pressed(i: int) -> bool:
        return bool(_button(buttons, i)) and not _button(prev, i)

    steps = int(pressed(layout.r3)) - int(pressed(layout.l3))
    events = tuple(e for i, e in ((layout.start, NEXT), (layout.back, RERECORD), (layout.guide, END)) if pressed(i))
    return steps, events


class GamepadDevice(InputDevice):
    """A pygame joystick (`index`: which one) mapped by `gamepad_to_action`."""

    name = "gamepad"

    def __init__(self, index: int = 0, layout: GamepadLayout = XBOX_LINUX, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        self.index, self.layout, self.cfg = index, layout, cfg
        self._joy: Any = None  # pygame's Joystick once open
        self._prev: list[int] = []
        self._last = np.zeros(ACTION_DIM)
        self._event_time = 0.0
        self._sample_time = 0.0

    def open(self) -> None:
        import pygame  # deferred: pygame (~0.5 s), where the gamepad is opened: the other devices need none

        self._pg = pygame
        if not pygame.display.get_init():
            try:
                pygame.display.init()
            except pygame.error as e:
                raise DeviceUnavailable(
                    f"the gamepad is read through pygame's event pump, which needs a display ({e}); "
                    "open the on-site window first, or set SDL_VIDEODRIVER=dummy"
                ) from None
        pygame.joystick.init()
        n = pygame.joystick.get_count()
        if n <= self.index:
            raise DeviceUnavailable(
                f"no gamepad {self.index}: SDL sees {n} joystick(s). Plug one in (and check it shows in "
                "`python -m pygame.examples.joystick`), or use `--device keyboard`"
            )
        self._joy = pygame.joystick.Joystick(self.index)
        self._joy.init()
        self.reset()

    def _read(self) -> tuple[list[float], list[int], list[tuple[int, int]]]:
        j = self._joy
        return ([j.get_axis(i) for i in range(j.get_numaxes())],
                [j.get_button(i) for i in range(j.get_numbuttons())],
                [tuple(j.get_hat(i)) for i in range(j.get_numhats())])

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        if self._joy is None:
            raise RuntimeError("GamepadDevice.poll before open(); use `with device:` or call open()")
        pg = self._pg
        try:
            pg.event.pump()
            ok = pg.joystick.get_count() > self.index
        except pg.error:  # the display was closed under it
            ok = False
        if not ok:  # unplugged or no event pump: report nothing new, the watchdog stops
            return DeviceInput(np.zeros(ACTION_DIM), self._sample_time, self._event_time)
        now = time.perf_counter()
        axes, buttons, hats = self._read()
        action = gamepad_to_action(axes, buttons, hats, self.cfg, self.layout)
        steps, events = gamepad_edges(self._prev, buttons, self.layout)
        self._prev = buttons
        if not np.array_equal(action, self._last):
            self._event_time, self._last = now, action
        self._sample_time = now
        return DeviceInput(action, now, self._event_time, speed_steps=(steps, steps), events=events)

    def reset(self) -> None:
        # buttons held across the reset do not count as new presses
        self._prev = self._read()[1] if self._joy is not None else []
        self._last = np.zeros(ACTION_DIM)

    def close(self) -> None:
        if self._joy is not None:
            self._joy.quit()
        self._joy = None
