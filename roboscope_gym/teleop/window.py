"""The on-site window (pygame): the endoscope image scaled to the window, with a text overlay.

`OnsiteWindow.show(images, overlay)` draws the images side by side (one image fills the window,
aspect kept, letterboxed) and the overlay: each tool's speed setting, per-tool RCM error (mm), the
recent safety events coloured by level (`SafetyPanel`: warn yellow, clip orange, stop red), task
progress and metrics, episode and time; and, at the bottom, one speed slider per tool (the
paper's on-screen slider: click or drag to set that tool's speed). `show_stereo(left, right)`
draws the two eye images side by side (`stereo_side_by_side`) for a VR headset, the overlay once
per eye. `show_scorecard(images, card)` draws the end-of-episode scorecard
(`assessment.scorecard`) on a panel over the last image.

Who pumps pygame events: while a `PygameKeyboard` is open it reads the events, once per control
tick, and claims them (`claim_events`, process-wide: pygame has one display and one event queue);
every window then only draws. With any other device the window reads the events itself in `show`
and sets `quit_requested` when it is closed. Windows share pygame's one display: the display is
closed when the last open `OnsiteWindow` closes. Call `show` from the thread that opened the
window (pygame's display is not thread-safe).

Drawing is kept cheap for 25 Hz beside a 125 Hz loop: the image goes in through
`pygame.image.frombuffer` (no copy of a contiguous array) and one `pygame.transform.smoothscale`
(bilinear: the 320 x 240 image scaled 3x without nearest neighbour's blocks); the
font is loaded once and rendered text lines are cached.
"""

from __future__ import annotations

import os
import re
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from roboscope_gym.config import DEFAULT, CommandScale
from roboscope_gym.display import display_available
from roboscope_gym.safety import LEVEL_CODE, SafetyEvent
from roboscope_gym.teleop.device import DeviceUnavailable

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

WHITE, YELLOW, ORANGE, RED, GREY = (235, 235, 235), (255, 210, 60), (255, 150, 40), (255, 90, 80), (160, 160, 160)
Color = tuple[int, int, int]
#: the colour of a safety event's line, by its level
LEVEL_COLOR: dict[str, Color] = {"warn": YELLOW, "clip": ORANGE, "stop": RED}


class DisplayUnavailable(DeviceUnavailable):
    """No window can be opened (no display, or SDL has no video driver here)."""


_open_windows = 0  # OnsiteWindows open in this process (they share pygame's one display)
_event_claims = 0  # open PygameKeyboards: they read the event queue, the windows do not


def claim_events() -> None:
    """A keyboard reads pygame's events from now on; windows stop reading them."""
    global _event_claims
    _event_claims += 1


def release_events() -> None:
    global _event_claims
    _event_claims = max(0, _event_claims - 1)


def events_claimed() -> bool:
    return _event_claims > 0


def stereo_side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(H, 2W, C) uint8: the left eye's image in the left half, the right eye's in the right half
    (the side-by-side frame a VR headset or 3D monitor splits between the eyes)."""
    left, right = np.asarray(left), np.asarray(right)
    if left.shape != right.shape or left.ndim != 3:
        raise ValueError(f"stereo images must be HWC of the same shape; got {left.shape} and {right.shape}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise ValueError(f"stereo images must be uint8; got {left.dtype} and {right.dtype}")
    return np.concatenate([left, right], axis=1)


def _fmt(v) -> str:
    if isinstance(v, float | np.floating):
        return f"{float(v):.3g}"
    return str(v)


#: a task metric's name ends in its SI unit (``peak_floor_force_N``, ``path_length_m``)
_UNIT_SUFFIXES = ("_N", "_m", "_s")


def metric_text(name: str, value) -> str:
    """A task metric for a person: words for the name, the value in a unit that reads
    (``peak_floor_force_N 0.0`` -> "peak floor force 0.0 N", ``path_length_m 4.3e-07`` ->
    "path length 0.0 mm", ``coverage 0.25`` -> "coverage 25 %")."""
    unit = next((u[1:] for u in _UNIT_SUFFIXES if name.endswith(u)), "")
    words = (name[: -len(unit) - 1] if unit else name).replace("_", " ")
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f"{words} {value}"
    if not np.isfinite(v):
        return f"{words} -"
    if unit == "m":
        return f"{words} {v:.2f} m" if abs(v) >= 0.1 else f"{words} {1e3 * v:.1f} mm"
    if unit:
        return f"{words} {v:.1f} {unit}"
    if v == int(v):
        return f"{words} {int(v)}"
    if 0.0 <= v <= 1.0 and any(k in name for k in ("coverage", "fraction", "done")):
        return f"{words} {100 * v:.0f} %"
    return f"{words} {v:.3g}"


class SafetyPanel:
    """The window's list of safety events: the latest event of each (rule, tool, level), shown
    for `hold_s` after it last happened (stops for `stop_hold_s`, so none flashes by in one 40 ms
    frame), most severe first, with how often it happened in that time."""

    def __init__(self, hold_s: float = 2.0, stop_hold_s: float = 5.0) -> None:
        self.hold_s, self.stop_hold_s = hold_s, stop_hold_s
        self._seen: dict[tuple[str, str, str], list] = {}  # key -> [last time, count, message]

    def add(self, events: Iterable[SafetyEvent], now: float) -> None:
        """Events that happened at `now` (s, any clock that `lines` is given too)."""
        for e in events:
            key = (e.rule, e.arm, e.level)
            entry = self._seen.get(key)
            if entry is None or now - entry[0] > self._hold(e.level):
                self._seen[key] = [now, 1, e.message]
            else:
                entry[0], entry[1], entry[2] = now, entry[1] + 1, e.message

    def _hold(self, level: str) -> float:
        return self.stop_hold_s if level == "stop" else self.hold_s

    def lines(self, now: float) -> list[tuple[str, str]]:
        """(level, text) of the events still shown at `now`, most severe and newest first."""
        # an event "after" `now` is from another clock's run (an earlier episode): not shown
        live = [(k, v) for k, v in self._seen.items() if 0.0 <= now - v[0] <= self._hold(k[2])]
        live.sort(key=lambda kv: (-LEVEL_CODE[kv[0][2]], -kv[1][0]))
        return [(lv, _panel_line(rule, arm, lv, n, msg)) for (rule, arm, lv), (_, n, msg) in live]


#: the tip target's clip (`rcm.system`: "tip target kept inside the tilt limit"): the limit's name
_KEPT_INSIDE = re.compile(r"kept inside the (.+) limit")


def _panel_line(rule: str, arm: str, level: str, n: int, message: str) -> str:
    """A safety panel line. A key held into one of the port's limits (the tip target clipped) is
    said in the trainee's words: holding D at the start reached the tilt limit in under a second, and
    "clip reach (left) x90: tip target kept inside the tilt limit" did not say why the tool stopped."""
    times = f" x{n}" if n > 1 else ""
    m = _KEPT_INSIDE.search(message) if (rule, level) == ("reach", "clip") else None
    if m:
        return f"{arm} tool at its {m[1]} limit: it goes no further that way{times}"
    return f"{level} {rule} ({arm}){times}: {message}"


def overlay_lines(overlay: Mapping | None, max_warnings: int = 4) -> list[tuple[str, Color]]:
    """The overlay's text lines with their colours. Known keys:

    - "episode" (int), "time" (s), "status" (str): one line
    - "countdown" (str): the time left and the proficiency target (`assessment.scorecard.countdown`)
    - "speeds": (left, right) speed settings (0.1-1.0)
    - "rcm_error_mm": (left, right) RCM error, mm
    - "progress": float in [0, 1] (shown as %) or str; "metrics": mapping name -> value (in words
      and units, `metric_text`); "instruction" (str): the task's one line
    - "guidance" (str): what is next and with which tool (`Task.guidance`), in the next tool's
      colour when it names one (`markers.TOOL_NAMES`), green while it says what was just done
    - "assist" (str): shared control's blend, who moves each tool (`policies.assist.blend_text`), cyan
    - "safety": sequence of (level, text), e.g. `SafetyPanel.lines`; the first `max_warnings`
      are shown, coloured by level
    - "help": sequence of str (key help), grey
    Other keys are shown as "key: value".
    """
    if not overlay:
        return []
    o = dict(overlay)
    o.pop("captured_s", None)  # when the frame's scene was taken (the remote console's frame age)
    lines: list[tuple[str, Color]] = []
    head = []
    if "episode" in o:
        head.append(f"episode {o.pop('episode')}")
    if "time" in o:
        head.append(f"t {float(o.pop('time')):.1f} s")
    if "status" in o:
        head.append(str(o.pop("status")))
    if head:
        lines.append(("   ".join(head), WHITE))
    if "countdown" in o:
        lines.append((str(o.pop("countdown")), WHITE))
    if "speeds" in o:
        left, right = (float(v) for v in o.pop("speeds"))
        lines.append((f"speed  L {left:.1f}  R {right:.1f}", WHITE))
    if "rcm_error_mm" in o:
        e = [float(x) for x in o.pop("rcm_error_mm")]
        lines.append(("RCM error  " + "  ".join(f"{n} {x:.3f} mm" for n, x in zip(("L", "R"), e, strict=True)), WHITE))
    if "progress" in o:
        p = o.pop("progress")
        lines.append((f"progress {100 * p:.0f} %" if isinstance(p, float | int) else f"progress {p}", WHITE))
    if "instruction" in o:
        lines.append((str(o.pop("instruction")), WHITE))
    if o.get("guidance"):
        lines.append(guidance_line(str(o.pop("guidance"))))
    o.pop("guidance", None)
    metrics = o.pop("metrics", None) or {}
    if metrics:
        lines.append(("   ".join(metric_text(k, v) for k, v in metrics.items()), WHITE))
    if o.get("assist"):
        lines.append((str(o.pop("assist")), ASSIST_COLOR))
    o.pop("assist", None)
    safety = list(o.pop("safety", None) or [])
    help_lines = list(o.pop("help", None) or [])
    for k, v in o.items():
        lines.append((f"{k}: {_fmt(v)}", WHITE))
    for level, text in safety[: max(0, max_warnings)]:
        lines.append((f"! {text}", LEVEL_COLOR.get(level, YELLOW)))
    lines.extend((h, GREY) for h in help_lines)
    return lines


#: the tools' colours in the window (`roboscope_gym.model.markers.TOOL_RGB`, 0-255): the guidance line
#: names a tool in its markers' colour
TOOL_COLOR: dict[str, Color] = {"LEFT": (70, 160, 255), "RIGHT": (255, 217, 26)}
DONE_COLOR: Color = (80, 255, 110)
#: shared control's blend line (`overlay_lines`' "assist")
ASSIST_COLOR: Color = (110, 230, 255)


def guidance_line(text: str) -> tuple[str, Color]:
    """The task's guidance in green while it says what was just done ("...touched!"), else in the
    colour of the tool it names first, the one to act now ("lift ... with the RIGHT tool (yellow),
    hand it to the LEFT tool": yellow)."""
    if "!" in text:
        return text, DONE_COLOR
    named = [(text.find(f"the {n} tool"), n) for n in TOOL_COLOR if f"the {n} tool" in text]
    return text, TOOL_COLOR[min(named)[1]] if named else WHITE


def fit_rect(src: tuple[int, int], dst: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """(x, y, w, h) of an image of size `src` (w, h) scaled to fit `dst` (x, y, w, h), aspect
    kept, centred."""
    sw, sh = src
    x, y, w, h = dst
    s = min(w / sw, h / sh)
    tw, th = max(1, round(sw * s)), max(1, round(sh * s))
    return x + (w - tw) // 2, y + (h - th) // 2, tw, th


class QuestionnaireForm:
    """The state of a questionnaire answered with keys (the window's form; no pygame here): the
    items (plain data: id, text, low, high, step and the ends' words), the answers so far (None:
    not answered), the item in focus and the last message. `key(name)` takes one key ("up",
    "down", "left", "right", "enter", "escape" or a digit) and returns "done" (every item
    answered, Enter on the last), "skipped" (Esc twice in a row) or None (go on). One Esc only asks:
    the form opens right after the Esc that ended the session, and a trainee's next Esc, by habit,
    would have thrown the questionnaire away."""

    def __init__(self, form: Mapping) -> None:
        self.title = str(form.get("title", "Questionnaire"))
        self.instructions = str(form.get("instructions", ""))
        self.items = [dict(i) for i in form["items"]]
        if not self.items:
            raise ValueError("a questionnaire form needs items")
        self.answers: list[int | None] = [None] * len(self.items)
        self.focus = 0
        self.message = ""
        self._escaped = False  # the last key was Esc: another one skips

    def _middle(self, item: Mapping) -> int:
        lo, hi, st = int(item["low"]), int(item["high"]), int(item["step"])
        return lo + ((hi - lo) // st // 2) * st

    def key(self, name: str) -> str | None:
        item = self.items[self.focus]
        lo, hi, st = int(item["low"]), int(item["high"]), int(item["step"])
        self.message = ""
        if name == "escape":
            if self._escaped:
                return "skipped"
            self._escaped = True
            self.message = "Esc again to skip this questionnaire (any other key: go on answering)"
            return None
        self._escaped = False
        if name == "up":
            self.focus = max(0, self.focus - 1)
        elif name in ("down", "tab"):
            self.focus = min(len(self.items) - 1, self.focus + 1)
        elif name in ("left", "right"):
            v = self.answers[self.focus]
            v = self._middle(item) if v is None else v + (st if name == "right" else -st)
            self.answers[self.focus] = min(hi, max(lo, v))
        elif len(name) == 1 and name.isdigit():
            d = int(name)
            # a 1-5 scale: the digit is the answer; a 0-100 scale: the digit is the tens (0 .. 90)
            v = d if st == 1 and hi < 10 else 10 * d
            if lo <= v <= hi and (v - lo) % st == 0:
                self.answers[self.focus] = v
                if st == 1 and self.focus < len(self.items) - 1:
                    self.focus += 1  # a Likert item answered with its digit: on to the next
            else:
                self.message = f"{name} is not on this scale: {lo} to {hi}"
        elif name == "enter":
            if self.answers[self.focus] is None:
                self.message = f"item {self.focus + 1} is not answered yet (or Esc twice to skip the questionnaire)"
                return None
            missing = [k for k, a in enumerate(self.answers) if a is None]
            if not missing:
                return "done"
            after = [k for k in missing if k > self.focus]
            self.focus = after[0] if after else missing[0]
        return None

    def result(self) -> dict[str, int]:
        return {str(i["id"]): int(a) for i, a in zip(self.items, self.answers, strict=True) if a is not None}


#: pygame key names -> the form's keys
_FORM_KEYS = {"up": "up", "down": "down", "left": "left", "right": "right", "return": "enter", "enter": "enter",
              "escape": "escape", "tab": "tab"}


class OnsiteWindow:
    """The on-site pygame window. `open` raises `DisplayUnavailable` when no window can be opened
    (with SDL_VIDEODRIVER=dummy pygame opens an off-screen one: that is what the tests use).
    `pump_events=False` keeps this window from reading events even when no keyboard claims them."""

    #: height of the speed-slider strip at the bottom of the window (px)
    SLIDER_STRIP = 30
    #: it draws the images it is given: the session's scene before the first reset goes to it
    #: (`recording.session._preview`; the remote console's window renders the env's state instead)
    draws_given_images = True

    def __init__(self, size: tuple[int, int] = (960, 720), title: str = "RoboScope",
                 font_size: int = 20, max_warnings: int = 4, pump_events: bool = True,
                 speed_scale: CommandScale = DEFAULT.command) -> None:
        self.size = (int(size[0]), int(size[1]))
        self.title = title
        self.font_size = font_size
        self.max_warnings = max_warnings
        self.pump_events = pump_events
        self.speed_scale = speed_scale
        self.quit_requested = False
        # pygame's display surface and font once open (pygame is imported by `open`)
        self.surface: Any = None
        self._font: Any = None
        self._text_cache: dict[tuple[str, Color], object] = {}
        self._sliders: list[tuple[int, tuple[int, int, int, int]]] = []  # (tool, track rect) as last drawn
        self._dragging: int | None = None
        self._speed_requests: dict[int, float] = {}
        self._card_font: Any = None  # (size, font, title font, hint font) of the scorecard
        #: the text lines of the scorecard last drawn (`show_scorecard`), of the last message (`show_message`)
        self.scorecard_lines: list[str] = []
        self.message_lines: list[str] = []
        #: the text of the questionnaire form last drawn (`ask_questionnaire`)
        self.form_lines: list[str] = []

    @property
    def is_open(self) -> bool:
        return self.surface is not None

    def open(self) -> None:
        global _open_windows
        if self.surface is not None:
            return
        with warnings.catch_warnings():
            # pygame 2.6 imports setuptools' pkg_resources, which warns on every launch that it is deprecated
            # (a trainee read it above the session's first line); nothing here can act on it
            warnings.filterwarnings("ignore", message="pkg_resources is deprecated", category=UserWarning)
            import pygame  # deferred: pygame (~0.5 s), where the window opens: importing this module stays light

        self._pg = pygame
        # the window is drawn in software (blits of the rendered images): SDL must not give it a
        # GL-accelerated framebuffer. That one takes a GL context on this thread, which MuJoCo's
        # renderer (EGL, GLX or OSMesa) then fights for on the same thread: with EGL the first
        # render failed (EGL_BAD_ACCESS), with GLX the window stayed black. A user's own setting wins.
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")
        try:
            pygame.display.init()
            self.surface = pygame.display.set_mode(self.size, pygame.RESIZABLE)
        except pygame.error as e:
            if _open_windows == 0:
                pygame.display.quit()
            hint = "SDL could not open a window" if display_available() else "DISPLAY is not set"
            raise DisplayUnavailable(
                f"no display for the pygame window ({hint}; SDL says: {e}). Run where there is a "
                "screen; SDL_VIDEODRIVER=dummy gives an off-screen window for tests"
            ) from None
        driver = pygame.display.get_driver()
        if driver in ("offscreen", "dummy") and not os.environ.get("SDL_VIDEODRIVER"):
            # SDL fell back to an invisible window by itself: nobody could see it or type into it
            pygame.display.quit()
            raise DisplayUnavailable(f"no display for the pygame window (SDL found only its {driver!r} driver)")
        _open_windows += 1
        pygame.display.set_caption(self.title)
        pygame.font.init()
        self._font = pygame.font.Font(None, self.font_size)
        self.quit_requested = False

    @property
    def pumps_events(self) -> bool:
        """Whether `show` reads the event queue (not while a keyboard claims it)."""
        return self.pump_events and not events_claimed()

    def pump(self) -> None:
        """Read the window's events (only when no keyboard reads them): close -> quit_requested."""
        if self.surface is None or not self.pumps_events:
            return
        pg = self._pg
        quit_types = {pg.QUIT, pg.WINDOWCLOSE}
        for ev in pg.event.get():
            if ev.type in quit_types:
                self.quit_requested = True
            else:
                self.handle_event(ev)

    # --- the speed sliders -----------------------------------------------------------------------

    def slider_value(self, pos: tuple[int, int]) -> tuple[int, float] | None:
        """(tool, speed) of a point on a slider as last drawn (snapped to the speed step), or None."""
        for tool, (x, y, w, h) in self._sliders:
            if x - 6 <= pos[0] <= x + w + 6 and y <= pos[1] <= y + h:
                return tool, self._speed_at(pos[0], x, w)
        return None

    def _speed_at(self, px: float, x: int, w: int) -> float:
        c = self.speed_scale
        frac = min(max((px - x) / max(1, w), 0.0), 1.0)
        v = c.speed_min + frac * (c.speed_max - c.speed_min)
        return round(round(v / c.speed_step) * c.speed_step, 6)

    def handle_event(self, ev) -> bool:
        """A mouse event on the speed sliders (press, drag, release); True when it was one. The
        keyboard passes the window's mouse events here while it reads the event queue."""
        pg = self._pg
        if ev.type == pg.MOUSEBUTTONDOWN and getattr(ev, "button", 1) == 1:
            hit = self.slider_value(ev.pos)
            if hit is not None:
                self._dragging = hit[0]
                self._speed_requests[hit[0]] = hit[1]
                return True
        elif ev.type == pg.MOUSEMOTION and self._dragging is not None:
            for tool, (x, _, w, _) in self._sliders:
                if tool == self._dragging:
                    self._speed_requests[tool] = self._speed_at(ev.pos[0], x, w)
            return True
        elif ev.type == pg.MOUSEBUTTONUP and self._dragging is not None:
            self._dragging = None
            return True
        return False

    def take_speed_requests(self) -> list[tuple[int, float]]:
        """(tool, speed) set on the sliders since the last call, the latest per tool."""
        out = sorted(self._speed_requests.items())
        self._speed_requests.clear()
        return out

    def _draw_sliders(self, speeds: Sequence[float], W: int, H: int) -> None:
        pg, c = self._pg, self.speed_scale
        strip = self.SLIDER_STRIP
        y0 = H - strip
        pg.draw.rect(self.surface, (20, 20, 24), (0, y0, W, strip))
        self._sliders = []
        for tool, (name, v) in enumerate(zip(("L", "R"), speeds, strict=True)):
            x0 = tool * W // 2
            label = self._text(f"{name} speed {float(v):.1f}", WHITE)
            self.surface.blit(label, (x0 + 8, y0 + (strip - label.get_height()) // 2))
            tx = x0 + 16 + label.get_width()
            tw = max(20, W // 2 - (tx - x0) - 20)
            ty = y0 + strip // 2
            pg.draw.line(self.surface, GREY, (tx, ty), (tx + tw, ty), 3)
            frac = (float(v) - c.speed_min) / (c.speed_max - c.speed_min)
            pg.draw.circle(self.surface, YELLOW, (int(tx + frac * tw), ty), 7)
            self._sliders.append((tool, (tx, y0, tw, strip)))

    def _text(self, text: str, color: Color):
        key = (text, color)
        s = self._text_cache.get(key)
        if s is None:
            if len(self._text_cache) > 256:
                self._text_cache.clear()
            s = self._font.render(text, True, color)
            self._text_cache[key] = s
        return s

    def _blit_image(self, img: np.ndarray, rect: tuple[int, int, int, int]) -> None:
        pg = self._pg
        img = np.asarray(img)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] not in (3, 4):
            raise ValueError(f"images must be uint8 HWC with 3 (RGB) or 4 (RGBA) channels, got {img.dtype} {img.shape}")
        img = np.ascontiguousarray(img)
        h, w = img.shape[:2]
        src = pg.image.frombuffer(img, (w, h), "RGB" if img.shape[2] == 3 else "RGBA")
        x, y, tw, th = fit_rect((w, h), rect)
        if (tw, th) != (w, h):
            # smooth (bilinear) scaling: nearest-neighbour's 3 x 3 px blocks hid the targets' edges
            # and the tools' shadows; smoothscale needs a 24- or 32-bit surface (frombuffer's are)
            src = pg.transform.smoothscale(src, (tw, th))
        self.surface.blit(src, (x, y))

    def _draw_overlay(self, lines: Sequence[tuple[str, Color]], x0: int, y0: int) -> None:
        if not lines:
            return
        # a dark panel behind the text: the box's walls and the light behind it are bright
        rendered = [self._text(text, color) for text, color in lines]
        pw = max(s.get_width() for s in rendered) + 14
        ph = sum(s.get_height() + 2 for s in rendered) + 10
        panel = self._pg.Surface((pw, ph), self._pg.SRCALPHA)
        panel.fill((0, 0, 0, 150))
        self.surface.blit(panel, (x0, y0))
        y = y0 + 6
        for text, color in lines:
            s = self._text(text, color)
            self.surface.blit(self._text(text, (0, 0, 0)), (x0 + 7, y + 1))  # shadow, for contrast
            self.surface.blit(s, (x0 + 6, y))
            y += s.get_height() + 2

    def show(self, images: Mapping[str, np.ndarray], overlay: Mapping | None = None) -> None:
        """Draw `images` (name -> uint8 HWC RGB(A)) side by side in dict order, then the overlay."""
        if self.surface is None:
            raise RuntimeError("OnsiteWindow.show before open()")
        self.pump()
        self.surface = self._pg.display.get_surface()
        self.surface.fill((0, 0, 0))
        W, H = self.surface.get_size()
        speeds = (overlay or {}).get("speeds")
        img_h = H - self.SLIDER_STRIP if speeds is not None else H
        imgs = list(images.values())
        n = max(1, len(imgs))
        for i, img in enumerate(imgs):
            self._blit_image(img, (i * W // n, 0, W // n, img_h))
        self._draw_overlay(overlay_lines(overlay, self.max_warnings), 0, 0)
        if speeds is not None:
            self._draw_sliders(speeds, W, H)
        else:
            self._sliders = []
        self._pg.display.flip()

    def show_message(self, title: str, lines: Sequence[str] = ()) -> None:
        """A text-only frame (`title` large, then `lines`), e.g. while the session loads: the
        window shows a sign of life before the first image. What was drawn is in `message_lines`."""
        if self.surface is None:
            raise RuntimeError("OnsiteWindow.show_message before open()")
        pg = self._pg
        self.pump()
        self.surface = pg.display.get_surface()
        self.surface.fill((16, 18, 24))
        W, H = self.surface.get_size()
        big = pg.font.Font(None, max(24, H // 16))
        rendered = [big.render(title, True, WHITE)] + [self._text(t, GREY) for t in lines]
        y = max(8, (H - sum(s.get_height() + 8 for s in rendered)) // 2)
        for s in rendered:
            self.surface.blit(s, ((W - s.get_width()) // 2, y))
            y += s.get_height() + 8
        self.message_lines = [title, *lines]
        pg.display.flip()

    def show_scorecard(self, images: Mapping[str, np.ndarray], card) -> None:
        """Draw the end-of-episode scorecard (`card.lines()`: (text, colour), the first the title)
        on a dark panel over `images` (dimmed). Reads the window's events like `show`; what was
        drawn is in `scorecard_lines`."""
        if self.surface is None:
            raise RuntimeError("OnsiteWindow.show_scorecard before open()")
        pg = self._pg
        self.pump()
        self.surface = pg.display.get_surface()
        self.surface.fill((0, 0, 0))
        W, H = self.surface.get_size()
        imgs = list(images.values())
        n = max(1, len(imgs))
        for i, img in enumerate(imgs):
            self._blit_image(img, (i * W // n, 0, W // n, H))
        shade = pg.Surface((W, H), pg.SRCALPHA)
        shade.fill((0, 0, 0, 140))
        self.surface.blit(shade, (0, 0))
        lines = list(card.lines())
        size = max(12, min(W // 26, H // 16))
        for _ in range(3):  # a size whose widest line fits the window
            if self._card_font is None or self._card_font[0] != size:
                self._card_font = (size, pg.font.Font(None, size), pg.font.Font(None, int(size * 1.35)),
                                   pg.font.Font(None, int(size * 0.75)))
            _, font, title_font, _ = self._card_font
            rendered = [(title_font if i == 0 else font).render(text, True, color)
                        for i, (text, color) in enumerate(lines)]
            need = max(s.get_width() for s in rendered) + 2 * size
            if need <= W - 16 or size <= 12:
                break
            size = max(12, int(size * (W - 16) / need))
        gap = size // 3
        hint = self._card_font[3].render("Right arrow: next   Esc: end the session", True, GREY)
        pw = min(W - 16, max(s.get_width() for s in rendered) + 2 * size)
        ph = sum(s.get_height() for s in rendered) + gap * len(rendered) + 2 * gap + size + hint.get_height()
        px, py = (W - pw) // 2, max(8, (H - ph) // 2)
        panel = pg.Surface((pw, ph), pg.SRCALPHA)
        panel.fill((16, 18, 24, 225))
        self.surface.blit(panel, (px, py))
        pg.draw.rect(self.surface, GREY, (px, py, pw, ph), 2)
        y = py + size // 2
        for i, s in enumerate(rendered):
            self.surface.blit(s, (px + (pw - s.get_width()) // 2 if i == 0 else px + size, y))
            y += s.get_height() + (2 * gap if i == 0 else gap)
        self.surface.blit(hint, (px + (pw - hint.get_width()) // 2, py + ph - hint.get_height() - size // 2))
        self.scorecard_lines = [text for text, _ in lines]
        self._sliders = []
        pg.display.flip()

    def ask_questionnaire(self, form: Mapping, idle_timeout_s: float | None = None) -> dict[str, int] | None:
        """Ask the questionnaire `form` (plain data: title, instructions, items, as
        `assessment.questionnaires.Instrument.form` gives it) in the window and wait for the answer:
        Up / Down pick the item, a digit or Left / Right set its answer, Enter goes on (and ends the
        form once every item is answered), Esc twice skips the questionnaire. Returns the answers (item id ->
        value) or None when skipped (Esc, or the window closed: then `quit_requested` too). It reads
        the window's events itself (the session's keyboard is closed by then). `idle_timeout_s`: give
        up (TimeoutError) after that long without an event (tests; None waits)."""
        if self.surface is None:
            raise RuntimeError("OnsiteWindow.ask_questionnaire before open()")
        pg = self._pg
        state = QuestionnaireForm(form)
        last = time.monotonic()
        while True:
            self._draw_form(state)
            events = pg.event.get()
            for ev in events:
                if ev.type in (pg.QUIT, pg.WINDOWCLOSE):
                    self.quit_requested = True
                    return None
                if ev.type != pg.KEYDOWN:
                    continue
                name = pg.key.name(ev.key)
                name = _FORM_KEYS.get(name, name[1] if name.startswith("[") and name.endswith("]") else name)
                out = state.key(name)
                if out == "skipped":
                    return None
                if out == "done":
                    self._draw_form(state)
                    return state.result()
            if events:
                last = time.monotonic()
            elif idle_timeout_s is not None and time.monotonic() - last > idle_timeout_s:
                raise TimeoutError(f"no answer to {state.title} in {idle_timeout_s} s")
            else:
                pg.time.wait(15)

    def _draw_form(self, state: QuestionnaireForm) -> None:
        pg = self._pg
        self.surface = pg.display.get_surface()
        self.surface.fill((16, 18, 24))
        W, H = self.surface.get_size()
        n = len(state.items)
        size = max(14, min(26, H // (2 * n + 8)))
        font, big = pg.font.Font(None, size), pg.font.Font(None, int(size * 1.5))
        drawn: list[str] = []

        def text(t: str, color: Color, pos: tuple[int, int], f=font) -> int:
            s = f.render(t, True, color)
            self.surface.blit(s, pos)
            drawn.append(t)
            return s.get_height()

        y = 10
        y += text(state.title, WHITE, (16, y), big) + 4
        y += text(state.instructions, GREY, (16, y)) + 8
        footer = 2 * size + 16
        row = max(2 * size, (H - y - footer) // n)
        for k, (item, answer) in enumerate(zip(state.items, state.answers, strict=True)):
            focus = k == state.focus
            top = y + k * row
            if focus:
                pg.draw.rect(self.surface, (40, 44, 60), (8, top - 2, W - 16, row - 2))
            mark = "" if answer is None else f"  [{answer}]"
            text(f"{k + 1}. {item['text']}{mark}", YELLOW if focus else WHITE, (16, top))
            lo, hi, st = int(item["low"]), int(item["high"]), int(item["step"])
            sy = top + size + 2
            left = font.render(str(item["low_label"]), True, GREY)
            right = font.render(str(item["high_label"]), True, GREY)
            x0, x1 = 40 + left.get_width() + 10, W - 40 - right.get_width() - 10
            self.surface.blit(left, (40, sy))
            self.surface.blit(right, (x1 + 10, sy))
            values = list(range(lo, hi + 1, st))
            cy = sy + left.get_height() // 2
            if len(values) <= 7:  # Likert: a numbered box per answer
                bw = min(44, (x1 - x0) // len(values) - 6)
                for j, v in enumerate(values):
                    bx = x0 + j * (x1 - x0) // len(values) + ((x1 - x0) // len(values) - bw) // 2
                    box = (bx, cy - size // 2, bw, size)
                    chosen = v == answer
                    pg.draw.rect(self.surface, YELLOW if chosen else (70, 74, 90), box, 0 if chosen else 1)
                    s = font.render(str(v), True, (0, 0, 0) if chosen else WHITE)
                    self.surface.blit(s, (bx + (bw - s.get_width()) // 2, cy - s.get_height() // 2))
            else:  # 0-100 in steps: a track with a tick per step and the answer's marker
                pg.draw.line(self.surface, GREY, (x0, cy), (x1, cy), 2)
                for j in range(len(values)):
                    tx = x0 + j * (x1 - x0) // (len(values) - 1)
                    pg.draw.line(self.surface, GREY, (tx, cy - (6 if j % 2 == 0 else 3)), (tx, cy + 3), 1)
                if answer is not None:
                    mx = x0 + round((answer - lo) / (hi - lo) * (x1 - x0))
                    pg.draw.circle(self.surface, YELLOW, (mx, cy), 7)
        likert = all(int(i["high"]) < 10 and int(i["step"]) == 1 for i in state.items)
        keys = ("1-5 or Left/Right: answer" if likert else "Left/Right: -/+ 5, 0-9: 0-90")
        text(f"Up/Down: item   {keys}   Enter: next / done   Esc twice: skip this questionnaire", GREY,
             (16, H - footer + 4))
        if state.message:
            text(state.message, RED, (16, H - footer + 6 + size))
        self.form_lines = drawn
        pg.display.flip()

    def show_stereo(self, left: np.ndarray, right: np.ndarray, overlay: Mapping | None = None) -> None:
        """Draw a side-by-side stereo frame (VR headset mode); the overlay is drawn in each eye."""
        if self.surface is None:
            raise RuntimeError("OnsiteWindow.show_stereo before open()")
        self.pump()
        frame = stereo_side_by_side(left, right)
        self.surface = self._pg.display.get_surface()
        self.surface.fill((0, 0, 0))
        W, H = self.surface.get_size()
        x, y, w, h = fit_rect((frame.shape[1], frame.shape[0]), (0, 0, W, H))
        self._blit_image(frame, (x, y, w, h))
        lines = overlay_lines(overlay, self.max_warnings)
        self._draw_overlay(lines, x, y)
        self._draw_overlay(lines, x + w // 2, y)
        self._pg.display.flip()

    def close(self) -> None:
        global _open_windows
        if self.surface is not None:
            _open_windows = max(0, _open_windows - 1)
            if _open_windows == 0:
                self._pg.display.quit()
        self.surface = None
        self._font = None
        self._card_font = None
        self._text_cache.clear()

    def __enter__(self) -> OnsiteWindow:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
