"""Pictures of the trainee's on-site window for the docs: each task driven by its scripted expert
(`roboscope record --device expert --window`, in real time) on a private X display (Xvfb, SDL's
X11 driver), grabbed from the X server at the episode's start and mid-task, cropped to the window
and written as small PNGs (`<out>/<task>_start.png`, `<task>_mid.png`; 800 x 600, under 150 kB).

    uv run python scripts/window_shots.py --out docs/images/tasks
    uv run python scripts/window_shots.py --out /tmp/shots --tasks target_touch --mid 6

Needs Xvfb and xdotool. `--mid` is seconds after the start (one per task, default per task below:
when its expert is partway, with something just done where the task has a success flash).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image, ImageGrab

#: seconds after the first lit frame for the mid-task picture, per task (its expert's pace)
MID_S = {"target_touch": 9.0, "target_reach": 2.5, "peg_transfer": 9.0, "pattern_trace": 22.0,
         "trajectory_tracking": 9.0, "tissue_press": 6.0}
WINDOW = (960, 720)
SIZE = (800, 600)


def _xdotool(display: str, *args: str) -> str:
    out = subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display}, capture_output=True, text=True,
                         timeout=30)
    return out.stdout.strip() if out.returncode == 0 else ""


def _geometry(display: str, wid: str) -> tuple[int, int, int, int] | None:
    g = dict(line.split("=", 1) for line in _xdotool(display, "getwindowgeometry", "--shell", wid).splitlines()
             if "=" in line)
    return (int(g["X"]), int(g["Y"]), int(g["WIDTH"]), int(g["HEIGHT"])) if {"X", "Y", "WIDTH", "HEIGHT"} <= set(g) \
        else None


def _grab(display: str, geo: tuple[int, int, int, int]) -> np.ndarray:
    x, y, w, h = geo
    return np.asarray(ImageGrab.grab(bbox=(x, y, x + w, y + h), xdisplay=display).convert("RGB"))


def _save(img: np.ndarray, path: Path, limit_kb: float = 150.0) -> None:
    """`img` at `SIZE` as a PNG under `limit_kb`: full colour where it fits, else 256 colours
    (dithered: the floor's light pool stays a gradient)."""
    im = Image.fromarray(img).resize(SIZE, Image.Resampling.LANCZOS)
    im.save(path, optimize=True)
    if path.stat().st_size > limit_kb * 1024:
        im.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.FLOYDSTEINBERG).save(
            path, optimize=True)
    print(f"{path}  {path.stat().st_size / 1024:.0f} kB", flush=True)


def shoot(task: str, out: Path, mid_s: float, display: str, work: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SDL_")}
    env |= {"DISPLAY": display, "SDL_VIDEODRIVER": "x11"}
    log = open(work / f"{task}.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [sys.executable, "-c", "from roboscope_gym.cli import app; app()", "record", "--task", task, "--device",
         "expert", "--window", "--episodes", "1", "--episode-time", str(mid_s + 20), "--reset-time", "0",
         "--root", str(work / task), "--trainee", "shots"], env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        wid, geo, start, deadline = "", None, None, time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            wid = wid or next((w for w in _xdotool(display, "search", "--pid", str(proc.pid)).split()
                               if _xdotool(display, "getwindowname", w).startswith("RoboScope")), "")
            geo = _geometry(display, wid) if wid else None
            if geo is not None and (geo[2], geo[3]) == WINDOW:
                img = _grab(display, geo)
                if img[int(0.3 * WINDOW[1]):-40].mean() > 40:  # the scene, not the dark loading frame
                    start = img
                    break
            time.sleep(0.1)
        if start is None or geo is None:
            raise RuntimeError(f"{task}: no lit window:\n{(work / f'{task}.log').read_text()[-2000:]}")
        # the scene shows before the attempt (still frames while it gets ready: the scene before
        # the first reset, then the reset's); the attempt has started when the scene keeps changing
        # by itself (the markers pulse, the expert moves): three times in a row
        live, a = 0, _grab(display, geo)[int(0.3 * WINDOW[1]):-40].astype(int)
        while live < 3 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.3)
            b = _grab(display, geo)[int(0.3 * WINDOW[1]):-40].astype(int)
            live = live + 1 if (np.abs(b - a).max(axis=2) > 30).sum() > 150 else 0
            a = b
        t0 = time.monotonic()
        time.sleep(0.4)  # the first frames of the episode, the highlight drawn
        _save(_grab(display, geo), out / f"{task}_start.png")
        time.sleep(max(0.0, mid_s - (time.monotonic() - t0)))
        _save(_grab(display, geo), out / f"{task}_mid.png")
    finally:
        proc.kill()
        proc.wait()
        log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tasks", nargs="*", default=list(MID_S))
    ap.add_argument("--mid", type=float, default=None, help="seconds to the mid-task picture (all tasks)")
    args = ap.parse_args()
    for tool in ("Xvfb", "xdotool"):
        if shutil.which(tool) is None:
            sys.exit(f"{tool} is not installed (apt-get install xvfb xdotool)")
    args.out.mkdir(parents=True, exist_ok=True)
    r, w = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as f:
        display = f":{f.readline().strip()}"
    try:
        with tempfile.TemporaryDirectory() as work:
            for task in args.tasks:
                shoot(task, args.out, args.mid if args.mid is not None else MID_S.get(task, 6.0), display, Path(work))
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)


if __name__ == "__main__":
    main()
