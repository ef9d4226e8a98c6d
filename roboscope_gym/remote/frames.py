"""The console's pictures, made off the control thread: the endoscope's frames JPEG-encoded in one
thread (`FrameEncoder`), the digital twin rendered from each page's own camera in another
(`TwinRenderer`). Both hand their bytes to a callback (the hub, which sends them on its event
loop), keep only the newest frame when they fall behind and never block the teleoperation loop:
the loop only stores a reference (`offer`).

Pillow encodes (libjpeg-turbo; it releases the GIL while it does) and MuJoCo renders (it releases
the GIL too), so the 125 Hz loop keeps its core.
"""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from PIL import Image

from roboscope_gym.model.cameras import make_renderer, pose_scene, scene_option
from roboscope_gym.model.markers import add_markers


def encode_jpeg(image: np.ndarray, quality: int = 80) -> bytes:
    """uint8 H x W x 3 (RGB) -> JPEG bytes."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image[..., :3])).save(buf, format="JPEG", quality=int(quality))
    return buf.getvalue()


class _Latest:
    """A one-slot mailbox between threads: `put` replaces what is there, `take` waits for it."""

    def __init__(self) -> None:
        self._cv = threading.Condition()
        self._item = None
        self._closed = False

    def put(self, item) -> None:
        with self._cv:
            self._item = item
            self._cv.notify()

    def take(self, timeout: float | None = None):
        with self._cv:
            self._cv.wait_for(lambda: self._item is not None or self._closed, timeout)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed


class FrameEncoder:
    """Endoscope images -> JPEG -> `deliver(jpeg, captured_s)`, in a thread of its own. When a
    frame arrives before the last one was encoded, the older one is dropped (counted)."""

    def __init__(self, deliver: Callable[[bytes, float], None], quality: int = 80) -> None:
        self.deliver, self.quality = deliver, quality
        self._box = _Latest()
        self.encoded = self.dropped = 0
        self.encode_s: list[float] = []
        self._thread = threading.Thread(target=self._run, name="roboscope-jpeg", daemon=True)
        self._thread.start()

    def offer(self, image: np.ndarray, captured_s: float) -> None:
        """Called from the loop's thread: only a reference changes hands (the image is not
        written again: the recorder hands each frame's own array)."""
        if self._box._item is not None:
            self.dropped += 1
        self._box.put((image, captured_s))

    def _run(self) -> None:
        while not self._box.closed:
            item = self._box.take(0.5)
            if item is None:
                continue
            image, captured = item
            t0 = time.perf_counter()
            jpeg = encode_jpeg(image, self.quality)
            self.encode_s.append(time.perf_counter() - t0)
            del self.encode_s[:-500]
            self.encoded += 1
            self.deliver(jpeg, captured)

    def close(self) -> None:
        self._box.close()
        self._thread.join(5.0)


@dataclass(frozen=True)
class TwinCamera:
    """A page's camera on the twin: MuJoCo's free camera about the box (degrees, m). The default
    is the model's overview camera (from the front, 31 deg above, 1.22 m)."""

    azimuth: float = 90.0
    elevation: float = -31.0
    distance: float = 1.22
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.12)

    def mjv(self) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.azimuth, cam.elevation, cam.distance = self.azimuth, self.elevation, self.distance
        cam.lookat[:] = self.lookat
        return cam


class TwinRenderer:
    """The digital twin as each page turns it: every 1 / `fps` s, the newest scene state
    (`offer`, a `scene_state()`) rendered once per distinct camera of `cameras()` (at most
    `max_views`; pages beyond that see the default view) and handed out as `deliver(conn_ids, jpeg,
    captured_s)`. The box is drawn see-through, as from the overview camera."""

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int], cameras: Callable[[], dict[int, TwinCamera]],
                 deliver: Callable[[list[int], bytes, float], None], fps: float = 5.0, max_views: int = 4,
                 quality: int = 75) -> None:
        self.model, self.size = model, (int(size[0]), int(size[1]))
        self.cameras, self.deliver = cameras, deliver
        self.period, self.max_views, self.quality = 1.0 / float(fps), int(max_views), quality
        self._box = _Latest()
        self.rendered = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="roboscope-twin", daemon=True)
        self._thread.start()

    def offer(self, state: tuple, captured_s: float) -> None:
        self._box.put((state, captured_s))

    def _views(self) -> dict[TwinCamera, list[int]]:
        by_cam: dict[TwinCamera, list[int]] = {}
        for conn, cam in self.cameras().items():
            if cam not in by_cam and len(by_cam) >= self.max_views:
                cam = TwinCamera()
            by_cam.setdefault(cam, []).append(conn)
        return by_cam

    def _run(self) -> None:
        try:
            renderer = make_renderer(self.model, *self.size)  # the GL context lives in this thread
            data = mujoco.MjData(self.model)
        except BaseException as e:  # noqa: BLE001 - reported by the hub's status (no twin view, the console goes on)
            self.error = e
            return
        option = scene_option("overview")
        try:
            while not self._box.closed:
                t0 = time.perf_counter()
                item = self._box.take(0.5)
                if item is None:
                    continue
                views = self._views()
                if views:
                    state, captured = item
                    pose_scene(self.model, data, state)
                    for cam, conns in views.items():
                        renderer.update_scene(data, camera=cam.mjv(), scene_option=option)
                        add_markers(renderer.scene, getattr(state, "markers", ()), self.model, data)  # the task's
                        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                            renderer.scene.flags[flag] = 0  # a view to turn, not a picture: half the cost on a CPU
                        self.deliver(conns, encode_jpeg(renderer.render(), self.quality), captured)
                        self.rendered += 1
                rest = self.period - (time.perf_counter() - t0)
                if rest > 0:
                    time.sleep(rest)
        except BaseException as e:  # noqa: BLE001 - reported by the hub's status
            self.error = e
        finally:
            renderer.close()

    def close(self) -> None:
        self._box.close()
        self._thread.join(5.0)
