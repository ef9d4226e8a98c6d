"""The trainee's window on a real X display: `roboscope record --device keyboard` under Xvfb with
SDL's real X11 driver (not the dummy driver the other window tests use), keys sent through the X
server with xdotool, screenshots taken from the X server (Pillow's XCB grab), for each of MuJoCo's
GL back-ends.

What this catches that the dummy driver hid: SDL's GL-accelerated window framebuffer took a GL
context on the thread where MuJoCo renders, so with MUJOCO_GL=egl the first render failed
(EGL_BAD_ACCESS) and with GLX the window stayed black (`teleop.window.OnsiteWindow.open`)."""

from __future__ import annotations

import ctypes.util
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

pytestmark = [pytest.mark.slow, pytest.mark.display]

CI = os.environ.get("CI") == "true"
#: the window's size (`OnsiteWindow`'s default) and the bottom strip of speed sliders
WINDOW = (960, 720)
#: pixels of the scene that change within a second while an attempt runs (its markers pulse;
#: about 1600 were seen); fewer: the still image shown before the attempt
LIVE_PX = 150


def _need(what: str, ok: bool) -> None:
    """Skip without `what` on a developer's machine; on CI it is installed (.ci/run), so fail."""
    if not ok:
        msg = f"{what} is not installed (apt-get install xvfb xdotool libosmesa6)"
        if CI:
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture
def xdisplay():
    """A fresh Xvfb server (its own display number, from -displayfd); yields ':N'."""
    _need("Xvfb", shutil.which("Xvfb") is not None)
    _need("xdotool", shutil.which("xdotool") is not None)
    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as f:
        number = f.readline().strip()
    assert number.isdigit(), f"Xvfb gave no display number ({number!r})"
    yield f":{number}"
    proc.terminate()
    proc.wait(timeout=10)


def _xdotool(display: str, *args: str) -> str:
    out = subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display}, capture_output=True,
                         text=True, timeout=30)
    return out.stdout.strip() if out.returncode == 0 else ""


def _grab(display: str, geometry: tuple[int, int, int, int]) -> np.ndarray:
    """The window's pixels as the X server has them (RGB)."""
    from PIL import ImageGrab

    x, y, w, h = geometry
    return np.asarray(ImageGrab.grab(bbox=(x, y, x + w, y + h), xdisplay=display).convert("RGB"))


def _geometry(display: str, wid: str) -> tuple[int, int, int, int] | None:
    """The window's (x, y, width, height) on the screen; None while X has none for it."""
    g = dict(line.split("=", 1) for line in _xdotool(display, "getwindowgeometry", "--shell", wid).splitlines()
             if "=" in line)
    return (int(g["X"]), int(g["Y"]), int(g["WIDTH"]), int(g["HEIGHT"])) if {"X", "Y", "WIDTH", "HEIGHT"} <= set(g) \
        else None


def _scene(img: np.ndarray) -> np.ndarray:
    """The part of the window below the overlay's text and above the speed sliders: the scene only."""
    h = img.shape[0]
    return img[int(0.3 * h): h - 40].astype(int)


@pytest.mark.parametrize("gl", ["egl", "glfw", "osmesa"])
def test_keyboard_window_on_a_real_x_display(gl, xdisplay, tmp_path):
    if gl == "osmesa":
        _need("Mesa's OSMesa (libosmesa6)", ctypes.util.find_library("OSMesa") is not None)
    env = {k: v for k, v in os.environ.items() if not k.startswith("SDL_")}  # SDL's defaults, as a user has them
    env.pop("PYOPENGL_PLATFORM", None)  # MuJoCo sets it from MUJOCO_GL
    env |= {"DISPLAY": xdisplay, "SDL_VIDEODRIVER": "x11", "MUJOCO_GL": gl}
    root = tmp_path / "ds"
    log = open(tmp_path / "record.log", "w")  # noqa: SIM115 - closed below, after the process
    proc = subprocess.Popen(
        [sys.executable, "-c", "from roboscope_gym.cli import app; app()", "record", "--task", "target_touch",
         "--device", "keyboard", "--episodes", "1", "--episode-time", "60", "--reset-time", "0", "--root", str(root),
         "--trainee", "t"],
        env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        wid, first, deadline = "", None, time.monotonic() + 480  # a cold numba cache on a loaded machine
        while time.monotonic() < deadline and proc.poll() is None:
            # by the process (SDL sets _NET_WM_PID; this xdotool's --name finds no SDL window), and
            # by its title: MuJoCo's GLFW back-end has a hidden window of its own
            wid = wid or next((w for w in _xdotool(xdisplay, "search", "--pid", str(proc.pid)).split()
                               if _xdotool(xdisplay, "getwindowname", w).startswith("RoboScope")), "")
            geo = _geometry(xdisplay, wid) if wid else None
            if geo is not None:
                img = _grab(xdisplay, geo)
                if img.shape[:2] == WINDOW[::-1] and _scene(img).mean() > 40:  # the scene, not the dark loading frame
                    first = img
                    break
            time.sleep(0.5)
        tail = (tmp_path / "record.log").read_text()[-3000:]
        assert proc.poll() is None, f"record exited ({proc.returncode}):\n{tail}"
        assert first is not None, f"no window with a lit scene within 480 s:\n{tail}"
        assert geo is not None and _xdotool(xdisplay, "getwindowname", wid) == "RoboScope: target_touch"
        # the endoscope image is drawn: not black, and not one flat colour
        scene = _scene(first)
        assert scene.mean() > 40 and scene.std() > 5, (scene.mean(), scene.std())
        # the pointer over the window: with no window manager the keys go to the window under it
        _xdotool(xdisplay, "mousemove", str(geo[0] + geo[2] // 2), str(geo[1] + geo[3] // 2))
        # the scene shows before the attempt starts (on a fresh install the controls compile meanwhile,
        # `recording.warmup`, and the dataset opens): the trainee holds D until the tool moves. Before
        # the attempt the scene is one still image (`_reset_phase` draws the reset's frame); once it
        # runs, the task's markers pulse. A key held before that and the scene's change when the
        # attempt starts looked like a tool moved by the key (it failed so beside a busy loop), so
        # the key is held only once the scene is live.
        tries = []
        while True:
            before = _scene(_grab(xdisplay, geo))
            time.sleep(1.0)
            still = _scene(_grab(xdisplay, geo))
            idle_change = int((np.abs(still - before).max(axis=2) > 30).sum())
            # live twice in a row: the still image changes once by itself too (the scene drawn
            # before the first reset, then the reset's), a running attempt all the time
            live = idle_change >= LIVE_PX and bool(tries) and tries[-1][0] >= LIVE_PX
            if not live and time.monotonic() < deadline and proc.poll() is None:
                tries.append((idle_change, None))
                continue
            _xdotool(xdisplay, "keydown", "d")  # the left tool to the right (the paper's Table I)
            time.sleep(3.0)
            _xdotool(xdisplay, "keyup", "d")
            time.sleep(0.5)
            moved = _scene(_grab(xdisplay, geo))
            key_change = int((np.abs(moved - still).max(axis=2) > 30).sum())
            tries.append((idle_change, key_change))
            if key_change > max(400, 2 * idle_change) or time.monotonic() > deadline or proc.poll() is not None:
                break
        shots = Path(os.environ.get("ROBOSCOPE_ARTEFACTS") or tmp_path)  # kept by CI, to look at
        shots.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.concatenate([first, _grab(xdisplay, geo)], axis=1)).save(shots / f"window_x11_{gl}.png")
        # the tool's motion changes the scene; with no key only the task's markers change (they pulse,
        # 0.8 s period: `model.markers.pulse`; the active target's disc, its arrow, the tool's tip)
        assert key_change > max(400, 2 * idle_change), f"(idle, key) change per try: {tries}\n{tail}"
        _xdotool(xdisplay, "key", "Escape")
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    out = (tmp_path / "record.log").read_text()
    assert proc.returncode == 0, out[-3000:]
    # what the keys did, read back from the saved dataset: the left tool's left/right command (action 1)
    import pyarrow.parquet as pq

    actions = np.stack(pq.read_table(next((root / "data").rglob("*.parquet")), columns=["action"])
                       .column("action").to_pylist())
    assert (np.abs(actions[:, 1]) > 0.5).sum() >= 10, "the held D key is not in the recorded actions"
