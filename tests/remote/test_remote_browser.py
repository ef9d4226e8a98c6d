"""The off-site console end to end: `RemoteConsole` over the simulation on loopback, its page in
Debian's Chromium driven by Playwright (the system browser; Playwright's own download is never
used), and plain HTTP and websocket clients for what a browser would not send.

The tools' motion is checked in the twin's state (`env.tool_tip`), read from this thread while the
console's loop runs. Images are small (120 x 160) to keep the loop's CPU on a 2-core machine; the
benchmark (`roboscope bench serve`) measures the real size. One console serves the whole module:
each test opens and closes its own pages, and leaves the lock free and the emergency stop off.
"""

import json
import os
import shutil
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import CHROMIUM, playwright_or_skip

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("remote_browser")]

# several pages share this one browser: a page behind another would have its timers (the heartbeat)
# throttled to 1 Hz and go stale, as it must in a real browser; here each page stands for a person
# at a machine of their own, so background throttling is off
ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-extensions",
        "--no-first-run", "--disable-dev-shm-usage", "--mute-audio", "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding", "--disable-backgrounding-occluded-windows"]
WATCHDOG_S = 0.1


@pytest.fixture(scope="module")
def console():
    from roboscope_gym.remote.serve import RemoteConsole, ServeConfig

    tmp = Path(tempfile.mkdtemp(prefix="roboscope-console-"))
    cfg = ServeConfig(task="peg_transfer", port=0, root=tmp / "session", trainee="remote-test", episodes=12,
                      episode_time_s=600.0, image_size=(120, 160), twin_size=(120, 160), twin_fps=2.0,
                      scorecard_s=1.0)
    interval = sys.getswitchinterval()
    rc = RemoteConsole(cfg).start()
    yield rc
    rc.stop()
    shutil.rmtree(tmp, ignore_errors=True)
    # nothing of the console stays behind for the tests after it (they share the process)
    assert sys.getswitchinterval() == interval
    left = [t.name for t in threading.enumerate() if t.name.startswith("roboscope-") and t.is_alive()]
    assert left == [], left


@pytest.fixture(scope="module")
def browser(console):
    pw = playwright_or_skip("the browser tests")
    with pw.sync_playwright() as p:
        before = set(_descendants(os.getpid()))  # e.g. multiprocessing's resource tracker: it stays
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()
    _wait_for_no_new_children(before, 30.0)


def _descendants(pid: int) -> list[int]:
    """The processes below `pid` (Linux /proc)."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            kids.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.append(k)
            todo.append(k)
    return out


def _wait_for_no_new_children(before: set[int], timeout: float) -> None:
    # Chromium's processes wind down after the browser closes; the tests after this module (real-time
    # loops among them) run on the same two cores
    t_end = time.monotonic() + timeout
    while set(_descendants(os.getpid())) - before:
        assert time.monotonic() < t_end, f"Chromium's processes outlived the browser: {set(_descendants(os.getpid())) - before}"
        time.sleep(0.1)


class Page:
    """One console page in the browser, with its console errors."""

    def __init__(self, browser, url: str, width: int = 1400):
        self.ctx = browser.new_context(viewport={"width": width, "height": 900})
        self.tab = self.ctx.new_page()
        self.errors: list[str] = []
        self.tab.on("console", lambda m: self.errors.append(f"{m.type}: {m.text}") if m.type == "error" else None)
        self.tab.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.tab.goto(url)

    def js(self, expr: str):
        return self.tab.evaluate(expr)

    def wait(self, expr: str, timeout: float = 60.0) -> None:
        # polled from here: the page's Content-Security-Policy forbids Playwright's eval-based waits;
        # the bound only says how long a failing test waits (a busy machine takes seconds)
        t_end = time.monotonic() + timeout
        while not self.js(expr):
            assert time.monotonic() < t_end, f"the page never reached {expr!r}"
            time.sleep(0.03)

    def close(self) -> None:
        self.ctx.close()


@pytest.fixture
def pages(browser, console):
    opened: list[Page] = []

    def open_page(role: str, width: int = 1400) -> Page:
        p = Page(browser, console.urls[role], width)
        opened.append(p)
        return p

    yield open_page
    for p in opened:
        p.close()
    # every page gone: the lock is free again for the next test
    t_end = time.monotonic() + 60
    while console.hub.pages and time.monotonic() < t_end:
        time.sleep(0.05)
    assert not console.hub.estop_by


def _running(console, page: Page) -> None:
    """The episode runs (pressing Start if the console waits for it)."""
    page.wait("window.roboscope.status && ['ready', 'running'].includes(window.roboscope.status.phase)", 120)
    if page.js("window.roboscope.status.phase") == "ready":
        page.tab.click("#start")
    page.wait("window.roboscope.status.phase === 'running'", 60)
    page.wait("window.roboscope.status.driver === window.roboscope.page")


def _tips(console) -> np.ndarray:
    env = console.env
    return np.array([env.tool_tip(0), env.tool_tip(1)])


class _Polls:
    """The loop's polls of the console's device, recorded by the loop's thread as they happen:
    (the device's clock at the poll, the driver's newest message then (its server receive time,
    on the same clock), whether the poll stopped the tools (stale input or a hold), the tips)."""

    def __init__(self, console, monkeypatch):
        dev, self.rows = console.device, []
        poll = dev.poll

        def recorded(view=None):
            t, newest = dev.clock(), dev._sample
            inp = poll(view)
            self.rows.append((t, newest, dev.stale or bool(inp.hold), _tips(console)))
            return inp

        monkeypatch.setattr(dev, "poll", recorded)


def _stopped_in_time(console, polls: _Polls, t0: float, tool: int = 0, after: int = 25) -> None:
    """From `t0` (the device's clock) on, the loop stopped the tools no later than its first poll
    a watchdog period after the driver's last message reached the server, and `tool`, moving until
    then, stood still within 50 ms of ticks after that (the stop's own ramp). The loop's time, not
    this thread's: on a busy machine the page's messages, the server, the loop and this thread
    are all late, by different amounts."""
    wd = console.device.watchdog_s
    settle = round(0.05 / console.env.cfg.control.dt)
    t_end = time.monotonic() + 60
    while True:  # the stop, and `after` more polls
        rows = list(polls.rows)
        i0 = next((i for i, r in enumerate(rows) if r[0] >= t0), len(rows))
        s = next((i for i in range(i0, len(rows)) if rows[i][2]), None)
        if s is not None and len(rows) - s > after:
            break
        assert time.monotonic() < t_end, f"the tools were not stopped: {len(rows) - i0} polls since the event"
        time.sleep(0.01)
    newest = max(r[1] for r in rows[: s + 1])  # the driver's last message before the stop
    late = [round(r[0] - newest, 4) for r in rows[i0:s] if r[0] - newest > wd]
    assert not late, f"polls {late} s after the driver's last message left the tools moving (watchdog {wd} s)"
    tip = rows[-1][3][tool]
    # moving before the stop: over the 50 polls before it (on a loaded machine a late message may have
    # had the watchdog hold the tool for some of them: it was driven again since, or the check fails)
    assert np.linalg.norm(rows[s][3][tool] - rows[max(0, s - 50)][3][tool]) > 1e-4, "the tool was not moving"
    moved = [float(np.linalg.norm(r[3][tool] - tip)) for r in rows[s:]]
    assert max(moved[settle:]) < 5e-5, (f"the tool still moved {settle} ticks after the stop ({rows[s][0] - t0:.3f} s "
                                        f"after the event); its distance from where it stopped, tick by tick: {moved}")


def _ticks(console, n: int, timeout: float = 60.0) -> None:
    """Wait until the loop ran `n` more control ticks (motion is in the loop's time: on a loaded
    machine it may run slower than the wall clock)."""
    start = console.env.runtime.ticks
    t_end = time.monotonic() + timeout
    while console.env.runtime.ticks - start < n:
        assert time.monotonic() < t_end, f"the loop ran {console.env.runtime.ticks - start} of {n} ticks in {timeout} s"
        time.sleep(0.005)


def _focus(page: Page, console) -> None:
    """The page that types has the focus and is in front (a page behind another releases its keys
    and its heartbeat slows down, as it must); if it drives, its input is fresh again."""
    page.tab.bring_to_front()
    page.wait("document.visibilityState === 'visible' && document.hasFocus()")
    if console.device.driver == page.js("window.roboscope.page"):
        t_end = time.monotonic() + 60
        fresh_since = None
        while True:  # fresh for 0.2 s running: its heartbeats come at their rate again
            now = time.monotonic()
            if console.device.stale:
                fresh_since = None
            elif fresh_since is None:
                fresh_since = now
            elif now - fresh_since > 0.2:
                break
            assert now < t_end, "the page's input stayed stale"
            time.sleep(0.01)


def _arrived(console, key: str, down: bool, heard: bool) -> None:
    """The key's way to the server: until the device has it down (or up); for a key the server
    must not hear, the time it takes on an idle machine."""
    if not heard:
        time.sleep(0.05)
        return
    t_end = time.monotonic() + 60
    while (key in console.device.state.down) != down:
        assert time.monotonic() < t_end, f"the server never had {key!r} {'down' if down else 'up'}"
        time.sleep(0.002)


def _driving(page: Page, console, key: str, ticks: int) -> None:
    """The episode runs and `page` has held `key` down for `ticks` control ticks (and still does)."""
    _running(console, page)
    _focus(page, console)
    page.tab.keyboard.down(key)
    _arrived(console, key, True, heard=True)
    _ticks(console, ticks)


def _hold_key(page: Page, console, key: str, ticks: int = 40, heard: bool = True, until: float = 2.5e-3,
              most: int = 10) -> np.ndarray:
    """Hold `key` for `ticks` control ticks at the server (0.32 s at 125 Hz); the tips'
    displacement (m). `heard`: the server hears the page's keys (it drives, no emergency stop).
    On a loaded machine the page's messages come late and the input watchdog stops the tools in
    the gaps (its job; the degraded-link banner says so): a heard key is held on, `ticks` at a
    time and `most` times at the most, until some tip has moved `until` (m)."""
    _focus(page, console)
    a = _tips(console)
    page.tab.keyboard.down(key)
    _arrived(console, key, True, heard)
    _ticks(console, ticks)
    for _ in range(most - 1):
        if not heard or np.linalg.norm(_tips(console) - a, axis=1).max() > until:
            break
        _ticks(console, ticks)
    page.tab.keyboard.up(key)
    _arrived(console, key, False, heard)
    _ticks(console, 10)
    return _tips(console) - a


# --- loading, keys, the twin -------------------------------------------------------------------


def test_the_page_loads_without_errors_streams_both_views_and_moves_the_tool_the_right_way(console, pages, tmp_path):
    op = pages("operator")
    op.wait("window.roboscope.hello !== null && window.roboscope.stats.frames > 5 && window.roboscope.stats.twin_frames > 1")
    assert op.js("window.roboscope.role") == "operator"
    _running(console, op)
    # the task's next step, as the on-site window says it, in the colour of the tool it names
    op.wait("document.getElementById('guidance').textContent.includes('LEFT tool')")
    assert "lift the ringed object" in op.js("document.getElementById('guidance').textContent")
    assert op.js("getComputedStyle(document.getElementById('guidance')).color") == "rgb(70, 160, 255)"
    env = console.env
    axis0, axis1 = env.tool_axis(0).copy(), env.tool_axis(1).copy()
    d = _hold_key(op, console, "w", 60)  # W: the left tool in (along its shaft, into the box)
    assert float(d[0] @ axis0) > 2e-3, d  # mm of insertion
    assert np.linalg.norm(d[0] - (d[0] @ axis0) * axis0) < 0.2 * abs(d[0] @ axis0)  # along the shaft, not sideways
    assert np.linalg.norm(d[1]) < 1e-4  # the right tool stayed
    d = _hold_key(op, console, "k", 60)  # K: the right tool out
    assert float(d[1] @ axis1) < -2e-3 and np.linalg.norm(d[0]) < 1e-4
    # the page measured the key to the motion and back
    op.wait("window.roboscope.stats.acks >= 2 && window.roboscope.stats.input_motion.length >= 2")
    stats = op.js("window.roboscope.stats")
    assert all(0 < x < 1000 for x in stats["input_motion"]), stats["input_motion"]
    # the round trip includes the way back; the motion's time is the server's, put on the page's clock
    # with an offset taken from one ping, wrong by up to half that ping's round trip
    offset_error = max(stats["rtt"]) / 2
    assert np.median(stats["input_rtt"]) + offset_error >= np.median(stats["input_motion"]), stats
    op.wait("document.getElementById('latency').textContent.includes('fps')")
    shot = tmp_path / "console.png"
    op.tab.screenshot(path=str(shot))
    if os.environ.get("ROBOSCOPE_ARTEFACTS"):
        dest = Path(os.environ["ROBOSCOPE_ARTEFACTS"])
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, dest / "console.png")
    assert shot.stat().st_size > 20_000
    assert op.errors == []


def test_turning_the_twin_changes_its_picture(console, pages):
    obs = pages("observer")
    obs.wait("window.roboscope.stats.twin_frames > 1")
    before = obs.js("document.getElementById('twin').toDataURL()")
    box = obs.tab.locator("#twin").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    obs.tab.mouse.move(x, y)
    obs.tab.mouse.down()
    obs.tab.mouse.move(x + 150, y + 40, steps=5)
    obs.tab.mouse.up()
    n = obs.js("window.roboscope.stats.twin_frames")
    obs.wait(f"window.roboscope.stats.twin_frames > {n + 2}")
    assert obs.js("document.getElementById('twin').toDataURL()") != before
    page = console.hub.pages[obs.js("window.roboscope.page")]
    assert page.camera.azimuth != 90.0
    assert obs.errors == []


# --- roles ---------------------------------------------------------------------------------------


def test_a_second_operator_is_refused(console, pages):
    op = pages("operator")
    op.wait("window.roboscope.status && window.roboscope.status.driver === window.roboscope.page")
    second = pages("operator")
    second.wait("document.getElementById('banner').textContent.includes('refused')")
    assert "one operator at a time" in second.js("document.getElementById('banner').textContent")
    assert console.hub.pages[console.device.driver].role == "operator"
    assert sum(p.role == "operator" for p in console.hub.pages.values()) == 1


def test_the_supervisor_takes_the_lock_back_and_hands_it_back(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    _running(console, op)
    sup.wait("window.roboscope.status !== null")
    sup.tab.click("#take-lock")
    op.wait("window.roboscope.status.lock === 'supervisor'")
    d = _hold_key(op, console, "w", heard=False)  # the operator's keys are not heard
    assert np.linalg.norm(d) < 1e-4
    op.wait("[...document.querySelectorAll('#notices li')].some(li => li.textContent.includes('supervisor'))")
    d = _hold_key(sup, console, "w")  # the supervisor drives
    assert float(d[0] @ console.env.tool_axis(0)) > 1e-3
    sup.tab.click("#hand-back")
    op.wait("window.roboscope.status.driver === window.roboscope.page")
    d = _hold_key(op, console, "s")
    assert float(d[0] @ console.env.tool_axis(0)) < -1e-3, console.hub.overlay.get("safety")


def test_the_emergency_stop_holds_the_tools_until_the_supervisor_releases_it(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    _driving(op, console, "d", 20)
    op.tab.click("#estop")
    op.wait("window.roboscope.status.estop === 'operator'")
    _ticks(console, 3)
    a = _tips(console)
    op.tab.keyboard.up("d")
    d = _hold_key(op, console, "a", heard=False)  # nothing moves while it is on
    assert np.linalg.norm(_tips(console) - a) < 1e-4 and np.linalg.norm(d) < 1e-4
    assert op.tab.locator("#release").is_hidden()  # the operator has no release button
    op.js("window.roboscope.send({type: 'release_estop'})")  # nor may it send one
    op.wait("[...document.querySelectorAll('#notices li')].some(li => li.textContent.includes('only the supervisor'))")
    assert console.hub.estop_by == "operator"
    assert "EMERGENCY STOP" in op.js("document.getElementById('banner').textContent")
    sup.tab.click("#release")
    op.wait("window.roboscope.status.estop === ''")
    d = _hold_key(op, console, "a")  # a fresh key-down moves again
    assert np.linalg.norm(d[0]) > 1e-3, (d, console.hub.overlay.get("safety"), [(e.rule, e.level, e.message) for e in console.env.runtime.events])


# --- the watchdog ------------------------------------------------------------------------------


def test_a_dropped_socket_stops_the_tools_within_the_watchdog_period(console, pages, monkeypatch):
    op = pages("operator")
    polls = _Polls(console, monkeypatch)
    _driving(op, console, "w", 30)
    assert console.device.driver is not None and console.device.watchdog_s == WATCHDOG_S
    t_drop = console.device.clock()
    op.js("window.roboscope.ws.close()")  # the network goes (the page reconnects a second later)
    _stopped_in_time(console, polls, t_drop)
    op.tab.keyboard.up("w")
    op.wait("(window.roboscope.status.overlay.safety || []).some(([lv, t]) => t.includes('connection dropped'))")


def test_stale_input_stops_the_tools_and_only_a_fresh_key_down_moves_them(console, pages, monkeypatch):
    op = pages("operator")
    polls = _Polls(console, monkeypatch)
    _driving(op, console, "w", 30)
    # the page freezes for 400 ms (a stalled tab or network): no heartbeat, the key still held
    t_freeze = console.device.clock()
    op.tab.evaluate("setTimeout(() => { const t = performance.now(); while (performance.now() - t < 400) {} }, 0)")
    _stopped_in_time(console, polls, t_freeze)
    a = _tips(console)  # heartbeats are back and W is still down in the page: no motion without a new key-down
    _ticks(console, 40)
    assert np.linalg.norm(_tips(console) - a) < 1e-4
    op.tab.keyboard.up("w")
    d = _hold_key(op, console, "w")
    assert float(d[0] @ console.env.tool_axis(0)) > 1e-3


def test_losing_focus_releases_every_key(console, pages):
    op = pages("operator")
    _driving(op, console, "w", 20)
    op.js("window.dispatchEvent(new Event('blur'))")
    t_end = time.monotonic() + 60
    while console.device.state.down:  # the page's blur reached the server: every key is up
        assert time.monotonic() < t_end, console.device.state.down
        time.sleep(0.005)
    _ticks(console, 30)  # a released key ramps down (CommandScale.linear_accel: 0.15 s from full rate)
    a = _tips(console)
    _ticks(console, 40)
    assert np.linalg.norm(_tips(console) - a) < 1e-4
    op.tab.keyboard.up("w")


# --- security ----------------------------------------------------------------------------------


def _status(url: str, headers=None) -> int:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_a_wrong_or_missing_token_gets_403_everywhere(console):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    base = console.base_url
    good = console.cfg.tokens["observer"]
    assert _status(f"{base}/?token={good}") == 200
    assert _status(f"{base}/static/console.js?token={good}") == 200
    assert _status(f"{base}/api/state", {"Authorization": f"Bearer {good}"}) == 200
    for path in ("/", "/?token=", f"/?token={good[:-1]}", f"/?token={good}x", "/static/console.js", "/api/state",
                 "/static/console.css?token=nope", "/nothing-here", "/docs", "/openapi.json"):
        assert _status(base + path) == 403, path
    ws = base.replace("http://", "ws://")
    for token in ("", "nope", good[:-1]):
        with pytest.raises(InvalidStatus) as e:
            connect(f"{ws}/ws?token={token}", origin=base, open_timeout=10)
        assert e.value.response.status_code == 403
    for origin in (None, "http://evil.example", "null"):  # the right token from another site's page
        with pytest.raises(InvalidStatus) as e:
            connect(f"{ws}/ws?token={good}", origin=origin, open_timeout=10)
        assert e.value.response.status_code == 403
    with connect(f"{ws}/ws?token={good}", origin=base, open_timeout=10) as c:
        assert json.loads(c.recv(timeout=10))["type"] == "hello"


def test_malformed_and_flooding_messages_are_survived(console, pages):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    op = pages("operator")
    _running(console, op)
    before = console.hub.dropped_total
    ws = console.base_url.replace("http://", "ws://") + f"/ws?token={console.cfg.tokens['observer']}"
    junk = ["{bad", '{"type": "key", "key": "w", "down": true, "t": 1, "id": 1}', '{"type": "take_lock"}',
            '{"type": "hb", "t": NaN}', "[]", '{"type": "speed", "tool": 0, "value": 99}', "\x00" * 300]
    with connect(ws, origin=console.base_url, open_timeout=10) as c:
        for i in range(3000):  # a bounded flood from an observer
            c.send(junk[i % len(junk)])
        c.send(b"\x00\x01\x02")
        with pytest.raises(ConnectionClosed):  # a message beyond uvicorn's size limit closes that socket only
            c.send("x" * 20000)
            for _ in range(200):
                c.recv(timeout=5)
    # the operator's page floods too, from inside the browser
    op.js("for (let i = 0; i < 1000; i++) window.roboscope.ws.send(i % 2 ? '{\"type\":\"nope\"}' : 'garbage')")
    t_end = time.monotonic() + 60  # the server takes them in as its thread gets the time
    while console.hub.dropped_total - before <= 1000:
        assert time.monotonic() < t_end, console.hub.dropped_total - before
        time.sleep(0.05)
    # the console is still there: the state answers, the page streams, the operator still drives
    assert _status(f"{console.base_url}/api/state?token={console.cfg.tokens['instructor']}") == 200
    n = op.js("window.roboscope.stats.frames")
    op.wait(f"window.roboscope.stats.frames > {n + 5}")
    d = _hold_key(op, console, "w")
    assert float(d[0] @ console.env.tool_axis(0)) > 1e-3
    assert op.errors == []


# --- the episode's end: the scorecard, the scores, the dataset --------------------------------------


def test_an_ended_episode_is_saved_as_remote_and_scored_for_the_trainee_and_the_instructor(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    ins = pages("instructor")
    _running(console, op)
    _hold_key(op, console, "w")
    saved = len(console.hub.scores)
    sup.tab.click("#start")  # the supervisor ends the episode (saved, as the Right arrow)
    op.wait("window.roboscope.scorecard !== undefined", 60)
    assert "peg_transfer" in op.js("document.getElementById('card-lines').textContent")
    ins.wait(f"document.querySelectorAll('#scores tbody tr:not(.note-row)').length > {saved}")
    assert ins.js("window.roboscope.scorecard") is not None
    assert ins.tab.locator("#estop").is_hidden() and ins.tab.locator("#take-lock").is_hidden()  # read-only
    obs = pages("observer")
    obs.wait("window.roboscope.status !== null")
    assert obs.tab.locator("#scores-box").is_hidden()
    from roboscope_gym.dataset.durability import read_episode_info

    meta = read_episode_info(console.cfg.root)
    assert meta and meta[-1]["mode"] == "remote" and meta[-1]["device"] == "keyboard"
    assert meta[-1]["trainee"] == "remote-test" and meta[-1]["end_reason"] == "next"
    assert op.errors == [] and ins.errors == []


# --- a session that survives its supervisor (part 5 of issue 26) ------------------------------------


def _saved(console, n: int, timeout: float = 120.0) -> dict:
    """Wait until the console has `n` saved attempts; the last one's row (the pages' scores table)."""
    t_end = time.monotonic() + timeout
    while len(console.hub.scores) < n:
        assert time.monotonic() < t_end, f"{len(console.hub.scores)} attempts saved, not {n}"
        time.sleep(0.05)
    return console.hub.scores[n - 1]


def _rows(page: Page) -> list[list[str]]:
    return page.js("[...document.querySelectorAll('#scores tbody tr:not(.note-row)')].map(tr => "
                   "[...tr.children].map(td => td.textContent))")


def test_the_trainees_esc_ends_the_attempt_and_not_the_session(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    _running(console, op)
    _hold_key(op, console, "w")
    saved = len(console.hub.scores)
    op.tab.keyboard.press("Escape")  # it used to end the supervisor's whole session
    row = _saved(console, saved + 1)
    assert row["end_reason"] == "next"
    op.wait("window.roboscope.status.phase === 'ready'", 60)  # the next attempt waits for Start
    assert console.hub.session_state == "running"
    assert op.tab.locator("#stop-session").is_hidden() and not sup.tab.locator("#stop-session").is_hidden()
    op.js("window.roboscope.send({type: 'episode', event: 'stop'})")  # nor can its page send the session's stop
    op.wait("[...document.querySelectorAll('#notices li')].some(li => li.textContent.includes('only the supervisor "
            "ends the session'))")
    assert console.hub.session_state == "running" and console.hub.phase == "ready"
    assert op.errors == []


def test_the_header_and_the_scores_table_number_the_attempts_alike(console, pages):
    op = pages("operator")
    _running(console, op)
    op.wait("(window.roboscope.status.overlay.episode || '').includes('/')")
    shown = op.js("window.roboscope.status.overlay.episode").split("/")[0]  # "episode 3/12" in the header
    saved = len(console.hub.scores)
    op.tab.click("#start")  # End attempt
    _saved(console, saved + 1)
    op.wait(f"document.querySelectorAll('#scores tbody tr:not(.note-row)').length > {saved}")
    assert _rows(op)[-1][0] == shown, (_rows(op), shown)


def test_the_supervisors_lock_and_estop_pause_the_attempt_which_is_not_counted(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    ins = pages("instructor")
    _running(console, op)
    _hold_key(op, console, "w")
    sup.wait("window.roboscope.status !== null")
    sup.tab.click("#take-lock")
    sup.tab.click("#estop")
    try:
        op.wait("window.roboscope.status.estop === 'supervisor' && (window.roboscope.status.overlay.paused || '')"
                ".includes('emergency stop')")
        frozen = console.hub.overlay["time"]
        _ticks(console, 60)  # 0.48 s of the loop
        assert console.hub.overlay.get("paused") and console.hub.overlay["time"] == frozen  # the clock stood still
        assert "PAUSED" in op.js("document.getElementById('countdown').textContent")
    finally:  # the next tests find the e-stop off and the lock with the operator, whatever happened here
        sup.tab.click("#release")
        sup.tab.click("#hand-back")
    op.wait("window.roboscope.status.driver === window.roboscope.page && !window.roboscope.status.overlay.paused")
    saved = len(console.hub.scores)
    op.tab.click("#start")  # the trainee ends the attempt
    row = _saved(console, saved + 1)
    assert {i["kind"] for i in row["interventions"]} == {"takeover", "estop"}
    assert all(i["by"] == "supervisor" and i["duration_s"] > 0.4 for i in row["interventions"])
    assert row["counted"] is False and row["passed"] is None
    assert row["time_s"] < row["duration_s"] - 0.4  # the attempt's time leaves the pause out
    ins.wait(f"document.querySelectorAll('#scores tbody tr.attempt').length > {saved}")
    assert _rows(ins)[-1][4] == "not counted"
    op.wait("window.roboscope.scorecard !== undefined && document.getElementById('card-lines').textContent"
            ".includes('interrupted')")
    card = op.js("document.getElementById('card-lines').textContent")
    assert "not counted" in card and "not passed" not in card and "PASSED" not in card
    from roboscope_gym.dataset.durability import read_episode_info

    line = read_episode_info(console.cfg.root)[row["episode"]]
    assert line["interventions"] == row["interventions"] and line["assessment"]["counted"] is False


def test_the_estop_is_labelled_as_the_estop_not_as_the_watchdog(console, pages):
    op = pages("operator")
    sup = pages("supervisor")
    _running(console, op)
    sup.wait("window.roboscope.status !== null")
    sup.tab.click("#estop")
    expr = "(window.roboscope.status.overlay.safety || []).map(([lv, t]) => t)"
    try:
        for p in (op, sup):
            p.wait(f"{expr}.some(t => t.startsWith('stop e-stop (both)'))")
            assert not [t for t in p.js(expr) if "watchdog" in t and "emergency stop" in t], p.js(expr)
    finally:
        sup.tab.click("#release")
        op.wait("window.roboscope.status.estop === ''")


def test_a_watchdog_trip_keeps_its_stop_and_shows_a_degraded_link_banner(console, pages, monkeypatch):
    op = pages("operator")
    sup = pages("supervisor")
    polls = _Polls(console, monkeypatch)
    _driving(op, console, "w", 30)
    t_freeze = console.device.clock()
    op.tab.evaluate("setTimeout(() => { const t = performance.now(); while (performance.now() - t < 400) {} }, 0)")
    _stopped_in_time(console, polls, t_freeze)  # the safety behaviour stays: the tools stopped
    op.tab.keyboard.up("w")
    banner = "document.getElementById('banner').textContent"
    for p in (op, sup):  # the driver and the supervisor are told the link is degraded, after it came back
        p.wait(f"{banner}.includes('degraded link') && !window.roboscope.status.stale")
        assert "went stale" in p.js(banner)
    assert console.device.link()["longest_ms"] > 100.0


def test_the_instructor_leaves_a_note_on_an_attempt_that_lands_beside_the_dataset(console, pages):
    from roboscope_gym.dataset.durability import read_notes

    ins = pages("instructor")
    op = pages("operator")
    _saved(console, 1)
    ins.wait("document.querySelectorAll('#scores tbody tr.note-row input').length > 0")
    episode = int(ins.js("document.querySelector('#scores tbody tr.note-row').dataset.episode"))
    ins.tab.fill("#scores tbody tr.note-row input", "watch the depth <b>before</b> grasping")
    ins.tab.click("#scores tbody tr.note-row button")
    t_end = time.monotonic() + 60
    while not read_notes(console.cfg.root).get(episode):
        assert time.monotonic() < t_end, "the note never reached the notes file"
        time.sleep(0.05)
    (note,) = read_notes(console.cfg.root)[episode]
    assert note["text"] == "watch the depth <b>before</b> grasping" and note["by"] == "instructor"
    # the trainee sees it under the attempt, as text
    op.wait("[...document.querySelectorAll('#scores .note')].some(d => d.textContent.includes('<b>before</b>'))")
    assert op.tab.locator("#scores .note-row input").count() == 0  # the trainee writes none
    assert ins.errors == [] and op.errors == []


def test_a_refused_page_shows_none_of_the_controls(console, pages):
    op = pages("operator")
    op.wait("window.roboscope.status && window.roboscope.status.driver === window.roboscope.page")
    second = pages("operator")
    second.wait("document.getElementById('banner').textContent.includes('refused')")
    shown = second.js("[...document.querySelectorAll('#controls button, .sliders, #keyhelp')]"
                      ".filter(e => e.offsetParent !== null).map(e => e.id || e.className)")
    assert shown == []


@pytest.mark.parametrize("role", ["operator", "supervisor", "observer", "instructor"])
def test_every_page_fits_a_414_px_wide_screen(console, pages, role):
    _saved(console, 1)  # the scores table has rows
    p = pages(role, width=414)
    p.wait("window.roboscope.hello !== null && window.roboscope.status !== null && window.roboscope.stats.frames > 0")
    if role != "observer":
        p.wait("document.querySelectorAll('#scores tbody tr').length > 0")
    width = p.js("document.documentElement.scrollWidth")
    assert width <= 414, f"the {role} page is {width} px wide on a 414 px screen"


def test_only_the_supervisor_ends_the_session(console, pages):
    """Last in the module: it ends the module's session."""
    op = pages("operator")
    sup = pages("supervisor")
    _running(console, op)
    sup.tab.on("dialog", lambda d: d.accept())  # "Stop the whole session?"
    sup.tab.click("#stop-session")
    sup.wait("window.roboscope.status.session === 'over'", 120)
    assert console.hub.scores[-1]["end_reason"] == "stop"  # the attempt in progress is saved
