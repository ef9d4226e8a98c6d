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
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

from roboscope_gym.config import DEFAULT
from roboscope_gym.teleop.device import NEXT, RERECORD, STOP, DeviceInput, InputDevice, ToolView
from roboscope_gym.teleop.devices.keyboard import MOTION_KEYS, KeyboardState

EPISODE_EVENTS = {"next": NEXT, "rerecord": RERECORD, "stop": STOP}


class WebKeyboard(InputDevice):
    """Table I from the console page. `name` is "keyboard": it is the paper's keyboard, the
    episode's ``mode`` says it was remote."""

    name = "keyboard"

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

    # --- the server's side ---------------------------------------------------------------------

    def set_driver(self, conn: int | None) -> None:
        """The connection whose keys drive from now on (None: nobody); every key is released."""
        with self._lock:
            if conn != self.driver:
                self.state.release_all(self.clock())
                self._pending.clear()
            self.driver = conn  # a drop not yet polled stays: the loop still stops the tools for it

    def heartbeat(self, conn: int) -> bool:
        """A message of `conn` arrived (any message counts); True when it is the driver."""
        with self._lock:
            if conn != self.driver:
                return False
            self._sample = self.clock()
            return True

    def key(self, conn: int, key: str, down: bool, event_id: int) -> bool:
        """A key-down or key-up of `conn`; False when it is not heard (not the driver, or held)."""
        with self._lock:
            if conn != self.driver:
                return False
            t = self.clock()
            self._sample = t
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
                self._sample = t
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

    def hold(self, why: str) -> None:
        """The emergency stop: "" releases it. Either way every key is released, so that the tools
        move again only after a fresh key-down."""
        with self._lock:
            self._hold = why
            self.state.release_all(self.clock())
            self._pending.clear()

    @property
    def held(self) -> str:
        return self._hold

    # --- the loop's side -----------------------------------------------------------------------

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        with self._lock:
            now = self.clock()
            self.stale = now - self._sample > self.watchdog_s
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
