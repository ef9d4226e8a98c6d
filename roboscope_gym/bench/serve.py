"""`roboscope bench serve`: the off-site console's latency over loopback.

It starts the console (`remote.serve.RemoteConsole`) over the simulation, opens its page as the
operator and, for `seconds`, presses and releases Table I keys in turn (the left tool in / out, a
key-down every `press_s`), while the page measures what it measures for its user:

- **key-down to motion**: from the browser's key-down event to the end of the control tick whose
  command carried the key (the tool moved in that tick's physics), one way, through the page's
  clock offset to the server (the best of its pings);
- **input round trip**: key-down to the page receiving the server's acknowledgement of that motion;
- **frame capture to display**: from the end of the step whose scene the endoscope frame shows to
  the browser painting it (decoded, drawn, the next animation frame);
- **ping** round trip and the endoscope's **frame rate** at the page;
- the **input watchdog's trips**: how often the driver's input went older than the watchdog's
  100 ms while the keys were pressed (`WebKeyboard.trips`: each one stopped both tools, and a key
  held then had to be pressed again), with the gap each ended with. Run it beside a CPU hog to see
  how often a busy machine trips it on loopback (`repeat` gives the medians of several runs).

`client="browser"` (the default) drives Debian's Chromium with Playwright, the real page;
`client="python"` is a websocket client in this process (the `websockets` library) that does what
the page does without a browser (frames decoded with Pillow, no painting): the same machine then
carries no browser, so the two together show what the browser's own work costs on it. Both share
the machine with the server: on a 2-core machine the browser competes with the control loop.

Writes ``serve_latency_<client>.json`` and ``serve_latency_<client>.png`` (the distributions) into
`out` for each client (its last run), and the browser's screenshot ``serve_console.png``; with
`repeat` > 1, ``serve_watchdog.json`` has every run's trips and their medians. `run_all` prints a table.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from rich.console import Console
from rich.table import Table
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.remote import protocol as P

CHROMIUM = "/usr/bin/chromium"
BROWSER_ARGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-extensions", "--no-first-run", "--disable-dev-shm-usage", "--mute-audio")
#: the keys the benchmark presses: the left tool in / out (W / S) alternately
KEYS = ("w", "s")


def _q(xs, p) -> float:
    return float(np.percentile(xs, p)) if len(xs) else float("nan")


def summary(samples: dict[str, list[float]]) -> dict:
    return {k: {"n": len(v), "median_ms": _q(v, 50), "p99_ms": _q(v, 99),
                "max_ms": float(max(v)) if v else float("nan")}
            for k, v in samples.items()}


def _console(task: str, seconds: float, root: Path, twin_fps: float):
    # deferred: the console pulls in MuJoCo and FastAPI (~0.3 s); importing this module stays light
    from roboscope_gym.remote.serve import RemoteConsole, ServeConfig

    cfg = ServeConfig(task=task, port=0, root=root, episodes=1, episode_time_s=seconds + 30.0, twin_fps=twin_fps,
                      scorecard_s=0.0)
    return RemoteConsole(cfg).start()


def run_browser(rc, seconds: float, press_s: float, warmup_s: float, screenshot: Path | None) -> dict:
    # deferred: Playwright is no dependency of the package (the dev group); only the browser client needs it
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=list(BROWSER_ARGS))
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(rc.urls["operator"])
            wait_for(page, "window.roboscope.status && window.roboscope.status.phase === 'ready'", 120)
            page.click("#start")
            wait_for(page, "window.roboscope.status.phase === 'running'", 60)
            time.sleep(warmup_s)
            page.evaluate("(() => { const s = window.roboscope.stats; for (const k of "
                          "['rtt','input_motion','input_rtt',"
                          "'frame_age']) s[k].length = 0; s.frames = 0; })()")
            t0 = time.perf_counter()
            i = 0
            while time.perf_counter() - t0 < seconds:
                key = KEYS[i % 2]
                page.keyboard.down(key)
                time.sleep(press_s / 2)
                page.keyboard.up(key)
                time.sleep(press_s / 2)
                i += 1
            t1 = time.perf_counter()
            wall = t1 - t0
            time.sleep(0.3)
            stats = page.evaluate("window.roboscope.stats")
            if screenshot is not None:
                page.screenshot(path=str(screenshot))
        finally:
            browser.close()
    return {"samples": {k: stats[k] for k in ("input_motion", "input_rtt", "frame_age", "rtt")},
            "frames": stats["frames"], "wall_s": wall, "presses": i, "console_errors": errors, "window": (t0, t1)}


def wait_for(page, expr: str, timeout: float) -> None:
    """Poll a JavaScript expression (the page's CSP forbids Playwright's own eval-based waits)."""
    t_end = time.monotonic() + timeout
    while not page.evaluate(expr):
        if time.monotonic() > t_end:
            raise TimeoutError(f"the page did not reach {expr!r} within {timeout} s")
        time.sleep(0.05)


def run_python(rc, seconds: float, press_s: float, warmup_s: float) -> dict:
    """The page's measurements from a websocket client in this process (no browser)."""
    url = rc.urls["operator"].replace("http://", "ws://").replace("/?token=", "/ws?token=")
    t_origin = time.perf_counter()

    def now_ms() -> float:  # the client's clock: ms since it started, as the page's performance.now()
        return 1e3 * (time.perf_counter() - t_origin)

    samples: dict[str, list[float]] = {"input_motion": [], "input_rtt": [], "frame_age": [], "rtt": []}
    pings: list[tuple[float, float]] = []
    pending: dict[int, float] = {}
    frames = [0]
    state: dict[str, Any] = {"offset": None, "phase": None, "measure": False}
    lock = threading.Lock()
    with connect(url, origin=rc.base_url, max_size=2**24) as ws:
        stop = threading.Event()

        def reader() -> None:
            while not stop.is_set():
                try:
                    msg = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return
                t = now_ms()
                if isinstance(msg, bytes):
                    kind, captured, _ = P.read_frame_header(msg)
                    if kind == P.ENDOSCOPE:
                        Image.open(io.BytesIO(msg[P.FRAME_HEADER_BYTES:])).load()
                        if state["offset"] is not None and state["measure"]:
                            samples["frame_age"].append(now_ms() - (captured - state["offset"]))
                            frames[0] += 1
                    continue
                m = json.loads(msg)
                if m["type"] == "pong":
                    rtt = t - m["t"]
                    pings.append((rtt, m["server"] - (m["t"] + t) / 2))
                    del pings[:-20]
                    state["offset"] = min(pings)[1]
                    if state["measure"]:
                        samples["rtt"].append(rtt)
                elif m["type"] == "ack":
                    with lock:
                        t0 = pending.pop(m["id"], None)
                    if t0 is not None and state["measure"]:
                        samples["input_rtt"].append(t - t0)
                        samples["input_motion"].append(m["moved"] - state["offset"] - t0)
                elif m["type"] == "status":
                    state["phase"] = m.get("phase")

        def beat() -> None:
            k = 0
            while not stop.is_set():
                ws.send(json.dumps({"type": "hb", "t": now_ms()}))
                if k % 20 == 0:
                    ws.send(json.dumps({"type": "ping", "t": now_ms()}))
                k += 1
                time.sleep(0.025)

        threads = [threading.Thread(target=reader, daemon=True), threading.Thread(target=beat, daemon=True)]
        for th in threads:
            th.start()
        for phase in ("ready", "running"):
            t_end = time.monotonic() + 120
            while state.get("phase") != phase:
                if time.monotonic() > t_end:
                    raise TimeoutError(f"the console did not reach its {phase!r} phase within 120 s")
                time.sleep(0.05)
            if phase == "ready":
                ws.send(json.dumps({"type": "episode", "event": "next"}))
        time.sleep(warmup_s)
        state["measure"] = True
        t0 = time.perf_counter()
        i = seq = 0
        while time.perf_counter() - t0 < seconds:
            key = KEYS[i % 2]
            for down in (True, False):
                seq += 1
                t = now_ms()
                if down:
                    with lock:
                        pending[seq] = t
                ws.send(json.dumps({"type": "key", "key": key, "down": down, "t": t, "id": seq}))
                time.sleep(press_s / 2)
            i += 1
        t1 = time.perf_counter()
        wall = t1 - t0
        time.sleep(0.3)
        stop.set()
        for th in threads:
            th.join(2.0)
    return {"samples": samples, "frames": frames[0], "wall_s": wall, "presses": i, "console_errors": [],
            "window": (t0, t1)}


def watchdog_trips(trips, window: tuple[float, float], presses: int, watchdog_s: float) -> dict:
    """The watchdog's trips (`WebKeyboard.trips`: when, gap s, keys held) that began in `window`
    (perf_counter s): how many, per minute, how many cut a held key short, and their gaps (ms)."""
    t0, t1 = window
    inside = [(t, gap, held) for t, gap, held in trips if t0 <= t <= t1]
    minutes = max(t1 - t0, 1e-9) / 60.0
    gaps = [1e3 * gap for _, gap, _ in inside]
    held = sum(1 for *_, h in inside if h)
    return {"trips": len(inside), "per_minute": len(inside) / minutes, "held_keys_cut": held,
            "held_keys_cut_per_minute": held / minutes, "presses": presses, "watchdog_ms": 1e3 * watchdog_s,
            "gap_ms": {"n": len(gaps), "median": _q(gaps, 50), "p99": _q(gaps, 99),
                       "max": float(max(gaps)) if gaps else float("nan")}}


def run(out: Path, task: str = "peg_transfer", seconds: float = 20.0, press_s: float = 0.25, warmup_s: float = 2.0,
        client: str = "browser", twin_fps: float = 5.0) -> dict:
    if client not in ("browser", "python"):
        raise ValueError(f"client {client!r}: browser (Debian's Chromium through Playwright) or python (a websocket "
                         "client)")
    if client == "browser" and not Path(CHROMIUM).exists():
        raise ValueError(f"client browser needs Debian's Chromium at {CHROMIUM} (apt-get install chromium); "
                         "or measure without a browser: --client python")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rc = _console(task, seconds + warmup_s, Path(tmp) / "session", twin_fps)
        try:
            if client == "browser":
                r = run_browser(rc, seconds, press_s, warmup_s, out / "serve_console.png")
            else:
                r = run_python(rc, seconds, press_s, warmup_s)
        finally:
            rc.stop()
        loop = rc.summary["episodes"][0]["loop"] if rc.summary and rc.summary["episodes"] else None
        trips = watchdog_trips(list(rc.device.trips), r["window"], r["presses"], rc.device.watchdog_s)
    res = {"client": client, "task": task, "seconds": r["wall_s"], "presses": r["presses"],
           "fps": r["frames"] / r["wall_s"], "image": [240, 320], "twin_fps": twin_fps,
           "latency": summary(r["samples"]), "samples_ms": r["samples"], "console_errors": r["console_errors"],
           "loop": loop, "watchdog": trips, "loadavg_1min": os.getloadavg()[0],
           "goal": {"fps": 25.0, "input_motion_ms": "10 ms (the paper's latency) + one round trip"}}
    rtt = res["latency"]["rtt"]["median_ms"]
    res["goal"]["input_motion_limit_ms"] = 10.0 + rtt
    res["goal"]["input_motion_met"] = bool(res["latency"]["input_motion"]["median_ms"] <= 10.0 + rtt)
    (out / f"serve_latency_{client}.json").write_text(json.dumps(stamp(res), indent=2, allow_nan=True))
    _plot(r["samples"], res, out / f"serve_latency_{client}.png")
    return res


def run_all(out: Path, task: str = "peg_transfer", seconds: float = 20.0, clients=("browser", "python"),
            twin_fps: float = 5.0, repeat: int = 1) -> list[dict]:
    """`run` for each client in turn (one console each, `repeat` times), then one table of medians
    and p99s (of each client's last run) and, with `repeat` > 1, the watchdog's trips: every run's
    and their medians (``serve_watchdog.json``)."""
    if repeat < 1:
        raise ValueError(f"repeat {repeat}: at least 1 run")
    console = Console()
    results, runs = [], []
    for k in range(repeat):
        for client in clients:
            with console.status(f"roboscope serve over loopback, {client} client, run {k + 1} of {repeat}: "
                                f"{seconds:.0f} s of key presses (the console takes a while to start)"):
                r = run(out, task=task, seconds=seconds, client=client, twin_fps=twin_fps)
            runs.append(r)
            if k == repeat - 1:
                results.append(r)
    if repeat > 1:
        _watchdog_table(console, out, runs, clients)
    t = Table(title=f"roboscope serve over loopback ({task}; ms: median / p99)")
    for col in ("client", "key-down to motion", "input round trip", "frame capture to display", "ping", "endoscope fps",
                "loop overruns", "watchdog trips / min"):
        t.add_column(col, justify="right")

    def cell(lat: dict, k: str) -> str:
        return f"{lat[k]['median_ms']:.1f} / {lat[k]['p99_ms']:.1f}"

    for r in results:
        lat, loop = r["latency"], r["loop"] or {}
        t.add_row(r["client"], *(cell(lat, k) for k in ("input_motion", "input_rtt", "frame_age", "rtt")),
                  f"{r['fps']:.1f}",
                  f"{loop.get('overruns', '?')} of {loop.get('ticks', '?')}",
                  f"{r['watchdog']['per_minute']:.1f} ({r['watchdog']['trips']})")
    console.print(t)
    for r in results:
        g = r["goal"]
        console.print(f"{r['client']}: key-down to motion median {r['latency']['input_motion']['median_ms']:.1f} ms "
                      f"against 10 ms + one round trip = {g['input_motion_limit_ms']:.1f} ms: "
                      + ("[green]met[/]" if g["input_motion_met"] else "[red]not met[/]")
                      + f"; endoscope {r['fps']:.1f} fps (goal 25)"
                      + (f"; [red]console errors: {r['console_errors']}" if r["console_errors"] else ""))
    console.print(f"wrote {out}/serve_latency_<client>.json and .png"
                  + (", serve_console.png" if "browser" in clients else ""))
    return results


def _watchdog_table(console: Console, out: Path, runs: list[dict], clients) -> dict:
    """Every run's watchdog trips and, per client, their medians; written to serve_watchdog.json."""
    per: dict[str, Any] = {}
    for client in clients:
        rs = [r for r in runs if r["client"] == client]
        w = [r["watchdog"] for r in rs]
        per[client] = {
            "runs": len(rs), "seconds_each": [r["seconds"] for r in rs],
            "trips": [x["trips"] for x in w], "per_minute": [x["per_minute"] for x in w],
            "held_keys_cut_per_minute": [x["held_keys_cut_per_minute"] for x in w],
            "gap_median_ms": [x["gap_ms"]["median"] for x in w], "gap_max_ms": [x["gap_ms"]["max"] for x in w],
            "loadavg_1min": [r["loadavg_1min"] for r in rs],
            "median": {"per_minute": _q([x["per_minute"] for x in w], 50),
                       "held_keys_cut_per_minute": _q([x["held_keys_cut_per_minute"] for x in w], 50),
                       "gap_median_ms": _q([x["gap_ms"]["median"] for x in w if x["gap_ms"]["n"]], 50),
                       "gap_max_ms": _q([x["gap_ms"]["max"] for x in w if x["gap_ms"]["n"]], 50),
                       "input_motion_ms": _q([r["latency"]["input_motion"]["median_ms"] for r in rs], 50)},
        }
    res = {"watchdog_ms": runs[0]["watchdog"]["watchdog_ms"], "clients": per}
    (Path(out) / "serve_watchdog.json").write_text(json.dumps(stamp(res), indent=2, allow_nan=True))
    t = Table(title=f"the input watchdog's trips over loopback: medians of {len(runs) // max(1, len(clients))} runs")
    for col in ("client", "trips / min", "held keys cut / min", "gap median ms", "gap max ms", "load (1 min)"):
        t.add_column(col, justify="right")
    for client, v in per.items():
        m = v["median"]
        t.add_row(client, f"{m['per_minute']:.1f}", f"{m['held_keys_cut_per_minute']:.1f}", f"{m['gap_median_ms']:.0f}",
                  f"{m['gap_max_ms']:.0f}", f"{_q(v['loadavg_1min'], 50):.1f}")
    console.print(t)
    return res


def _plot(samples: dict, res: dict, path: Path) -> None:
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    names = {"input_motion": "key-down to motion", "input_rtt": "input round trip", "frame_age": "frame capture to "
                                                                                                 "display",
             "rtt": "ping round trip"}
    fig, ax = plt.subplots(figsize=(8, 3.6))
    data = [samples[k] or [np.nan] for k in names]
    ax.boxplot(data, vert=False, whis=(1, 99), showfliers=False)
    ax.set_yticks(range(1, len(names) + 1), [f"{v}\n(n={len(samples[k])})" for k, v in names.items()])
    ax.axvline(res["goal"]["input_motion_limit_ms"], color="r", ls="--", lw=1,
               label=f"goal for key-down to motion: 10 ms + ping ({res['goal']['input_motion_limit_ms']:.1f} ms)")
    ax.set_xlabel("ms (box: quartiles, whiskers: 1st-99th percentile)")
    ax.set_title(f"roboscope serve over loopback, {res['client']} client\nendoscope at {res['fps']:.1f} fps (goal 25)",
                 fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
