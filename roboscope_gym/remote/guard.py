"""The console's defences below the web application: uvicorn's HTTP and websocket protocols, each
with what uvicorn does not do by itself.

**Slow clients** (`GuardedH11Protocol`, uvicorn's h11 protocol). uvicorn gives a connection no
deadline for its request headers, and counts every open connection against `limit_concurrency`:
70 partial requests, a byte every few seconds and no token, held every HTTP answer at 503 for as
long as they stayed. Here:

- a request's line and headers must all have arrived `HEADER_TIMEOUT_S` after the connection opened
  (or after the previous response on a kept-alive one); a byte now and then does not extend it. A
  connection past it is answered 408 (when it had begun a request) and closed;
- at most `PENDING_PER_CLIENT` connections of one address, and `PENDING_TOTAL` in all, may be
  waiting for their headers; one more closes the **oldest** of them (the new one, a browser's
  whole request in one packet, is served: an attacker's connections make room for it);
- once its headers are in, a request without a valid token is answered 403 at once and its
  connection closed (`app.py`), so a client without a token holds a connection only while it sends
  headers, and that is bounded above. uvicorn's `limit_concurrency` (`LIMIT_CONCURRENCY`) is left as
  the last bound on connections and requests, far above `PENDING_TOTAL` plus every page the roles
  allow (`hub.ROLE_LIMITS`): the rest of it is kept for the holders of tokens.

Simplification: the caps count the socket's peer address. Behind a reverse proxy every connection
comes from the proxy, so the per-address cap is the total cap there; the proxy's own header timeout
(e.g. nginx's ``client_header_timeout``) and connection limits are the first defence then, these
the second.

**A flooding page** (`FairWebSocketsProtocol`, uvicorn's websockets-sansio protocol). uvicorn reads
up to 256 KiB from a socket at a time and parses every message in it at once; the page's task then
takes them all in without yielding: an operator's flood (tens of thousands of messages a second)
held every other page behind it, the supervisor's ping and e-stop included, for hundreds of ms.
Here each connection's bytes are parsed `SLICE_BYTES` at a time, one slice per turn of the event
loop (every other connection's turn comes between), and at most `MESSAGES_PER_S` messages a second
on average (bursts of `MESSAGE_BURST`); past that its socket is not read (the sender's TCP window
fills: the flood slows the flooder, not the server). `MESSAGES_PER_S` is five times the hub's own
limit (`protocol.RateLimit`, 200 a second), which drops what a page sends beyond it: a page within
the hub's limit never meets this one. A page that keeps sending past it has the pong to the
server's ping (every 5 s) stuck behind its own backlog, and is closed after 5 s more (1011,
"keepalive ping timeout"); a dropped operator stops both tools, as any dropped operator does.

A page can also take **the direct lane** (`scope["extensions"]["roboscope.direct"]`,
the supervisor's, `app.py`): its messages are handed to the hub as soon as they are parsed, in the
server's read callback, in their order, never queued behind any other page's messages.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Any

import h11
import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

from roboscope_gym.remote import protocol as P

log = logging.getLogger("roboscope.remote")

#: seconds a connection has for a request's line and headers (from its opening or its last response)
HEADER_TIMEOUT_S = 5.0
#: connections of one address still sending their headers (one more closes its oldest)
PENDING_PER_CLIENT = 96
#: connections in all still sending their headers (one more closes the oldest)
PENDING_TOTAL = 256
#: uvicorn's bound on open connections and requests in progress (the last bound, see above)
LIMIT_CONCURRENCY = 512
#: a websocket's bytes parsed per turn of the event loop
SLICE_BYTES = 4096
#: a websocket's messages parsed per second on average, and at once
MESSAGES_PER_S = 1000.0
MESSAGE_BURST = 1000.0
#: bytes read from a websocket and not parsed yet beyond which its socket is not read
INBOX_BYTES = 64 * 1024
#: seconds a timed-out connection is still read (and what comes discarded) after its 408, before it
#: is closed: closing with the client's bytes unread would reset the connection, and the client could
#: lose the answer (a "lingering close", as nginx does)
LINGER_S = 2.0
#: the 408 a connection gets when its headers took too long
REQUEST_TIMEOUT = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
                   b"content-length: 36\r\n\r\nthe request's headers came too slow\n")


class Pending:
    """The connections still sending their request's headers, oldest first, counted by address."""

    def __init__(self, per_client: int = PENDING_PER_CLIENT, total: int = PENDING_TOTAL) -> None:
        self.per_client, self.total = per_client, total
        self.conns: dict[Any, str] = {}  # connection -> its address (insertion order: oldest first)
        self.count: dict[str, int] = {}
        self.timed_out = 0
        self.evicted = 0
        self._logged = 0.0

    def add(self, conn, addr: str) -> list:
        """Count `conn` in; returns the connections to close to make room (oldest first)."""
        self.conns[conn] = addr
        self.count[addr] = self.count.get(addr, 0) + 1
        out = []
        if self.count[addr] > self.per_client:
            out.append(next(c for c, a in self.conns.items() if a == addr))
        elif len(self.conns) > self.total:
            out.append(next(iter(self.conns)))
        return out

    def discard(self, conn) -> None:
        addr = self.conns.pop(conn, None)
        if addr is not None:
            self.count[addr] -= 1
            if not self.count[addr]:
                del self.count[addr]

    def note(self, why: str, addr: str, timeout_s: float = HEADER_TIMEOUT_S) -> None:
        if why == "evicted":
            self.evicted += 1
        else:
            self.timed_out += 1
        now = time.monotonic()
        if now - self._logged > 10.0:  # one line per 10 s: a slowloris does not flood the log
            self._logged = now
            log.warning("slow or unfinished HTTP requests closed (latest from %s): %d past the %.0f s header timeout, "
                        "%d to make room for newer ones, so far", addr, self.timed_out, timeout_s, self.evicted)


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a header deadline and bounded unfinished requests (see the
    module). `guarded_h11(pending)` makes the class a server uses (its `pending` shared by all its
    connections)."""

    pending: Pending
    header_timeout_s: float = HEADER_TIMEOUT_S

    def connection_made(self, transport) -> None:
        self._header_timer: asyncio.TimerHandle | None = None
        self._begun = False
        self._lingering = False
        super().connection_made(transport)
        self._await_headers()

    def _await_headers(self) -> None:
        if self.transport.is_closing():
            return
        self._begun = False
        addr = self.client[0] if self.client else "?"
        for old in self.pending.add(self, addr):
            old._give_up("evicted")
        if self._header_timer is None and not self.transport.is_closing():
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._give_up, "timed out")

    def _headers_in(self) -> None:
        self.pending.discard(self)
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _give_up(self, why: str) -> None:
        self._header_timer = None
        if self not in self.pending.conns:
            return
        self.pending.discard(self)
        self.pending.note(why, self.client[0] if self.client else "?", self.header_timeout_s)
        if self.transport.is_closing():
            return
        if why == "timed out" and self._begun:  # it began a request: say why it ends, then linger
            self._lingering = True
            self.transport.write(REQUEST_TIMEOUT)
            if self.transport.can_write_eof():
                self.transport.write_eof()
            self.loop.call_later(LINGER_S, self.transport.close)
        else:  # an idle kept-alive one, or one closed to make room: closed at once
            self.transport.close()

    def data_received(self, data: bytes) -> None:
        if self._lingering:
            return  # answered 408: what still comes is read and dropped until the close
        waiting = self in self.pending.conns
        if waiting and data:
            self._begun = True
        super().data_received(data)
        if waiting and (self.conn.their_state is not h11.IDLE or self.transport.get_protocol() is not self):
            self._headers_in()  # the headers are in (or it became a websocket, or failed and closed)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing() and self.conn.their_state is h11.IDLE:
            self._await_headers()  # kept alive: the next request's headers have their own deadline

    def connection_lost(self, exc: Exception | None) -> None:
        self._headers_in()
        super().connection_lost(exc)


def guarded_h11(pending: Pending | None = None, header_timeout_s: float = HEADER_TIMEOUT_S) -> type[GuardedH11Protocol]:
    """The HTTP protocol class for one server (`uvicorn.Config(http=...)`), its connections
    counted in `pending` (a new `Pending` by default)."""
    return type("GuardedH11Protocol", (GuardedH11Protocol,),
                {"pending": pending if pending is not None else Pending(), "header_timeout_s": header_timeout_s})


class _Budget:
    """A token bucket that may go into debt: `take(n)` after parsing n messages, `wait()` the
    seconds until the next message may be parsed (0: now)."""

    def __init__(self, rate: float, burst: float, clock: Callable[[], float]) -> None:
        self.rate, self.burst, self.clock = rate, burst, clock
        self.tokens, self.t = burst, clock()

    def _refill(self) -> None:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now

    def take(self, n: int) -> None:
        self._refill()
        self.tokens -= n

    def wait(self) -> float:
        self._refill()
        return 0.0 if self.tokens >= 1.0 else (1.0 - self.tokens) / self.rate


class FairWebSocketsProtocol(WebSocketsSansIOProtocol):
    """uvicorn's websockets-sansio protocol that parses a connection's bytes a slice per turn of the
    event loop, at most `MESSAGES_PER_S` messages a second, and offers the direct lane (see the
    module)."""

    messages_per_s: float = MESSAGES_PER_S
    message_burst: float = MESSAGE_BURST

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._inbox = bytearray()
        self._feeding: asyncio.Handle | None = None
        self._throttled = False
        self._budget = _Budget(self.messages_per_s, self.message_burst, self.loop.time)
        self._parsed = 0
        self.direct: Callable[[str | bytes], None] | None = None

    def handle_connect(self, event) -> None:
        super().handle_connect(event)
        if getattr(self, "scope", None) is not None:
            self.scope["extensions"]["roboscope.direct"] = {"set": self._take_direct}

    def _take_direct(self, handler: Callable[[str | bytes], None]) -> None:
        self.direct = handler

    def data_received(self, data: bytes) -> None:
        self._inbox += data
        if len(self._inbox) > INBOX_BYTES and not self._throttled:
            self._throttled = True
            self.transport.pause_reading()
        if self._feeding is None:
            self._feed()

    def _feed(self) -> None:
        self._feeding = None
        if self.disconnected:
            self._inbox.clear()
            return
        if self._inbox:
            wait = self._budget.wait()
            if wait > 0.0:  # over its rate: parse nothing more until a message is due, read nothing meanwhile
                if not self._throttled:
                    self._throttled = True
                    self.transport.pause_reading()
                self._feeding = self.loop.call_later(wait, self._feed)
                return
            chunk = bytes(self._inbox[:SLICE_BYTES])
            del self._inbox[:SLICE_BYTES]
            before = self._parsed
            super().data_received(chunk)
            self._budget.take(self._parsed - before)
        if self._inbox:  # the rest after every other connection's turn
            self._feeding = self.loop.call_soon(self._feed)
        elif self._throttled:
            self._throttled = False
            if not self.read_paused:  # else the page's task resumes reading once it took its messages
                self.transport.resume_reading()

    def send_receive_event_to_app(self) -> None:
        self._parsed += 1
        if self.direct is None or self.close_sent:
            super().send_receive_event_to_app()
            return
        data = self.frames[0] if len(self.frames) == 1 else b"".join(self.frames)
        self.frames = []
        try:
            self.direct(data.decode() if self.curr_msg_data_type == "text" else data)
        except UnicodeDecodeError:
            self.direct(data)  # the hub refuses it as not text, as it refuses a binary message
        except Exception:  # a message never takes the server down
            log.exception("a message on the direct lane failed")

    def connection_lost(self, exc: Exception | None) -> None:
        if self._feeding is not None:
            self._feeding.cancel()
            self._feeding = None
        self._inbox.clear()
        super().connection_lost(exc)


def uvicorn_config(app, pending: Pending | None = None, **overrides) -> uvicorn.Config:
    """The console's uvicorn settings: these protocols, the message size, the websocket's pings,
    `LIMIT_CONCURRENCY` (`overrides` replace any, for a test)."""
    settings: dict[str, Any] = dict(
        http=guarded_h11(pending), ws=FairWebSocketsProtocol, ws_max_size=4 * P.MAX_MESSAGE_BYTES,
        ws_ping_interval=5.0, ws_ping_timeout=5.0, ws_per_message_deflate=False, log_level="warning",
        server_header=False, date_header=False, limit_concurrency=LIMIT_CONCURRENCY, timeout_graceful_shutdown=2,
        proxy_headers=True, forwarded_allow_ips="127.0.0.1", lifespan="on")
    settings.update(overrides)
    return uvicorn.Config(app, **settings)
