"""The console against slow and flooding clients (`remote.guard`): a real uvicorn server on loopback
with the console's settings (`guard.uvicorn_config`) and its web app over a hub (no session, no
simulation), raw sockets for the slow clients, a separate process for the flooder. Every check is
of order or of an upper bound a loaded machine meets, never of a short wall time."""

from __future__ import annotations

import asyncio
import json
import select
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest
import uvicorn
from websockets.sync.client import connect

from roboscope_gym.remote import guard
from roboscope_gym.remote.app import create_app
from roboscope_gym.remote.device import WebKeyboard
from roboscope_gym.remote.hub import Hub
from roboscope_gym.remote.serve import _bind
from roboscope_gym.remote.settings import new_tokens

SLOW = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "


class Server:
    """The console's web server over a bare hub, in a thread."""

    def __init__(self, header_timeout_s: float = guard.HEADER_TIMEOUT_S) -> None:
        self.hub = Hub(WebKeyboard(0.1), new_tokens(), {"task": "t"})
        self.pending = guard.Pending()
        self.sock = _bind("127.0.0.1", 0)
        self.port = self.sock.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        config = guard.uvicorn_config(create_app(self.hub), http=guard.guarded_h11(self.pending, header_timeout_s),
                                      lifespan="off")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        t_end = time.monotonic() + 30
        while not self.server.started:
            assert time.monotonic() < t_end, "the server did not start"
            time.sleep(0.02)

    def _run(self) -> None:
        async def main() -> None:
            self.hub.loop = asyncio.get_running_loop()
            await self.server.serve(sockets=[self.sock])

        asyncio.run(main())

    def url(self, role: str, path: str = "/") -> str:
        return f"{self.base}{path}?token={self.hub.tokens[role]}"

    def ws(self, role: str) -> str:
        return self.url(role, "/ws").replace("http://", "ws://")

    def close(self) -> None:
        self.server.should_exit = True
        self.thread.join(30)
        self.sock.close()


@pytest.fixture
def server():
    s = Server()
    yield s
    s.close()


def _slow(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(SLOW)
    return s


RESET = b"(reset)"


def _closed(s: socket.socket, timeout: float, got: bytearray | None = None) -> bytes | None:
    """What the server sent before closing `s`, if it closed it within `timeout` s (None: still
    open; `got` keeps what came meanwhile, for the next call). A close with bytes of ours still
    unread at the server is a reset, which may discard its answer: `RESET`."""
    got = bytearray() if got is None else got
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        r, _, _ = select.select([s], [], [], 0.1)
        if r:
            try:
                data = s.recv(4096)
            except ConnectionResetError:
                return bytes(got) or RESET
            if not data:
                return bytes(got)
            got += data
    return None


def _hello(srv: Server, role: str = "observer") -> str:
    with connect(srv.ws(role), origin=srv.base, open_timeout=20) as c:
        return json.loads(c.recv(timeout=20))["type"]


def test_pending_connections_make_room_by_closing_the_oldest():
    p = guard.Pending(per_client=2, total=3)
    assert p.add("a1", "A") == [] and p.add("a2", "A") == []
    assert p.add("a3", "A") == ["a1"]  # the address's oldest
    p.discard("a1")
    assert p.add("b1", "B") == []
    assert p.add("c1", "C") == ["a2"]  # the oldest of all
    p.discard("a2")
    assert p.count == {"A": 1, "B": 1, "C": 1}


def test_slow_partial_connections_do_not_lock_token_holders_out(server):
    # more than uvicorn's old limit_concurrency (64) and than one address may keep waiting (96):
    # partial requests without a token, every one accepted before the page's request below
    n = guard.PENDING_PER_CLIENT + 44
    socks = [_slow(server.port) for _ in range(n)]
    try:
        try:
            with urllib.request.urlopen(server.url("operator"), timeout=20) as r:
                status, body = r.status, r.read()
        except urllib.error.HTTPError as e:
            status, body = e.code, e.read()
        assert status == 200 and b"<html" in body.lower(), (status, body[:200])
        assert _hello(server) == "hello"
        # the oldest made room for the newer ones: closed at once, long before their deadline
        for s in socks[: n - guard.PENDING_PER_CLIENT]:
            assert _closed(s, guard.HEADER_TIMEOUT_S / 2) is not None
        # as did the next oldest for the page's and the websocket's own connections
        extra = server.pending.evicted - (n - guard.PENDING_PER_CLIENT)
        assert 0 <= extra <= 2, extra
        # and every other slow one is closed once its deadline has passed, with a 408
        for i, s in enumerate(socks[n - guard.PENDING_PER_CLIENT:]):
            got = _closed(s, guard.HEADER_TIMEOUT_S + 30.0)
            assert got is not None and (i < extra or got.startswith(b"HTTP/1.1 408") or got == RESET), (i, got)
        assert server.pending.conns == {}
    finally:
        for s in socks:
            s.close()


def test_a_trickle_of_bytes_does_not_extend_the_header_deadline_nor_does_keeping_alive():
    srv = Server(header_timeout_s=1.0)
    try:
        s = _slow(srv.port)
        t0 = time.monotonic()
        got, seen = None, bytearray()
        while got is None and time.monotonic() - t0 < 30:
            s.send(b"a")  # a byte every 0.2 s: each one would reset an idle timer
            got = _closed(s, 0.2, seen)
        assert got is not None and (got.startswith(b"HTTP/1.1 408") or got == RESET), got
        assert time.monotonic() - t0 >= 0.9  # not before its deadline
        s.close()
        # a kept-alive connection: its next request's headers have a deadline of their own
        k = socket.create_connection(("127.0.0.1", srv.port), timeout=10)
        k.sendall(f"GET /api/state?token={srv.hub.tokens['observer']} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
        first = b""
        while b"\r\n\r\n" not in first:
            first += k.recv(4096)
        assert first.startswith(b"HTTP/1.1 200")
        k.sendall(SLOW)
        t0 = time.monotonic()
        got, seen = None, bytearray()
        while got is None and time.monotonic() - t0 < 30:
            k.send(b"a")
            got = _closed(k, 0.2, seen)
        assert got is not None and (b"408" in got or got == RESET), got
        k.close()
    finally:
        srv.close()


def test_a_request_without_a_token_is_answered_403_and_its_connection_closed(server):
    s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
    got = _closed(s, 30.0)
    s.close()
    assert got is not None and got.startswith(b"HTTP/1.1 403"), got
    head = got.split(b"\r\n\r\n")[0].lower()
    assert b"connection: close" in head, head


FLOOD = ("import sys; from roboscope_gym.bench.serve_attack import flood_main; "
         "flood_main(sys.argv[1], sys.argv[2], float(sys.argv[3]))")


def test_the_supervisors_estop_is_not_queued_behind_an_operators_flood(server):
    """Order, not time: after the supervisor sent its e-stop, fewer than `n_after` of the flooding
    operator's messages reach the hub before the e-stop does (the server took in ~10,000, a whole
    256 KiB read, before it even read the supervisor's socket); and the flooder's messages reach the
    hub at no more than the websocket's rate (an upper bound a busy machine meets)."""
    n_after = 500
    events: list[tuple[str, str, float]] = []  # (role, text, when) as each message reaches the hub
    receive = server.hub.receive

    def at_hub(page, raw):
        events.append((page.role, raw if isinstance(raw, str) else "", time.perf_counter()))
        receive(page, raw)

    server.hub.receive = at_hub  # the app looks it up at each message
    seconds = 8.0
    p = subprocess.Popen([sys.executable, "-c", FLOOD, server.ws("operator"), server.base, str(seconds)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert p.stdin is not None and p.stdout is not None
    sent_at = []
    try:
        assert p.stdout.readline().strip() == "ready"
        with connect(server.ws("supervisor"), origin=server.base, open_timeout=20) as sup:
            p.stdin.write("go\n")
            p.stdin.flush()
            t_flood = time.monotonic()
            time.sleep(1.0)  # the flood is on
            while time.monotonic() - t_flood < seconds - 2.0:
                for text, on in (('{"type":"estop"}', True), ('{"type":"release_estop"}', False)):
                    if on:
                        sent_at.append(time.perf_counter())
                    sup.send(text)
                    t_end = time.monotonic() + 120
                    while bool(server.hub.estop_by) != on:
                        assert time.monotonic() < t_end, f"{text} was not acted on"
                        time.sleep(0.01)
                time.sleep(0.3)
            window = time.monotonic() - t_flood
            flooded = sum(1 for who, _, _ in events if who == "operator")
        out = json.loads(p.stdout.readline())
        p.wait(30)
    finally:
        if p.poll() is None:
            p.kill()
    bound = guard.MESSAGES_PER_S * (window + 1.0) + guard.MESSAGE_BURST
    assert out["sent"] > 2 * bound, (out, bound)  # it did flood past the rate
    events = list(events)
    applied = [t for who, text, t in events if who == "supervisor" and text == '{"type":"estop"}']
    assert len(applied) == len(sent_at) >= 3, (len(applied), len(sent_at))
    after = [sum(1 for who, _, t in events if who == "operator" and t0 < t < t1)
             for t0, t1 in zip(sent_at, applied, strict=True)]
    assert max(after) < n_after, after
    # the flooder's messages reached the hub at no more than the websocket's rate and burst (plus
    # what was taken in after `window` was measured)
    assert flooded <= bound, (flooded, window)


def test_bench_serve_attack_refuses_an_unknown_attack_before_starting_anything(tmp_path):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    r = CliRunner().invoke(app, ["bench", "serve", "--attack", "slow", "--attack", "nope", "--out", str(tmp_path)])
    assert r.exit_code == 2, r.output
    assert "--attack 'nope': one of slow, flood" in r.output
    assert not (tmp_path / "serve_attack.json").exists()
