"""Teleoperation and recording in real time, on this machine.

1. Latency: a synthetic device whose key state changes at random times from another thread (as
   the OS delivers key events) drives the 125 Hz loop; latency is from each change to the moment
   the joint command that reflects it was sent to the backend. The loop polls once per period, so
   the bound is one period plus the tick's compute time.
2. Recording: a real-time session of keyboard-like commands recorded with the 240 x 320 endoscope
   camera (rendered in its own thread, LeRobot streaming video encoding): loop jitter (tick start
   minus deadline), overruns, frames the video encoder dropped, and frame-to-frame wall time.
3. Encode cost per frame: LeRobot's streaming encoder alone on the recorded frames (CPU time of the
   whole process, encoder threads included, per frame).
"""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.config import DEFAULT
from roboscope_gym.serialize import write_json
from roboscope_gym.teleop.device import DeviceInput, InputDevice


class SyntheticKeys(InputDevice):
    """Keyboard-like input: a background thread presses and releases keys at random times
    (exponential gaps, mean `mean_gap_s`), stamping each change with perf_counter as it happens."""

    name = "synthetic"

    def __init__(self, mean_gap_s: float = 0.15, seed: int = 0):
        self.mean_gap_s = mean_gap_s
        self.rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._action: np.ndarray = np.zeros(10)
        self._event_time = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def open(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.rng.exponential(self.mean_gap_s)):
            a: np.ndarray = np.zeros(10)
            for tool in range(2):  # like a trainee: one or two motion keys per hand, sometimes none
                for dof in self.rng.choice(4, size=self.rng.integers(0, 3), replace=False):
                    a[5 * tool + dof] = self.rng.choice((-1.0, 1.0))
            a = np.clip(a, -1, 1)
            with self._lock:
                self._action, self._event_time = a, time.perf_counter()

    def poll(self, view=None) -> DeviceInput:
        now = time.perf_counter()
        with self._lock:
            return DeviceInput(self._action.copy(), now, self._event_time)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)


def check_args(task: str, rate_hz: float | None = None) -> None:
    """A ValueError that names what is wrong with `task` or `rate_hz` (not a task; a rate that is
    not a positive whole multiple of the env rate, or does not divide the physics rate), from the
    env the runs build, before they start."""
    # deferred: the env pulls in MuJoCo and Pinocchio (~0.5 s); importing this module stays light
    from roboscope_gym.envs.base import RoboScopeEnv

    RoboScopeEnv(task, control_rate_hz=rate_hz).close()


def latency(task: str, seconds: float, rate_hz: float | None = None) -> dict:
    from roboscope_gym.envs.base import RoboScopeEnv  # deferred: MuJoCo and Pinocchio, as in check_args

    env = RoboScopeEnv(task, control_rate_hz=rate_hz)
    try:
        return synthetic_run(env, seconds).summary()
    finally:
        env.close()


def synthetic_run(env, seconds: float, on_frame=None, reset=None):
    """`seconds` of the real-time teleoperation loop on `env` driven by `SyntheticKeys`, after five
    warm-up steps; an episode that ends starts again (`reset(env)` if given, else `env.reset()`).
    `on_frame(frame)` sees every step. Returns the loop's `LoopStats`."""
    # deferred: the loop pulls in MuJoCo and Pinocchio (~0.5 s); importing this module stays light
    from roboscope_gym.teleop.loop import TeleopLoop

    reset = reset or (lambda e: e.reset())
    env.reset(seed=0)
    dev = SyntheticKeys()
    loop = TeleopLoop(env, dev, realtime=True)
    with dev:
        for _ in range(5):  # warm up
            loop.run_step()
        loop.reset_stats()
        loop.start()
        for _ in range(int(seconds / env.dt)):
            f = loop.run_step()
            if on_frame is not None:
                on_frame(f)
            if f.terminated or f.truncated:
                reset(env)
                loop.start()
    return loop.stats


def recording(task: str, seconds: float, image_size=(240, 320), vcodec: str = "h264",
              rate_hz: float | None = None) -> dict:
    # deferred: the recorder pulls in MuJoCo, Pinocchio, numba and SciPy (~2 s); importing this module stays light
    from roboscope_gym.dataset.writer import read_episode_info
    from roboscope_gym.recording.session import SessionConfig, make_env, record_session

    tmp = Path(tempfile.mkdtemp(prefix="roboscope_bench_"))
    root = tmp / "rec"
    cfg = SessionConfig(task=task, root=root, episodes=1, device="synthetic", realtime=True, episode_time_s=seconds,
                        image_size=image_size, vcodec=vcodec, control_rate_hz=rate_hz)
    # deferred: LeRobot's import (~9 s), loaded here before the session is timed: it is not the session's cost
    import lerobot.datasets.lerobot_dataset  # noqa: F401

    env = make_env(cfg)
    stamps: list[float] = []
    cpu_stamps: list[float] = []

    def on_frame(k, n, f):
        stamps.append(time.perf_counter())
        cpu_stamps.append(time.process_time())

    record_session(cfg, SyntheticKeys(), env=env, on_frame=on_frame)
    # from the first frame to the last: the loop, rendering, the recorder and the encoder threads
    wall, cpu = stamps[-1] - stamps[0], cpu_stamps[-1] - cpu_stamps[0]
    env.close()
    info = read_episode_info(root)[0]
    gaps = np.diff(stamps)
    frames = _frames_of(root)
    out = {
        "task": task, "seconds": seconds, "frames": info["frames"], "end_reason": info["end_reason"],
        "image_size": list(image_size), "vcodec": vcodec,
        "loop": info["loop"], "dropped_video_frames": info["dropped_video_frames"],
        "frame_interval_ms": {"median": 1e3 * float(np.median(gaps)), "p99": 1e3 * float(np.percentile(gaps, 99)),
                              "max": 1e3 * float(gaps.max())},
        "session_wall_s": wall, "session_cpu_s": cpu, "cpu_per_frame_ms": 1e3 * cpu / max(1, len(stamps) - 1),
        "encode": encode_cost(frames, vcodec),
    }
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def _frames_of(root: Path) -> np.ndarray:
    from roboscope_gym.dataset.writer import open_dataset  # deferred: the writer pulls in MuJoCo (~0.3 s)

    ds = open_dataset(root)
    n = min(len(ds), 250)
    return np.stack([(ds[i]["observation.images.endoscope"].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
                     for i in range(n)])


def encode_cost(frames: np.ndarray, vcodec: str) -> dict:
    """LeRobot's streaming encoder alone: CPU and wall time per frame (240 x 320 RGB)."""
    # deferred: LeRobot's import takes ~9 s
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets.video_utils import StreamingVideoEncoder

    tmp = Path(tempfile.mkdtemp(prefix="roboscope_enc_"))
    enc = StreamingVideoEncoder(fps=25, rgb_encoder=RGBEncoderConfig(vcodec=vcodec))
    enc.start_episode(["cam"], tmp)
    c0, t0 = time.process_time(), time.perf_counter()
    for f in frames:
        enc.feed_frame("cam", f)
    enc.finish_episode()
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    enc.close()
    shutil.rmtree(tmp, ignore_errors=True)
    return {"frames": len(frames), "cpu_ms_per_frame": 1e3 * cpu / len(frames),
            "wall_ms_per_frame": 1e3 * wall / len(frames)}


def run_all(out_dir: Path, task: str = "peg_transfer", seconds: float = 20.0, rate_hz: float | None = None,
            console=None) -> dict:
    console = console or Console()
    check_args(task, rate_hz)  # before the runs, and before the rate is printed
    rate_hz = DEFAULT.control.rate_hz if rate_hz is None else float(rate_hz)
    with console.status(f"latency: synthetic key events into the {rate_hz:.0f} Hz loop ({seconds:.0f} s)"):
        lat = latency(task, seconds, rate_hz)
    with console.status(f"recording {seconds:.0f} s of {task} in real time with the 240 x 320 endoscope"):
        rec = recording(task, seconds, rate_hz=rate_hz)
    t = Table(title=f"Teleoperation loop ({rate_hz:.0f} Hz) and recording, {task}, this machine (ms)")
    t.add_column("figure")
    for c in ("median", "p99", "max"):
        t.add_column(c, justify="right")
    L = lat["latency_ms"]
    t.add_row(f"input -> joint command ({L['n']} key changes)", f"{L['median']:.2f}", f"{L['p99']:.2f}",
              f"{L['max']:.2f}")
    t.add_row("loop jitter (no recording)", f"{lat['jitter_ms']['median']:.3f}", f"{lat['jitter_ms']['p99']:.3f}",
              f"{lat['jitter_ms']['max']:.3f}")
    t.add_row("tick compute (no recording)", f"{lat['tick_ms']['median']:.3f}", f"{lat['tick_ms']['p99']:.3f}", "")
    J = rec["loop"]["jitter_ms"]
    t.add_row("loop jitter while recording", f"{J['median']:.3f}", f"{J['p99']:.3f}", f"{J['max']:.3f}")
    F = rec["frame_interval_ms"]
    t.add_row(f"frame interval while recording ({1e3 / DEFAULT.control.env_rate_hz:.0f} due)", f"{F['median']:.2f}",
              f"{F['p99']:.2f}", f"{F['max']:.2f}")
    console.print(t)
    console.print(f"period {lat['period_ms']:.0f} ms; latency bound: one period + tick compute. Recording: "
                  f"{rec['frames']} frames "
                  f"(the episode ended by {rec['end_reason']}: 'time' is the full run), "
                  f"{rec['loop']['overruns']} loop overruns, {rec['dropped_video_frames']} video frames dropped; "
                  f"encode ({rec['vcodec']}, 240 x 320) {rec['encode']['cpu_ms_per_frame']:.1f} ms CPU per frame; "
                  f"whole session {rec['cpu_per_frame_ms']:.1f} ms CPU per frame of the "
                  f"{1e3 / DEFAULT.control.env_rate_hz:.0f} ms frame period")
    result = {"latency": lat, "recording": rec}
    out_dir.mkdir(parents=True, exist_ok=True)
    name = "teleop_bench" if rate_hz == DEFAULT.control.rate_hz else f"teleop_bench_{rate_hz:.0f}hz"
    write_json(out_dir / f"{name}.json", stamp(result))
    _plot(out_dir / f"{name}.png", lat, rec)
    console.print(f"wrote {out_dir / (name + '.json')} and {out_dir / (name + '.png')}")
    return result


def _plot(path: Path, lat: dict, rec: dict) -> None:
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    fig, ax = plt.subplots(figsize=(6, 3))
    names = ["latency", "jitter", "jitter (rec.)"]
    med = [lat["latency_ms"]["median"], lat["jitter_ms"]["median"], rec["loop"]["jitter_ms"]["median"]]
    p99 = [lat["latency_ms"]["p99"], lat["jitter_ms"]["p99"], rec["loop"]["jitter_ms"]["p99"]]
    x = np.arange(len(names))
    ax.bar(x - 0.2, med, 0.4, label="median")
    ax.bar(x + 0.2, p99, 0.4, label="p99")
    ax.axhline(lat["period_ms"], color="k", ls="--", lw=1, label="control period")
    ax.axhline(2.0, color="r", ls=":", lw=1, label="jitter target 2 ms")
    ax.set_xticks(x, names)
    ax.set_ylabel("ms")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
