"""The console's messages, checked against pydantic schemas, and the per-connection rate limit.

A browser sends JSON text messages, each an object with a ``type``; `parse` checks one against its
schema (`ClientMessage`: a discriminated union, every field bounded, no extra field) and returns
the model, or raises `BadMessage` saying what is wrong. The server drops a bad message and logs it;
it never answers one with an exception. Binary messages from a browser are never valid.

Server to browser: JSON text (``hello``, ``status``, ``pong``, ``ack``, ``notice``, ``scorecard``,
``scores``) and binary frames (`frame_header`: kind, capture time, sequence number, then a JPEG).
"""

from __future__ import annotations

import struct
import time
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from roboscope_gym.teleop.devices.keyboard import EVENT_KEYS, MOTION_KEYS, SPEED_KEYS

#: the keys a browser may report: Table I's motion and speed keys, and episode control (Right
#: arrow next, Left arrow re-record, Esc stop); the assistance's F-keys are not served
KEYS = tuple(MOTION_KEYS) + tuple(SPEED_KEYS) + ("right", "left", "escape")
assert all(k in EVENT_KEYS for k in ("right", "left", "escape"))
Key = Literal[KEYS]  # type: ignore[valid-type]
#: the longest text message accepted (bytes); uvicorn refuses larger frames at the protocol level
MAX_MESSAGE_BYTES = 1024
#: a client time (ms since its page loaded: `performance.now()`), bounded so no float trick gets in
ClientTime = Annotated[float, Field(ge=0.0, le=1e10, allow_inf_nan=False)]


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Heartbeat(_Message):
    """Sent every 25 ms by the page while it is open: the watchdog stops the tools 100 ms after the
    driving page's last message."""

    type: Literal["hb"]
    t: ClientTime


class KeyEvent(_Message):
    """A key-down (`down`) or key-up of the Table I keys; the page never sends auto-repeats."""

    type: Literal["key"]
    key: Key
    down: bool
    t: ClientTime
    #: the page's number for this event; the server acknowledges it (``ack``) when the tool moved
    id: Annotated[int, Field(ge=0, le=2**31)]


class Blur(_Message):
    """The page lost the keyboard focus (or was hidden): every key is up."""

    type: Literal["blur"]
    t: ClientTime


class Speed(_Message):
    """A tool's speed set on its slider."""

    type: Literal["speed"]
    tool: Literal[0, 1]
    value: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class Episode(_Message):
    """Episode control from the page's buttons: ``next`` (start, or end the attempt: the Right
    arrow), ``rerecord`` (the Left arrow), ``end`` (end the attempt in progress: Esc) and ``stop``
    (end the session: the supervisor's only)."""

    type: Literal["episode"]
    event: Literal["next", "rerecord", "end", "stop"]


#: the longest note accepted (characters)
MAX_NOTE_CHARS = 500


class Note(_Message):
    """The instructor's (or supervisor's) note on a saved attempt, by its episode index in the dataset."""

    type: Literal["note"]
    episode: Annotated[int, Field(ge=0, le=10**7)]
    text: Annotated[str, Field(min_length=1, max_length=MAX_NOTE_CHARS)]


class Command(_Message):
    """The lock and the emergency stop: ``estop`` (operator or supervisor), ``release_estop``,
    ``take_lock`` and ``hand_back`` (supervisor only)."""

    type: Literal["estop", "release_estop", "take_lock", "hand_back"]


class Ping(_Message):
    """The page's clock probe: answered at once with the server's time (``pong``)."""

    type: Literal["ping"]
    t: ClientTime


class View(_Message):
    """The page's camera on the digital twin (degrees, m)."""

    type: Literal["view"]
    azimuth: Annotated[float, Field(ge=-3600.0, le=3600.0, allow_inf_nan=False)]
    elevation: Annotated[float, Field(ge=-89.0, le=89.0, allow_inf_nan=False)]
    distance: Annotated[float, Field(ge=0.2, le=3.0, allow_inf_nan=False)]


class Latency(_Message):
    """What the page measured (ms), for the supervisor's panel and `roboscope bench serve`."""

    type: Literal["latency"]
    rtt: Annotated[float, Field(ge=0.0, le=1e5, allow_inf_nan=False)] | None = None
    input_motion: Annotated[float, Field(ge=-1e3, le=1e5, allow_inf_nan=False)] | None = None
    frame_age: Annotated[float, Field(ge=-1e3, le=1e5, allow_inf_nan=False)] | None = None
    fps: Annotated[float, Field(ge=0.0, le=1e3, allow_inf_nan=False)] | None = None


ClientMessage = Annotated[Heartbeat | KeyEvent | Blur | Speed | Episode | Note | Command | Ping | View | Latency,
                          Field(discriminator="type")]
_adapter: TypeAdapter[ClientMessage] = TypeAdapter(ClientMessage)


class BadMessage(ValueError):
    """A message that is not one of `ClientMessage`: dropped, with this reason logged."""


def parse(text: str | bytes) -> ClientMessage:
    """One browser message, checked; raises `BadMessage` with the reason."""
    if isinstance(text, bytes | bytearray):
        raise BadMessage(f"binary message ({len(text)} bytes): the console accepts JSON text only")
    if not isinstance(text, str):
        raise BadMessage(f"a {type(text).__name__}, not a text message")
    if len(text) > MAX_MESSAGE_BYTES:
        raise BadMessage(f"message of {len(text)} characters (at most {MAX_MESSAGE_BYTES})")
    try:
        return _adapter.validate_json(text)
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ())) or "message"
        raise BadMessage(f"{where}: {first.get('msg', 'invalid')} ({e.error_count()} error(s))") from None


class RateLimit:
    """A token bucket: `rate` messages per second on average, bursts of up to `burst`. `allow()`
    takes one token, False when none is left (the message is dropped)."""

    def __init__(self, rate: float = 200.0, burst: float = 400.0, clock=time.monotonic) -> None:
        if rate <= 0 or burst < 1:
            raise ValueError(f"a rate limit needs rate > 0 and burst >= 1; got rate={rate}, burst={burst}")
        self.rate, self.burst, self.clock = float(rate), float(burst), clock
        self.tokens = float(burst)
        self.t = clock()
        self.dropped = 0

    def allow(self) -> bool:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.dropped += 1
        return False


#: binary frame kinds (the first byte of a frame)
ENDOSCOPE, TWIN = 0, 1
_HEADER = struct.Struct("<BdI")  # kind, capture time (server ms), sequence number
FRAME_HEADER_BYTES = _HEADER.size


def frame_header(kind: int, captured_ms: float, seq: int) -> bytes:
    """The 13 bytes before a frame's JPEG: kind (`ENDOSCOPE` or `TWIN`), when the scene it shows was
    taken (server clock, ms: `server_ms`), and its sequence number."""
    return _HEADER.pack(kind, captured_ms, seq & 0xFFFFFFFF)


def read_frame_header(buf: bytes) -> tuple[int, float, int]:
    return _HEADER.unpack_from(buf)


def server_ms(t: float | None = None) -> float:
    """The server's clock in ms (perf_counter: the loop's clock), as the page's pings see it."""
    return 1e3 * (time.perf_counter() if t is None else t)
