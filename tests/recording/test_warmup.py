"""The first frame comes before the slow parts of a session's start (part 1 of issue 26): the
control kernels compile in a child process (`recording.warmup`) and the dataset writer opens in a
thread (LeRobot's import) while the window shows the scene; the attempt starts once both are done."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import roboscope_gym
from roboscope_gym.dataset.writer import RecordingError
from roboscope_gym.recording import session as sess
from roboscope_gym.recording import warmup
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.teleop.device import NEXT, DeviceInput, InputDevice
from roboscope_gym.teleop.devices.policy import expert_device

TASK = "trajectory_tracking"
SMALL = (96, 128)


class _Window:
    def __init__(self):
        self.shown = []
        self.quit_requested = False

    def show(self, images, overlay):
        self.shown.append(overlay)


class _Compiling:
    """A warm-up that is done after `polls` questions."""

    def __init__(self, polls: int):
        self.left = polls

    def done(self) -> bool:
        self.left -= 1
        return self.left < 0

    def elapsed(self) -> float:
        return 3.0


class _Eager(InputDevice):
    """The trainee presses the Right arrow (start now) at once, and then nothing."""

    name = "eager"

    def __init__(self):
        self.polls = 0

    def poll(self, view=None):
        self.polls += 1
        inp = DeviceInput.idle()
        if self.polls == 1:
            inp.events = (NEXT,)
        return inp


def test_the_scene_shows_while_the_controls_compile_and_the_attempt_waits_for_them(tmp_path):
    cfg = SessionConfig(task=TASK, root=tmp_path / "w", episodes=1, device="keyboard", realtime=True,
                        reset_time_s=0.0, episode_time_s=0.2, image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    window, compiling = _Window(), _Compiling(polls=12)
    # the Right arrow while the controls compile does not start the attempt: it starts once they are done
    result = sess._reset_phase(cfg, env, _Eager(), window, 0, sess._Waits(None, compiling))
    env.close()
    assert result == NEXT and compiling.left < 0
    statuses = [o["status"] for o in window.shown]
    assert len(statuses) >= 3 and all(s.startswith("getting ready: compiling the controls") for s in statuses)
    assert window.shown[0]["help"][0] == env.task_description


def test_the_first_frame_shows_the_scene_before_the_first_reset(tmp_path):
    """The reset places the tools by the arms' kinematics (numba kernels, seconds to compile on a
    fresh install) while LeRobot imports in the writer's thread: the window's first frame comes
    before both, with the box drawn (not the dark loading frame), and says it is getting ready."""
    cfg = SessionConfig(task="peg_transfer", root=tmp_path / "p", episodes=1, device="expert", realtime=False,
                        episode_time_s=0.1, image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    window, order = _Window(), []
    window.show = lambda images, overlay: order.append(("frame", images, overlay))
    window.draws_given_images = True  # as the on-site window (`OnsiteWindow`)
    reset = env.reset
    env.reset = lambda **kw: (order.append(("reset", None, None)), reset(**kw))[1]
    record_session(cfg, expert_device(env), env=env, window=window)
    env.close()
    assert order[0][0] == "frame", [o[0] for o in order[:3]]
    _, images, overlay = order[0]
    image = next(iter(images.values()))
    assert image.shape == (*SMALL, 3) and image.mean() > 40 and image.std() > 5  # the box, lit
    assert overlay["status"].startswith("getting ready") and overlay["help"][0] == env.task_description


def test_a_refused_folder_is_refused_before_the_scene_and_a_writer_error_ends_the_session(tmp_path):
    (tmp_path / "exists").mkdir()
    cfg = SessionConfig(task=TASK, root=tmp_path / "exists", episodes=1, device="expert", realtime=False,
                        episode_time_s=0.2, image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    window = _Window()
    with pytest.raises(RecordingError, match="already exists"):
        record_session(cfg, expert_device(env), env=env, window=window)
    assert window.shown == []  # refused at once, as before the writer opened in a thread
    # an error of the writer's own (a codec this machine cannot use), raised in its thread, reaches
    # the caller before the first frame is recorded; nothing is left behind but LeRobot's folder
    bad = SessionConfig(task=TASK, root=tmp_path / "codec", episodes=1, device="expert", realtime=False,
                        episode_time_s=0.2, image_size=SMALL, vcodec="no-such-codec")
    closed = []
    dev = expert_device(env)
    dev.close = lambda: closed.append(True)
    with pytest.raises(RecordingError, match="no-such-codec"):
        record_session(bad, dev, env=env, window=window)
    env.close()
    assert closed == [True]


def test_every_module_with_compiled_kernels_is_warmed():
    package = Path(roboscope_gym.__file__).parent
    found = {".".join(p.relative_to(package.parent).with_suffix("").parts) for p in package.rglob("*.py")
             if re.search(r"^@njit", p.read_text(), re.M)}
    assert found and found <= set(warmup.KERNEL_MODULES), sorted(found - set(warmup.KERNEL_MODULES))


@pytest.mark.slow
def test_after_the_warmup_a_session_compiles_nothing(tmp_path):
    """On an empty numba cache (a fresh install), the warm-up child compiles every kernel a
    session's reset and steps call: a session after it loads all of them from the cache."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    env.pop("NUMBA_DISABLE_JIT", None)
    probe_cache = "from roboscope_gym.recording import warmup as w; print(w.kernels_cached())"
    before = subprocess.run([sys.executable, "-c", probe_cache], env=env, capture_output=True, text=True, timeout=300)
    assert before.stdout.strip() == "False", before.stderr[-2000:]
    run = subprocess.run([sys.executable, "-m", "roboscope_gym.recording.warmup", TASK], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    probe = textwrap.dedent(f"""
        import numpy as np
        from roboscope_gym.recording import warmup
        from roboscope_gym.recording.session import SessionConfig, make_env
        from roboscope_gym.teleop.devices.policy import expert_device
        from roboscope_gym.teleop.loop import TeleopLoop
        assert warmup.kernels_cached()
        env = make_env(SessionConfig(task={TASK!r}, root="unused", cameras=()))
        env.reset(seed=7)
        dev = expert_device(env)
        dev.open(); dev.reset()
        loop = TeleopLoop(env, dev, realtime=False)
        loop.start()
        for _ in range(20):
            loop.run_step([], render=False)
        rng = np.random.default_rng(0)
        for _ in range(20):
            env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        ds = warmup.kernel_dispatchers()
        missed = sorted(d.__name__ for d in ds if d.stats.cache_misses)
        hits = sum(len(d.stats.cache_hits) for d in ds)
        print("missed", missed, "hits", hits)
    """)
    after = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=300)
    assert after.returncode == 0, after.stderr[-3000:]
    missed, hits = re.search(r"missed (\[.*\]) hits (\d+)", after.stdout).groups()
    assert missed == "[]" and int(hits) >= 5, after.stdout
