"""The keyboard: the system paper's Table I, read from a pygame window or from a terminal.

| tool tip movement         | left tool     | right tool    | action index (left / right) |
|---------------------------|---------------|---------------|-----------------------------|
| in / out                  | W / S         | I / K         | 0 / 5                       |
| left / right              | A / D         | J / L         | 1 / 6 (D, L = +right)       |
| up / down                 | Q / E         | U / O         | 2 / 7 (Q, U = +up)          |
| rotate CW / CCW           | C / X         | M / N         | 3 / 8 (C, M = +CW)          |
| grasp / release           | R / F         | Y / H         | 4 / 9 (R, Y = +close)       |
| speed increase / decrease | LCtrl / LAlt  | RCtrl / RAlt  | `speed_steps` of that tool  |

Holding a motion key moves at rate +-1, releasing stops; both keys of a pair held cancel (0). The
speed keys are edges: one step per press, however long it is held, of their own tool's speed
(Table I gives each tool its own pair). In the window, the speed sliders at the bottom set a tool's
speed with the mouse (click or drag), as the paper's on-screen slider. Episode control as in LeRobot's
recorder: Right arrow = NEXT, Left arrow = RERECORD; Esc = END (the attempt ends and is saved; Esc again
between attempts ends the session, as the remote console's Esc ends an attempt), closing the window = STOP.

Keys are named by their label (pygame key codes follow the keyboard layout), lower case:
"w", ..., "lctrl", "lalt", "rctrl", "ralt", "right", "left", "escape".

Backends:
- `PygameKeyboard` ("keyboard"): key-down / key-up events of a pygame window. **The keyboard
  pumps the pygame events** (`pygame.event.get`, once per `poll`, i.e. once per control tick) and
  windows only draw: while the keyboard is open it claims the event queue
  (`window.claim_events`). Pass the on-site window as `window=`; without one the keyboard opens a
  `OnsiteWindow` of its own (`keyboard.window`, which the loop may draw on). Another
  `OnsiteWindow` opened beside it shares the same pygame display. Call `poll` and
  `OnsiteWindow.show` from the thread that opened the window.
- `TerminalKeyboard` ("terminal"): stdin in cbreak mode, for machines with no window. A terminal
  sends characters, not key-up events, and cannot see Ctrl or Alt alone: see its docstring.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import select
import sys
import time
from collections.abc import Iterable, Mapping

import numpy as np

from roboscope_gym.config import DEFAULT, TeleopConfig
from roboscope_gym.rcm.action import ACTION_DIM
from roboscope_gym.teleop.device import END, NEXT, RERECORD, STOP, DeviceInput, DeviceUnavailable, InputDevice, ToolView

#: Table I: (movement, (left +, left -), (right +, right -)); the + key of each pair first
TABLE_I: tuple[tuple[str, tuple[str, str], tuple[str, str]], ...] = (
    ("in / out", ("w", "s"), ("i", "k")),
    ("right / left", ("d", "a"), ("l", "j")),
    ("up / down", ("q", "e"), ("u", "o")),
    ("rotate CW / CCW", ("c", "x"), ("m", "n")),
    ("grasp / release", ("r", "f"), ("y", "h")),
)
#: motion key -> (action index, sign)
MOTION_KEYS: dict[str, tuple[int, float]] = {}
for _dof, (_, _left, _right) in enumerate(TABLE_I):
    for _tool, (_plus, _minus) in enumerate((_left, _right)):
        MOTION_KEYS[_plus] = (5 * _tool + _dof, 1.0)
        MOTION_KEYS[_minus] = (5 * _tool + _dof, -1.0)
#: speed keys (Table I's last row): key -> (left step, right step)
SPEED_KEYS: dict[str, tuple[int, int]] = {"lctrl": (1, 0), "lalt": (-1, 0), "rctrl": (0, 1), "ralt": (0, -1)}
#: the terminal's substitutes for the speed keys (a terminal cannot see Ctrl or Alt alone): both
#: tools with + (or =) and -, the left tool alone with [ and ], the right tool alone with { and }
TERMINAL_SPEED_KEYS: dict[str, tuple[int, int]] = {"+": (1, 1), "=": (1, 1), "-": (-1, -1), "]": (1, 0), "[": (-1, 0),
                                                   "}": (0, 1), "{": (0, -1)}
#: episode control, as LeRobot's recorder; F5 / F6 / F7 switch the learned assistance's mode and
#: authority in an assisted session (`policies.assist.AssistedDevice`; ignored otherwise)
EVENT_KEYS: dict[str, str] = {"right": NEXT, "left": RERECORD, "escape": END, "f5": "assist_mode",
                              "f6": "authority_down", "f7": "authority_up"}

KEY_HELP = (
    "left tool: W/S in/out  A/D left/right  Q/E up/down  C/X roll CW/CCW  R/F grasp/release  LCtrl/LAlt speed +/-",
    "right tool: I/K in/out  J/L left/right  U/O up/down  M/N roll CW/CCW  Y/H grasp/release  RCtrl/RAlt speed +/-",
    "Right arrow: next episode   Left arrow: re-record   Esc: end attempt (again: end session)",
)
TERMINAL_HELP = (
    KEY_HELP[0].replace("LCtrl/LAlt speed +/-", "]/[ speed +/-"),
    KEY_HELP[1].replace("RCtrl/RAlt speed +/-", "}/{ speed +/-"),
    "+/- both tools' speed   " + KEY_HELP[2],
    "terminal: a key counts as held while its auto-repeat keeps coming; one key at a time",
)


def keys_to_action(held: Iterable[str]) -> np.ndarray:
    """The (10,) action for the set of held keys: +-1 on each held key's index, pairs cancel.
    Keys that are not motion keys are ignored."""
    a = np.zeros(ACTION_DIM)
    for k in held:
        b = MOTION_KEYS.get(k)
        if b is not None:
            a[b[0]] += b[1]
    return a


class KeyboardState:
    """Key-down / key-up events (perf_counter times, s) -> `DeviceInput`, the backends' shared core.

    A key-down of a key already down (OS auto-repeat) is ignored, so speed and episode keys count
    once per press. `take` returns the input and clears the speed steps and events it reported.
    """

    def __init__(self, speed_keys: Mapping[str, tuple[int, int]] = SPEED_KEYS) -> None:
        self.speed_keys = dict(speed_keys)
        self.down: set[str] = set()
        self.speed_steps = [0, 0]
        self.speed_set: list[float | None] = [None, None]
        self.events: list[str] = []
        self.event_time = 0.0  # s, newest key event that changed the action
        self.sample_time = 0.0  # s, last event pump

    def key_down(self, key: str, t: float) -> None:
        if key in self.down:
            return
        self.down.add(key)
        if key in MOTION_KEYS:
            self.event_time = t
        elif key in self.speed_keys:
            left, right = self.speed_keys[key]
            self.speed_steps[0] += left
            self.speed_steps[1] += right
        elif key in EVENT_KEYS:
            self.events.append(EVENT_KEYS[key])

    def key_up(self, key: str, t: float) -> None:
        if key not in self.down:
            return
        self.down.discard(key)
        if key in MOTION_KEYS:
            self.event_time = t

    def release_all(self, t: float) -> None:
        """Every key up (the window lost focus: its key-up events will never come)."""
        for k in list(self.down):
            self.key_up(k, t)

    def add_event(self, event: str) -> None:
        self.events.append(event)

    def set_speed(self, tool: int, value: float) -> None:
        """A speed chosen outright for `tool` (the on-screen slider); the newest one counts."""
        self.speed_set[tool] = float(value)

    def pump(self, t: float) -> None:
        """Record that the OS events were read at `t` (the watchdog's sample time)."""
        self.sample_time = t

    def take(self) -> DeviceInput:
        out = DeviceInput(
            action=keys_to_action(self.down),
            sample_time=self.sample_time,
            event_time=self.event_time,
            speed_steps=(self.speed_steps[0], self.speed_steps[1]),
            speed_set=(self.speed_set[0], self.speed_set[1]),
            events=tuple(self.events),
        )
        self.speed_steps = [0, 0]
        self.speed_set = [None, None]
        self.events.clear()
        return out

    def reset(self) -> None:
        self.down.clear()
        self.speed_steps = [0, 0]
        self.speed_set = [None, None]
        self.events.clear()


# ---------------------------------------------------------------------------------------------
# pygame window
# ---------------------------------------------------------------------------------------------


def pygame_key_names() -> dict[int, str]:
    """pygame key code -> the key names above (letters of Table I, Ctrl / Alt, arrows, Esc)."""
    import pygame  # deferred: pygame (~0.5 s), for the window's keyboard only: the terminal's needs none

    names = {getattr(pygame, f"K_{k}"): k for k in MOTION_KEYS}
    names.update(
        {
            pygame.K_LCTRL: "lctrl",
            pygame.K_LALT: "lalt",
            pygame.K_RCTRL: "rctrl",
            pygame.K_RALT: "ralt",
            pygame.K_RIGHT: "right",
            pygame.K_LEFT: "left",
            pygame.K_ESCAPE: "escape",
            pygame.K_F5: "f5",
            pygame.K_F6: "f6",
            pygame.K_F7: "f7",
        }
    )
    return names


class PygameKeyboard(InputDevice):
    """Table I from a pygame window's KEYDOWN / KEYUP events. This object pumps the events.

    `window`: the `OnsiteWindow` to read keys from (it must have focus); None opens one of its own,
    exposed as `self.window`. Event times are the pump's time (pygame events carry none): a key is
    seen at most one control tick (8 ms at 125 Hz) after it was pressed.
    """

    name = "keyboard"

    def __init__(self, window=None, size: tuple[int, int] = (960, 720)) -> None:
        self.window = window
        self.size = size
        self.state = KeyboardState()
        self._owns_window = False
        self._names: dict[int, str] = {}
        self._opened = False

    def open(self) -> None:
        # deferred: the on-site window (with pygame ~0.5 s), for the window's keyboard only: the terminal's needs none
        from roboscope_gym.teleop.window import DisplayUnavailable, OnsiteWindow, claim_events

        if self.window is None:
            self.window = OnsiteWindow(size=self.size)
            self._owns_window = True
        try:
            self.window.open()
        except DisplayUnavailable as e:
            if self._owns_window:
                self.window = None
                self._owns_window = False
            raise DeviceUnavailable(
                f"the keyboard reads keys from a pygame window, and none can be opened: {e}. "
                "On a machine with no display use `--device terminal` (keys typed in the terminal)."
            ) from None
        import pygame  # deferred: pygame, as in pygame_key_names

        self._pygame = pygame
        self._names = pygame_key_names()
        self._focus_lost = {pygame.WINDOWFOCUSLOST}  # pygame >= 2.0.1
        self._quit = {pygame.QUIT, pygame.WINDOWCLOSE}
        self._mouse = {pygame.MOUSEBUTTONDOWN, pygame.MOUSEMOTION, pygame.MOUSEBUTTONUP}
        if not self._opened:
            claim_events()  # the keyboard pumps; windows only draw
        self._opened = True
        self.state.reset()
        self.state.pump(time.perf_counter())

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        if not self._opened:
            raise RuntimeError("PygameKeyboard.poll before open(); use `with device:` or call open()")
        pg = self._pygame
        now = time.perf_counter()
        for ev in pg.event.get():
            if ev.type == pg.KEYDOWN:
                k = self._names.get(ev.key)
                if k is not None:
                    self.state.key_down(k, now)
            elif ev.type == pg.KEYUP:
                k = self._names.get(ev.key)
                if k is not None:
                    self.state.key_up(k, now)
            elif ev.type in self._focus_lost:
                self.state.release_all(now)
            elif ev.type in self._quit:
                self.state.add_event(STOP)
                self.window.quit_requested = True
            elif ev.type in self._mouse:
                self.window.handle_event(ev)  # the window's speed sliders
        for tool, value in self.window.take_speed_requests():
            self.state.set_speed(tool, value)
        self.state.pump(now)
        return self.state.take()

    def reset(self) -> None:
        self.state.reset()

    def close(self) -> None:
        if self._opened:
            from roboscope_gym.teleop.window import release_events  # deferred: the on-site window, as in open

            release_events()  # windows read the events again
        if self._owns_window and self.window is not None:
            self.window.close()
            self.window = None
            self._owns_window = False
        self._opened = False


# ---------------------------------------------------------------------------------------------
# terminal
# ---------------------------------------------------------------------------------------------


class TerminalHold:
    """Hold emulation for a terminal, fed (key, time) pairs (perf_counter, s).

    A terminal gives no key-up events. A held key sends its character once, then, after the OS
    auto-repeat delay, again at the repeat rate. So a key counts as held until `first` seconds
    after its first character and then until `repeat` seconds after its latest repeat; when no
    repeat comes in time it counts as released (at the moment its hold ran out).
    """

    def __init__(self, first: float = DEFAULT.teleop.terminal_hold_first,
                 repeat: float = DEFAULT.teleop.terminal_hold_repeat) -> None:
        if not 0.0 < repeat <= first:
            raise ValueError(f"need 0 < repeat <= first hold time (s), got first={first}, repeat={repeat}")
        self.first, self.repeat = first, repeat
        self.deadline: dict[str, float] = {}

    def feed(self, key: str, t: float) -> bool:
        """A character at `t`; True when it is a new press, False when it is a repeat."""
        d = self.deadline.get(key)
        if d is not None and t <= d:
            self.deadline[key] = t + self.repeat
            return False
        self.deadline[key] = t + self.first
        return True

    def expire(self, now: float) -> list[tuple[str, float]]:
        """The keys whose hold ran out by `now`, with the time it ran out (oldest first)."""
        gone = sorted(((d, k) for k, d in self.deadline.items() if d < now))
        for _, k in gone:
            del self.deadline[k]
        return [(k, d) for d, k in gone]

    def held(self) -> set[str]:
        return set(self.deadline)

    def reset(self) -> None:
        self.deadline.clear()


def decode_terminal(text: str) -> list[str]:
    """Characters read from a terminal -> key names: letters lower-cased, ESC [ C / ESC O C =
    "right", ESC [ D = "left", a lone ESC = "escape"; other escape sequences (up / down arrows,
    function keys) and control characters are dropped."""
    out: list[str] = []
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\x1b":
            if i + 1 < n and text[i + 1] in "[O":
                j = i + 2
                while j < n and not ("\x40" <= text[j] <= "\x7e"):  # parameters up to the final byte
                    j += 1
                final = text[j] if j < n else ""
                if j == i + 2 and final == "C":
                    out.append("right")
                elif j == i + 2 and final == "D":
                    out.append("left")
                i = j + 1
                continue
            out.append("escape")
            i += 1
            continue
        if ch.isprintable():
            out.append(ch.lower())
        i += 1
    return out


class TerminalKeys:
    """Terminal characters with times -> `DeviceInput`: `TerminalHold` turns them into key-down /
    key-up events of a `KeyboardState` with the terminal's speed keys ('+' or '=' up, '-' down)."""

    def __init__(self, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        self.hold = TerminalHold(cfg.terminal_hold_first, cfg.terminal_hold_repeat)
        self.state = KeyboardState(TERMINAL_SPEED_KEYS)

    def feed(self, key: str, t: float) -> None:
        if self.hold.feed(key, t):
            self.state.key_up(key, t)  # a new press of a key whose hold had not been expired yet
            self.state.key_down(key, t)

    def update(self, now: float) -> DeviceInput:
        """Expire holds at `now` and report (call once per tick, after feeding what was read)."""
        for k, t in self.hold.expire(now):
            self.state.key_up(k, t)
        self.state.pump(now)
        return self.state.take()

    def reset(self) -> None:
        self.hold.reset()
        self.state.reset()


class TerminalKeyboard(InputDevice):
    """Table I typed into the terminal (stdin in cbreak mode, read with a non-blocking select).

    Terminals differ from a window in three ways:
    - no key-up events: a key counts as held while its auto-repeat keeps coming (`TerminalHold`;
      `TeleopConfig.terminal_hold_first` = 0.6 s before the first repeat, `terminal_hold_repeat` =
      0.12 s between repeats). A tap therefore moves for up to 0.6 s.
    - the OS repeats only the last key pressed, so only one motion key can be held at a time.
    - Ctrl and Alt alone send nothing: the speed keys are '+' (or '=') and '-'.
    Arrows and Esc work (Right = next, Left = re-record, Esc = end the attempt; again: the session).
    Ctrl-C still interrupts (cbreak keeps signals). The terminal settings are restored on `close`, on
    leaving a `with` block by an exception, and at interpreter exit.
    """

    name = "terminal"

    def __init__(self, stream=None, cfg: TeleopConfig = DEFAULT.teleop) -> None:
        self.stream = stream
        self.keys = TerminalKeys(cfg)
        self._fd: int | None = None
        self._saved: list | None = None  # the terminal's attributes (termios) before cbreak

    def open(self) -> None:
        stream = sys.stdin if self.stream is None else self.stream
        try:
            fd = stream if isinstance(stream, int) else stream.fileno()
        except (AttributeError, OSError, ValueError):
            fd = None
        if fd is None or not os.isatty(fd):
            raise DeviceUnavailable(
                "the terminal keyboard needs stdin to be an interactive terminal (a TTY); it is "
                "piped or redirected here. Run `roboscope` in a terminal, or use `--device keyboard` "
                "(a pygame window) where there is a display."
            )
        try:
            # deferred: POSIX only (no termios on Windows), for the terminal's keyboard only
            import termios
            import tty
        except ImportError:
            raise DeviceUnavailable(
                "the terminal keyboard needs a POSIX terminal (termios); on Windows use `--device keyboard`"
            ) from None
        self._termios = termios
        self._saved = termios.tcgetattr(fd)
        self._fd = fd
        tty.setcbreak(fd)  # no echo, no line buffering; Ctrl-C still raises KeyboardInterrupt
        atexit.register(self._restore)
        self.keys.reset()
        self.keys.state.pump(time.perf_counter())

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        if self._fd is None:
            raise RuntimeError("TerminalKeyboard.poll before open(); use `with device:` or call open()")
        now = time.perf_counter()
        while select.select([self._fd], [], [], 0.0)[0]:
            data = os.read(self._fd, 1024)
            if not data:
                break
            for k in decode_terminal(data.decode("utf-8", errors="ignore")):
                self.keys.feed(k, now)
        return self.keys.update(now)

    def reset(self) -> None:
        self.keys.reset()

    def _restore(self) -> None:
        if self._fd is not None and self._saved is not None:
            with contextlib.suppress(OSError, self._termios.error):
                self._termios.tcsetattr(self._fd, self._termios.TCSADRAIN, self._saved)
        self._fd = None
        self._saved = None

    def close(self) -> None:
        self._restore()
        atexit.unregister(self._restore)
