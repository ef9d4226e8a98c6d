"""`roboscope bench serve --attack`: the off-site console against a hostile client, on loopback.

Two attacks, each against a real console (`remote.serve.RemoteConsole` over the simulation, its
control loop running), every figure measured by the clients' own clocks (never the server's counters):

- **slow** (slowloris): `slow` raw sockets that send a partial request line and headers without a
  token and then trickle a byte every `trickle_s`; one that the server closes is opened again, so
  `slow` are held open all along. Meanwhile, once a second, a token holder asks for the page
  (``GET /?token=``: its status and time) and opens a websocket (the ``hello`` it must get). Reported:
  the page's answers (how many 200, how many not), the websockets opened, and how long the server
  held each slow connection before it closed it.
- **flood**: the operator's websocket from a separate process sends ``hb`` messages as fast as it
  can for `seconds`, while the supervisor (a websocket client in this process) pings every 50 ms and
  presses the emergency stop once a second (then releases it). Reported: the ping's round trip and
  the e-stop's press-to-shown time (from sending ``estop`` to the status that shows it), median and
  max, in a quiet phase before the flood and during it, and the flooder's message rate.

Writes ``serve_attack.json`` into `out`.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
from websockets.typing import Origin

from roboscope_gym.bench.provenance import stamp

ATTACKS = ("slow", "flood")
#: what a slow client sends first (no token, the headers never end), then one byte every trickle_s
SLOW_START = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "


def _stats(xs: list[float]) -> dict:
    return {"n": len(xs), "median": float(np.median(xs)) if xs else float("nan"),
            "max": float(max(xs)) if xs else float("nan")}


def _console(task: str, root: Path):
    # deferred: the console pulls in MuJoCo and FastAPI (~0.3 s); importing this module stays light
    from roboscope_gym.remote.serve import RemoteConsole, ServeConfig

    cfg = ServeConfig(task=task, port=0, root=root, episodes=1, episode_time_s=600.0, twin_fps=5.0, scorecard_s=0.0)
    return RemoteConsole(cfg).start()


def _ws_url(rc, role: str) -> str:
    return rc.base_url.replace("http://", "ws://") + f"/ws?token={rc.cfg.tokens[role]}"


# --- slow clients ------------------------------------------------------------------------------------


class SlowClients:
    """`n` slow partial requests kept open (a closed one is opened again) in a thread of their own."""

    def __init__(self, host: str, port: int, n: int, trickle_s: float) -> None:
        self.addr, self.n, self.trickle_s = (host, port), n, trickle_s
        self.open: dict[socket.socket, float] = {}  # socket -> when it was opened (monotonic s)
        self.held_s: list[float] = []  # how long each closed one was held open by the server
        self.refused = 0  # connections that could not even be opened
        self.opened = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="slow-clients", daemon=True)

    def start(self) -> SlowClients:
        self._fill()
        self._thread.start()
        return self

    def _fill(self) -> None:
        while len(self.open) < self.n and not self._stop.is_set():
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.settimeout(2.0)
            try:
                s.connect(self.addr)
                s.sendall(SLOW_START)
            except OSError:
                self.refused += 1
                s.close()
                time.sleep(0.01)
                continue
            s.setblocking(False)
            self.open[s] = time.monotonic()
            self.opened += 1

    def _closed(self, s: socket.socket) -> None:
        self.held_s.append(time.monotonic() - self.open.pop(s))
        s.close()

    def _run(self) -> None:
        next_byte = time.monotonic() + self.trickle_s
        while not self._stop.is_set():
            socks = list(self.open)
            readable, _, _ = select.select(socks, [], [], 0.05) if socks else ([], [], [])
            for s in readable:  # the server answered (a 408, a 503) or closed: either ends it
                try:
                    data = s.recv(4096)
                except OSError:
                    data = b""
                if not data or b"HTTP/1.1" in data:
                    self._closed(s)
            if time.monotonic() >= next_byte:
                next_byte += self.trickle_s
                for s in list(self.open):
                    try:
                        s.send(b"a")
                    except OSError:
                        self._closed(s)
            self._fill()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for s in list(self.open):
            s.close()


def _page(rc) -> tuple[int, float]:
    """A token holder asks for the page: (HTTP status, seconds); status 0 when no answer came."""
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(rc.urls["observer"], timeout=10) as r:
            r.read()
            code = r.status
    except urllib.error.HTTPError as e:
        code = e.code
    except OSError:
        code = 0
    return code, time.perf_counter() - t0


def _hello(rc, role: str = "instructor") -> bool:
    try:
        with connect(_ws_url(rc, role), origin=rc.base_url, open_timeout=10) as c:
            return json.loads(c.recv(timeout=10))["type"] == "hello"
    except (OSError, ConnectionClosed, TimeoutError, ValueError, KeyError):  # no hello: counted as such
        return False


def run_slow(rc, n: int = 70, seconds: float = 30.0, trickle_s: float = 2.0) -> dict:
    host, port = rc.socket.getsockname()[:2]
    before = [_page(rc) for _ in range(3)]
    slow = SlowClients(host, port, n, trickle_s).start()
    time.sleep(1.0)  # the slow connections are in
    pages: list[tuple[int, float]] = []
    hellos: list[bool] = []
    held_open: list[int] = []
    t_end = time.monotonic() + seconds
    try:
        while time.monotonic() < t_end:
            held_open.append(len(slow.open))
            pages.append(_page(rc))
            hellos.append(_hello(rc))
            time.sleep(1.0)
    finally:
        slow.stop()
    codes = [c for c, _ in pages]
    return {"slow_connections": n, "trickle_s": trickle_s, "seconds": seconds,
            "page_before": [c for c, _ in before],
            "page": {"asked": len(pages), "ok": codes.count(200), "statuses": sorted(set(codes)),
                     "time_ms": _stats([1e3 * t for c, t in pages if c == 200])},
            "websocket": {"opened": len(hellos), "hello": sum(hellos)},
            "slow_held_s": _stats(slow.held_s), "slow_opened": slow.opened, "slow_refused": slow.refused,
            "slow_open_when_asked": _stats([float(x) for x in held_open])}


# --- the operator's flood ----------------------------------------------------------------------------


def _flood_once(url: str, origin: str, until: list[float], seconds: float) -> tuple[int, dict]:
    """One connection of the flooder: messages sent until ``until[0]`` (set at the word go, a line on
    stdin, on the first connection) or until the server closed it."""
    with connect(url, origin=Origin(origin), open_timeout=30, max_size=2**24) as ws:
        stop = threading.Event()

        def drain() -> None:  # read what the server sends, so that its writes never block on us
            while not stop.is_set():
                try:
                    ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return

        threading.Thread(target=drain, daemon=True).start()
        if until[0] == float("inf"):
            print("ready", flush=True)
            sys.stdin.readline()
            until[0] = time.perf_counter() + seconds
        t0, sent = time.perf_counter(), 0
        msg = '{"type":"hb","t":1}'
        closed: dict[str, Any] = {}
        try:
            while time.perf_counter() < until[0]:
                for _ in range(100):
                    ws.send(msg)
                sent += 100
        except ConnectionClosed as e:  # the server closed the flooder's socket
            closed = {"after_s": time.perf_counter() - t0, "code": e.rcvd.code if e.rcvd else None,
                      "reason": e.rcvd.reason if e.rcvd else ""}
        stop.set()
    return sent, closed


def flood_main(url: str, origin: str, seconds: float) -> None:
    """The flooder (run in its own process): the operator's websocket sending ``hb`` as fast as it
    can for `seconds` from the word go (a line on stdin), connecting again whenever the server
    closes it; prints what it sent and each close as JSON."""
    until = [float("inf")]
    sent, closes = 0, []
    while True:
        try:
            n, closed = _flood_once(url, origin, until, seconds)
        except (OSError, ConnectionClosed):  # refused meanwhile (the operator's slot not free yet): again
            time.sleep(0.05)
            continue
        sent += n
        if not closed or time.perf_counter() >= until[0]:
            break
        closes.append(closed)
    print(json.dumps({"sent": sent, "seconds": seconds, "closes": closes}), flush=True)


class Supervisor:
    """The supervisor's page without a browser: pings every 50 ms, and `estop_cycle` presses the
    emergency stop, waits for the status that shows it, releases it and waits for that too."""

    def __init__(self, rc) -> None:
        self.t0 = time.perf_counter()
        self.ws = connect(_ws_url(rc, "supervisor"), origin=rc.base_url, open_timeout=30, max_size=2**24)
        self.rtt: list[tuple[float, float]] = []  # (when, ms)
        self.estop: str | None = None
        self.seen = threading.Condition()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._reader, daemon=True),
                         threading.Thread(target=self._pinger, daemon=True)]
        for t in self._threads:
            t.start()

    def now_ms(self) -> float:
        return 1e3 * (time.perf_counter() - self.t0)

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:
                return
            if isinstance(msg, bytes):
                continue
            m = json.loads(msg)
            if m["type"] == "pong":
                self.rtt.append((time.perf_counter(), self.now_ms() - m["t"]))
            elif m["type"] == "status":
                with self.seen:
                    self.estop = m.get("estop")
                    self.seen.notify_all()

    def _pinger(self) -> None:
        while not self._stop.is_set():
            self.ws.send(json.dumps({"type": "ping", "t": self.now_ms()}))
            time.sleep(0.05)

    def _until(self, on: bool, timeout: float = 10.0) -> bool:
        with self.seen:
            return self.seen.wait_for(lambda: bool(self.estop) == on, timeout)

    def estop_cycle(self) -> float:
        """One press: ms from sending ``estop`` to the status showing it (nan if it never did)."""
        self._until(False)
        t0 = time.perf_counter()
        self.ws.send('{"type":"estop"}')
        shown = self._until(True)
        dt = 1e3 * (time.perf_counter() - t0) if shown else float("nan")
        self.ws.send('{"type":"release_estop"}')
        self._until(False)
        return dt

    def close(self) -> None:
        self._stop.set()
        self.ws.close()
        for t in self._threads:
            t.join(2.0)


def _phase(sup: Supervisor, seconds: float) -> dict:
    t_start = time.perf_counter()
    presses = []
    while time.perf_counter() - t_start < seconds:
        presses.append(sup.estop_cycle())
        time.sleep(max(0.0, 1.0 - (time.perf_counter() - t_start) % 1.0))
    t_end = time.perf_counter()
    rtt = [ms for t, ms in sup.rtt if t_start <= t <= t_end]
    shown = [x for x in presses if x == x]
    return {"ping_ms": _stats(rtt), "estop_shown_ms": _stats(shown), "estop_presses": len(presses),
            "estop_never_shown": len(presses) - len(shown)}


def run_flood(rc, seconds: float = 15.0, quiet_s: float = 5.0) -> dict:
    sup = Supervisor(rc)
    try:
        quiet = _phase(sup, quiet_s)
        code = ("import sys; from roboscope_gym.bench.serve_attack import flood_main; "
                "flood_main(sys.argv[1], sys.argv[2], float(sys.argv[3]))")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        p = subprocess.Popen([sys.executable, "-c", code, _ws_url(rc, "operator"), rc.base_url, str(seconds)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        assert p.stdin is not None and p.stdout is not None
        try:
            if p.stdout.readline().strip() != "ready":
                raise TimeoutError("the flooding client did not connect to the console (its error is above)")
            dropped0 = rc.hub.dropped_total
            p.stdin.write("go\n")
            p.stdin.flush()
            time.sleep(0.5)  # the flood is on
            flood = _phase(sup, seconds - 1.0)
            out = p.stdout.readline()
            p.wait(30)
        finally:
            if p.poll() is None:
                p.kill()
        sent = json.loads(out)
    finally:
        sup.close()
    return {"seconds": seconds, "quiet": quiet, "flood": flood, "flooder_sent": sent["sent"],
            "flooder_rate_per_s": sent["sent"] / max(sent["seconds"], 1e-9),
            "flooder_closed": sent["closes"],
            "server_dropped": rc.hub.dropped_total - dropped0}


# --- both ----------------------------------------------------------------------------------------------


def run_all(out: Path, task: str = "peg_transfer", attacks=ATTACKS, slow: int = 70, seconds: float = 15.0) -> dict:
    bad = [a for a in attacks if a not in ATTACKS]
    if bad:
        raise ValueError(f"--attack {bad[0]!r}: one of {', '.join(ATTACKS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    res: dict[str, Any] = {"task": task, "loadavg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        with console.status("the console starts (a while: the simulation and LeRobot's writer load)"):
            rc = _console(task, Path(tmp) / "session")
        try:
            if "slow" in attacks:
                with console.status(f"{slow} slow partial connections for {2 * seconds:.0f} s"):
                    res["slow"] = run_slow(rc, n=slow, seconds=2 * seconds)
            if "flood" in attacks:
                with console.status(f"the operator floods for {seconds:.0f} s"):
                    res["flood"] = run_flood(rc, seconds=seconds)
        finally:
            rc.stop()
    (out / "serve_attack.json").write_text(json.dumps(stamp(res), indent=2, allow_nan=True))
    if "slow" in res:
        s = res["slow"]
        t = Table(title=f"{s['slow_connections']} slow partial connections (a byte every {s['trickle_s']:.0f} s), "
                        "loopback")
        for col in ("page 200s", "page ms (median / max)", "websocket hellos", "slow ones held s (median / max)",
                    "slow ones opened"):
            t.add_column(col, justify="right")
        p = s["page"]
        t.add_row(f"{p['ok']} of {p['asked']} {p['statuses']}",
                  f"{p['time_ms']['median']:.1f} / {p['time_ms']['max']:.1f}",
                  f"{s['websocket']['hello']} of {s['websocket']['opened']}",
                  f"{s['slow_held_s']['median']:.1f} / {s['slow_held_s']['max']:.1f}", str(s["slow_opened"]))
        console.print(t)
    if "flood" in res:
        f = res["flood"]
        t = Table(title=f"the operator floods ({f['flooder_rate_per_s']:.0f} messages/s) while the supervisor "
                        "pings and presses the e-stop")
        for col in ("phase", "ping ms (median / max)", "e-stop shown ms (median / max)", "presses (never shown)"):
            t.add_column(col, justify="right")
        for name in ("quiet", "flood"):
            q = f[name]
            t.add_row(name, f"{q['ping_ms']['median']:.1f} / {q['ping_ms']['max']:.1f}",
                      f"{q['estop_shown_ms']['median']:.1f} / {q['estop_shown_ms']['max']:.1f}",
                      f"{q['estop_presses']} ({q['estop_never_shown']})")
        console.print(t)
        codes = sorted({f"{c['code']} {c['reason']}".strip() for c in f["flooder_closed"]})
        console.print(f"the server closed the flooder's socket {len(f['flooder_closed'])} time(s)"
                      + (f" ({'; '.join(codes)}); it connected again each time" if codes else ""))
    console.print(f"wrote {out}/serve_attack.json")
    return res
