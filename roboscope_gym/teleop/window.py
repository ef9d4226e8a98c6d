"""The on-site window (pygame): the endoscope image scaled to the window, with a text overlay.

`ConsoleWindow.show(images, overlay)` draws the images side by side (one image fills the window,
aspect kept, letterboxed) and the overlay: speed setting, per-tool RCM error (mm), the latest
safety warnings, task progress and metrics, episode and time. `show_stereo(left, right)` draws the
two eye images side by side (`stereo_side_by_side`) for a VR headset, the overlay once per eye.

Who pumps pygame events: while a `PygameKeyboard` is open it reads the events, once per control
tick, and claims them (`claim_events`, process-wide: pygame has one display and one event queue);
every window then only draws. With any other device the window reads the events itself in `show`
and sets `quit_requested` when it is closed. Windows share pygame's one display: the display is
closed when the last open `ConsoleWindow` closes. Call `show` from the thread that opened the
window (pygame's display is not thread-safe).

Drawing is kept cheap for 25 Hz beside a 125 Hz loop: the image goes in through
`pygame.image.frombuffer` (no copy of a contiguous array) and one `pygame.transform.scale`; the
font is loaded once and rendered text lines are cached.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from roboscope_gym import display_available
from roboscope_gym.teleop.device import DeviceUnavailable

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

WHITE, YELLOW, RED, GREY = (235, 235, 235), (255, 210, 60), (255, 90, 80), (160, 160, 160)
Color = tuple[int, int, int]


class DisplayUnavailable(DeviceUnavailable):
    """No window can be opened (no display, or SDL has no video driver here)."""


_open_windows = 0  # ConsoleWindows open in this process (they share pygame's one display)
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


def overlay_lines(overlay: Mapping | None, max_warnings: int = 4) -> list[tuple[str, Color]]:
    """The overlay's text lines with their colours. Known keys:

    - "episode" (int), "time" (s), "status" (str): one line
    - "speed" (the speed setting, 0.1-1.0)
    - "rcm_error_mm": (left, right) RCM error, mm
    - "progress": float in [0, 1] (shown as %) or str; "metrics": mapping name -> value
    - "warnings": sequence of str, the latest `max_warnings` shown (newest last)
    - "help": sequence of str (key help), grey
    Other keys are shown as "key: value".
    """
    if not overlay:
        return []
    o = dict(overlay)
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
    if "speed" in o:
        lines.append((f"speed {float(o.pop('speed')):.1f}", WHITE))
    if "rcm_error_mm" in o:
        e = [float(x) for x in o.pop("rcm_error_mm")]
        lines.append(("RCM error  " + "  ".join(f"{n} {x:.3f} mm" for n, x in zip(("L", "R"), e)), WHITE))
    if "progress" in o:
        p = o.pop("progress")
        lines.append((f"progress {100 * p:.0f} %" if isinstance(p, float | int) else f"progress {p}", WHITE))
    metrics = o.pop("metrics", None) or {}
    if metrics:
        lines.append(("  ".join(f"{k} {_fmt(v)}" for k, v in metrics.items()), WHITE))
    warnings = list(o.pop("warnings", None) or [])
    help_lines = list(o.pop("help", None) or [])
    for k, v in o.items():
        lines.append((f"{k}: {_fmt(v)}", WHITE))
    for w in warnings[-max_warnings:] if max_warnings > 0 else []:
        lines.append((f"! {w}", RED if "stop" in str(w).lower() else YELLOW))
    lines.extend((h, GREY) for h in help_lines)
    return lines


def fit_rect(src: tuple[int, int], dst: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """(x, y, w, h) of an image of size `src` (w, h) scaled to fit `dst` (x, y, w, h), aspect
    kept, centred."""
    sw, sh = src
    x, y, w, h = dst
    s = min(w / sw, h / sh)
    tw, th = max(1, int(round(sw * s))), max(1, int(round(sh * s)))
    return x + (w - tw) // 2, y + (h - th) // 2, tw, th


class ConsoleWindow:
    """The on-site pygame window. `open` raises `DisplayUnavailable` when no window can be opened
    (with SDL_VIDEODRIVER=dummy pygame opens an off-screen one: that is what the tests use).
    `pump_events=False` keeps this window from reading events even when no keyboard claims them."""

    def __init__(self, size: tuple[int, int] = (960, 720), title: str = "RoboScope",
                 font_size: int = 20, max_warnings: int = 4, pump_events: bool = True) -> None:
        self.size = (int(size[0]), int(size[1]))
        self.title = title
        self.font_size = font_size
        self.max_warnings = max_warnings
        self.pump_events = pump_events
        self.quit_requested = False
        self.surface = None
        self._font = None
        self._text_cache: dict[tuple[str, Color], object] = {}

    @property
    def is_open(self) -> bool:
        return self.surface is not None

    def open(self) -> None:
        global _open_windows
        if self.surface is not None:
            return
        import pygame

        self._pg = pygame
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
        self.surface.blit(src if (tw, th) == (w, h) else pg.transform.scale(src, (tw, th)), (x, y))

    def _draw_overlay(self, lines: Sequence[tuple[str, Color]], x0: int, y0: int) -> None:
        y = y0 + 6
        for text, color in lines:
            s = self._text(text, color)
            self.surface.blit(self._text(text, (0, 0, 0)), (x0 + 7, y + 1))  # shadow, for contrast
            self.surface.blit(s, (x0 + 6, y))
            y += s.get_height() + 2

    def show(self, images: Mapping[str, np.ndarray], overlay: Mapping | None = None) -> None:
        """Draw `images` (name -> uint8 HWC RGB(A)) side by side in dict order, then the overlay."""
        if self.surface is None:
            raise RuntimeError("ConsoleWindow.show before open()")
        self.pump()
        self.surface = self._pg.display.get_surface()
        self.surface.fill((0, 0, 0))
        W, H = self.surface.get_size()
        imgs = list(images.values())
        n = max(1, len(imgs))
        for i, img in enumerate(imgs):
            self._blit_image(img, (i * W // n, 0, W // n, H))
        self._draw_overlay(overlay_lines(overlay, self.max_warnings), 0, 0)
        self._pg.display.flip()

    def show_stereo(self, left: np.ndarray, right: np.ndarray, overlay: Mapping | None = None) -> None:
        """Draw a side-by-side stereo frame (VR headset mode); the overlay is drawn in each eye."""
        if self.surface is None:
            raise RuntimeError("ConsoleWindow.show_stereo before open()")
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
        self._text_cache.clear()

    def __enter__(self) -> "ConsoleWindow":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
