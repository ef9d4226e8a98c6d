"""The browser's keyboard as an input device: Table I over the websocket, into the same
`KeyboardState` the on-site window's keyboard fills, then the same loop and command path.

The server's thread feeds it (`key`, `blur`, `heartbeat`, `speed`, `episode_event`, `drop`,
`hold`); the teleoperation loop's thread polls it. One lock guards the state between them.

- Only the **driver** (the connection holding the lock: `set_driver`) is heard; a change of driver
  releases every key.
- Event times are the server's receive times: the loop's latency and watchdog judge what the
  server saw, and the page measures the network on top (``ack``).
- The **watchdog**: the loop stops both tools when the driver's newest message is older than
  `watchdog_s` (100 ms), and this device then releases every key it held, so the tools move again
  only after a fresh key-down. A dropped connection (`drop`) and the emergency stop (`hold`) stop
  them at the next tick, with the reason in the stop's safety event.
- Each **trip** of the watchdog (the driver's input was fresh, then older than `watchdog_s`) is
  kept with the gap it ended with (`trips`, `link`): the console's degraded-link banner and
  `roboscope bench serve` count them. The stop itself is the loop's, as above: a trip is never
  ignored, however short.
- Esc ends the attempt in progress (`END`), never the session: the supervisor's Stop session does
  that (`episode_event("stop")`, which the hub takes from the supervisor only).
- The **interventions**: the emergency stop and the supervisor's takeover (`take_over`), each with
  who did it; the recorder pauses the attempt's clock while one holds (`interventions`).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

from roboscope_gym.config import DEFAULT
from roboscope_gym.teleop.device import END, NEXT, RERECORD, STOP, DeviceInput, InputDevice, ToolView
from roboscope_gym.teleop.devices.keyboard import MOTION_KEYS, KeyboardState

EPISODE_EVENTS = {"next": NEXT, "rerecord": RERECORD, "stop": STOP, "end": END}
#: the window over which `link` counts the watchdog's trips (s): the console's degraded-link banner
#: shows for this long after the last one
LINK_WINDOW_S = 10.0


class WebKeyboard(InputDevice):
    """Table I from the console page. `name` is "keyboard": it is the paper's keyboard, the
    episode's ``mode`` says it was remote."""

    name = "keyboard"
    owns_session = False  # the supervisor ends the session, never the trainee's Esc

    def __init__(self, watchdog_s: float = DEFAULT.teleop.watchdog_s, clock=time.perf_counter) -> None:
        self.watchdog_s = float(watchdog_s)
        self.clock = clock
        self.state = KeyboardState()
        self._lock = threading.Lock()
        self.driver: int | None = None
        self._hold = ""  # the emergency stop's reason, while it is on
        self._dropped = ""  # the driver's connection dropped: the next poll stops the tools
        self._sample = -float("inf")  # the driver's newest message (server receive time)
        self._pending: list[tuple[int, int, float]] = []  # (conn, id, receive time) of keys not yet polled
        self._taken: list[tuple[int, int, float]] = []  # keys the last poll put into the command
        #: (conn, id, receive time, moved time) of keys whose command went out: the server's ``ack``s
        self.acks: deque[tuple[int, int, float, float]] = deque(maxlen=512)
        #: called (from the loop's thread) when acks were added
        self.on_ack: Callable[[], None] | None = None
        self.stale = True
        self._fresh = False  # the driver's input was fresh at the last poll (a trip is fresh -> stale)
        self._trip: list | None = None  # the open trip: [its time, the message before it, keys held]
        #: the watchdog's trips: (when, the gap the driver's input had (s), whether keys were held);
        #: a trip still open has the gap so far
        self.trips: deque[tuple[float, float, bool]] = deque(maxlen=100_000)
        self._estop_by = ""  # who pressed the emergency stop ("" when it is off)
        self._takeover_by = ""  # who took the lock from the operator ("" when the operator may drive)

    # --- the server's side ---------------------------------------------------------------------

    def set_driver(self, conn: int | None) -> None:
        """The connection whose keys drive from now on (None: nobody); every key is released."""
        with self._lock:
            if conn != self.driver:
                self.state.release_all(self.clock())
                self._pending.clear()
                self._fresh, self._trip = False, None  # a new driver's first silence is not a trip
            self.driver = conn  # a drop not yet polled stays: the loop still stops the tools for it

    def _heard(self, t: float) -> None:
        """A message of the driver at `t` (the lock is held): the input is fresh; an open trip closes
        with its gap."""
        if self._trip is not None:
            when, before, held = self._trip
            self.trips.append((when, t - before, held))
            self._trip = None
        self._sample = t

    def heartbeat(self, conn: int) -> bool:
        """A message of `conn` arrived (any message counts); True when it is the driver."""
        with self._lock:
            if conn != self.driver:
                return False
            self._heard(self.clock())
            return True

    def key(self, conn: int, key: str, down: bool, event_id: int) -> bool:
        """A key-down or key-up of `conn`; False when it is not heard (not the driver, or held)."""
        with self._lock:
            if conn != self.driver:
                return False
            t = self.clock()
            self._heard(t)
            if key == "escape":  # the page's Esc: the attempt ends (the session goes on)
                if down:
                    self.state.add_event(END)
                return True
            if self._hold and down:
                return False  # nothing moves while the emergency stop is on
            was = key in self.state.down
            (self.state.key_down if down else self.state.key_up)(key, t)
            if key in MOTION_KEYS and was != down:
                self._pending.append((conn, event_id, t))
            return True

    def blur(self, conn: int) -> None:
        """The driver's page lost focus: every key is up (their key-ups will never come)."""
        with self._lock:
            if conn == self.driver:
                t = self.clock()
                self._heard(t)
                self.state.release_all(t)

    def speed(self, conn: int, tool: int, value: float) -> bool:
        with self._lock:
            if conn != self.driver:
                return False
            self.state.set_speed(tool, value)
            return True

    def episode_event(self, name: str) -> None:
        """Episode control (next, rerecord, stop) from a page's buttons (the server checks who may)."""
        with self._lock:
            self.state.add_event(EPISODE_EVENTS[name])

    def drop(self, conn: int, why: str) -> None:
        """`conn`'s connection closed: if it was driving, the tools stop at the next tick."""
        with self._lock:
            if conn == self.driver:
                self.state.release_all(self.clock())
                self._pending.clear()
                self._dropped = why
                self._sample = -float("inf")
                self._fresh, self._trip = False, None  # a drop is reported as one, not as a trip

    def hold(self, why: str, by: str = "") -> None:
        """The emergency stop (pressed by `by`, a role): "" releases it. Either way every key is
        released, so that the tools move again only after a fresh key-down."""
        with self._lock:
            self._hold = why
            self._estop_by = (by or "?") if why else ""
            self.state.release_all(self.clock())
            self._pending.clear()

    def take_over(self, by: str) -> None:
        """The supervisor (`by`) took the lock from the operator; "" when it is handed back."""
        with self._lock:
            self._takeover_by = by

    @property
    def held(self) -> str:
        return self._hold

    @property
    def interventions(self) -> tuple[tuple[str, str], ...]:
        """The interventions that hold now: ("estop", who pressed it), ("takeover", who took the
        lock). The recorder pauses the attempt's clock while any holds and stores each with the
        episode (`EpisodeInfo.interventions`)."""
        with self._lock:
            out = []
            if self._estop_by:
                out.append(("estop", self._estop_by))
            if self._takeover_by:
                out.append(("takeover", self._takeover_by))
            return tuple(out)

    def link(self, now: float | None = None, window_s: float = LINK_WINDOW_S) -> dict:
        """The watchdog's trips in the last `window_s` (s): how many, the longest gap (ms; an open
        trip counts with its gap so far) and how long ago the last one began (s; None: none)."""
        with self._lock:
            now = self.clock() if now is None else now
            recent = [(t, gap) for t, gap, _ in self.trips if now - t <= window_s]
            if self._trip is not None:
                recent.append((self._trip[0], now - self._trip[1]))
            return {"trips": len(recent), "window_s": window_s,
                    "longest_ms": round(1e3 * max((g for _, g in recent), default=0.0), 1),
                    "last_s": round(now - max(t for t, _ in recent), 2) if recent else None}

    # --- the loop's side -----------------------------------------------------------------------

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        with self._lock:
            now = self.clock()
            self.stale = now - self._sample > self.watchdog_s
            if self.stale and self._fresh and self.driver is not None:
                self._trip = [now, self._sample, bool(self.state.down)]  # closed by the next message
            self._fresh = not self.stale
            if self.stale and self.state.down:
                # stale input: the loop stops the tools; they move again only after a fresh key-down
                self.state.release_all(now)
                self._pending.clear()
            self.state.pump(self._sample)
            inp = self.state.take()
            inp.hold = self._hold or self._dropped
            self._dropped = ""
            self._taken, self._pending = self._pending, []
            return inp

    def commanded(self, t: float) -> None:
        if self._taken:
            with self._lock:
                for conn, event_id, received in self._taken:
                    self.acks.append((conn, event_id, received, t))
                self._taken = []
            if self.on_ack is not None:
                self.on_ack()

    def reset(self) -> None:
        with self._lock:
            self.state.reset()
            self._pending.clear()
