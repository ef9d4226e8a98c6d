"""Rendering off the control thread: a thread with its own MjData and renderer (MuJoCo releases
the GIL while it renders, so the 125 Hz loop keeps ticking on the other core).

The teleoperation loop hands it each step's scene (`RoboScopeEnv.scene_state()`) and picks the
images up a tick or two later; a 240 x 320 image takes about 5 ms, most of a 125 Hz period and more
than a 500 Hz one, so rendering in the loop's own thread would delay ticks.
"""

from __future__ import annotations

import queue
import threading

import mujoco
import numpy as np

from roboscope_gym.model.cameras import make_renderer, render_cameras


class RenderThread:
    def __init__(self, model: mujoco.MjModel, cameras: tuple[str, ...], image_size: tuple[int, int]):
        self.model, self.cameras, self.size = model, tuple(cameras), tuple(image_size)
        self._jobs: queue.Queue = queue.Queue()
        self._done: dict[int, dict[str, np.ndarray]] = {}
        self._cv = threading.Condition()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="roboscope-render", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            # the OpenGL (EGL) context belongs to the thread that makes it: everything GL lives here
            renderer = make_renderer(self.model, *self.size)
            data = mujoco.MjData(self.model)
        except BaseException as e:  # reported to the caller at the next result()
            with self._cv:
                self._error = e
                self._cv.notify_all()
            return
        try:
            while (job := self._jobs.get()) is not None:
                key, state = job
                images = render_cameras(renderer, self.model, data, state, self.cameras)
                with self._cv:
                    self._done[key] = images
                    self._cv.notify_all()
        except BaseException as e:
            with self._cv:
                self._error = e
                self._cv.notify_all()
        finally:
            renderer.close()

    def submit(self, key: int, state: tuple) -> None:
        """Render `state` (a `scene_state()`) under `key`; returns at once."""
        self._jobs.put((key, state))

    def ready(self, key: int) -> bool:
        """Whether `key` is rendered (or the thread failed: `result` then raises at once)."""
        with self._cv:
            return key in self._done or self._error is not None

    def result(self, key: int, timeout: float = 5.0) -> dict[str, np.ndarray]:
        """The images of `key` (waits for them if they are not ready yet)."""
        with self._cv:
            ok = self._cv.wait_for(lambda: key in self._done or self._error is not None, timeout)
            if self._error is not None:
                raise RuntimeError(f"the render thread failed: {self._error!r}") from self._error
            if not ok:
                raise TimeoutError(f"frame {key} was not rendered within {timeout} s")
            return self._done.pop(key)

    def close(self) -> None:
        self._jobs.put(None)
        self._thread.join(10.0)
