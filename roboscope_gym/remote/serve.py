"""`roboscope serve`: the off-site console. One process runs three things:

- the **session** (its own thread): `recording.session.record_session`, exactly as `roboscope
  record` runs it on site, with the browser's keyboard (`WebKeyboard`) as its device and the hub
  (`RemoteWindow`) as its window; episodes are saved to a LeRobot dataset with ``mode: "remote"``;
- the **pictures** (two threads): the endoscope's JPEG frames and the twin's view (`frames`);
- the **web server** (uvicorn, the main thread or a thread of its own): the page and its websocket
  (`app`), the hub on its event loop.

It binds to loopback unless told otherwise (`allow_remote`): a real remote session goes through a
reverse proxy with TLS in front of it (the README says how).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import socket
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from roboscope_gym.remote import protocol as P
from roboscope_gym.remote.device import WebKeyboard
from roboscope_gym.remote.frames import FrameEncoder, TwinRenderer
from roboscope_gym.remote.hub import Hub, RemoteWindow
from roboscope_gym.remote.settings import GIL_SWITCH_S, ROLES, ServeConfig, ServeError
from roboscope_gym.teleop.devices.keyboard import KEY_HELP, TABLE_I

if TYPE_CHECKING:
    import uvicorn

log = logging.getLogger("roboscope.remote")


class RemoteConsole:
    """The console over one env. `start()` serves in background threads (tests, the benchmark);
    `run()` serves in this thread until Ctrl-C (the CLI). `urls` has each role's address."""

    def __init__(self, cfg: ServeConfig, env=None):
        # deferred: the writer and the recorder pull in Pinocchio and SciPy (~2 s); importing this module
        # stays light
        from roboscope_gym.dataset.writer import check_destination, require_dataset
        from roboscope_gym.recording.session import SessionConfig, make_env

        self.cfg = cfg = cfg.checked()
        assert cfg.root is not None, "checked() names a root"
        root = Path(cfg.root)
        if cfg.resume:
            require_dataset(root, "; --resume adds episodes to an existing dataset")
        else:
            check_destination(root)
        self.session_cfg = SessionConfig(
            task=cfg.task, root=root, episodes=cfg.episodes, device="keyboard", cameras=("endoscope",),
            image_size=cfg.image_size, trainee=cfg.trainee, seed=cfg.seed, realtime=True,
            episode_time_s=cfg.episode_time_s, control_rate_hz=cfg.control_rate_hz, vcodec=cfg.vcodec,
            resume=cfg.resume, task_kwargs=cfg.task_kwargs, backend=cfg.backend, rig=cfg.rig, mode="remote",
            wait_for_start=True, scorecard_s=cfg.scorecard_s, recovery=cfg.recovery)
        self.env = env if env is not None else make_env(self.session_cfg)
        # deferred: LeRobot's writer imports torch and more (~9 s): here, before the URLs are printed,
        # not in the session's thread while a trainee waits at the page
        import lerobot.configs.video
        import lerobot.datasets.lerobot_dataset  # noqa: F401 (imported to be loaded: see above)
        c = self.env.cfg.command
        self.session_cfg.speed = c.speed_default
        self.device = WebKeyboard(self.env.cfg.teleop.watchdog_s)

        about = {"task": self.env.task_name, "description": self.env.task_description, "backend": cfg.backend,
                 "table": [[m, list(a), list(b)] for m, a, b in TABLE_I], "help": list(KEY_HELP),
                 "speed": [c.speed_min, c.speed_max, c.speed_step, c.speed_default],
                 "watchdog_ms": 1e3 * self.env.cfg.teleop.watchdog_s, "fps": self.env.cfg.control.fps,
                 "image": list(cfg.image_size), "trainee": cfg.trainee}
        self.hub = Hub(self.device, cfg.tokens, about, tuple(cfg.allow_origins), notes_root=root,
                       questionnaires=tuple(cfg.questionnaires))
        self.socket = _bind(cfg.host, int(cfg.port))
        self.port = self.socket.getsockname()[1]
        shown = f"[{cfg.host}]" if ":" in cfg.host else cfg.host
        self.base_url = f"http://{shown}:{self.port}"
        self.urls = {role: f"{self.base_url}/?token={cfg.tokens[role]}" for role in ROLES}
        self.summary: dict | None = None
        self.error: BaseException | None = None
        self._server: uvicorn.Server | None = None
        self._switch_interval: float | None = None  # the interpreter's while the console shares the GIL
        self._threads: list[threading.Thread] = []
        self.window: RemoteWindow | None = None

    # --- the parts -----------------------------------------------------------------------------

    def _app(self):
        from roboscope_gym.remote.app import create_app  # deferred: the web app pulls in FastAPI (~0.5 s)

        return create_app(self.hub)

    def _server_config(self):
        # deferred: uvicorn and its protocols (~70 ms), only once the console serves
        from roboscope_gym.remote.guard import uvicorn_config

        return uvicorn_config(self._app())

    def _on_startup(self) -> None:
        hub = self.hub
        hub.loop = asyncio.get_running_loop()
        # kept: the event loop holds only a weak reference to a task
        self._status_task = hub.loop.create_task(hub.status_task())
        hub.encoder = FrameEncoder(lambda jpeg, t: hub.frame_from_thread(P.ENDOSCOPE, jpeg, t), self.cfg.jpeg_quality)
        hub.twin = TwinRenderer(self.env.model, self.cfg.twin_size, hub.cameras,
                                lambda ids, jpeg, t: hub.frame_from_thread(P.TWIN, jpeg, t, ids), self.cfg.twin_fps)
        self.window = RemoteWindow(hub, self.env, hub.encoder, hub.twin)
        t = threading.Thread(target=self._session, name="roboscope-session", daemon=True)
        self._threads.append(t)
        t.start()

    def _session(self) -> None:
        from roboscope_gym.recording.session import record_session  # deferred: the recorder, as in __init__

        hub = self.hub
        hub.from_thread(hub.set_session, "running", f"recording into {self.cfg.root}")

        attempts = itertools.count(1)

        def on_episode(info) -> None:
            a = info.assessment or {}
            hub.from_thread(hub.add_score, {
                # "attempt": this session's count, as the pages' "episode k/n" (the dataset's index
                # differs with --resume); "episode": the dataset's index (notes name it)
                "attempt": next(attempts), "episode": info.episode_index, "trainee": info.trainee,
                "success": info.success,
                # the attempt's time (paused frames left out) where it was scored, else the recording's
                "time_s": a.get("time_s", info.duration_s), "duration_s": info.duration_s,
                "end_reason": info.end_reason, "score": a.get("normalised"),
                "raw": a.get("raw"), "passed": a.get("passed"), "counted": a.get("counted", not info.interventions),
                "interventions": info.interventions or [], "recorded_at": info.recorded_at})

        try:
            self.summary = record_session(self.session_cfg, self.device, env=self.env, window=self.window,
                                          on_episode=on_episode)
            n = len(self.summary["episodes"])
            hub.from_thread(hub.set_session, "over", f"session over: {n} episode(s) saved to {self.cfg.root}")
            if self.cfg.questionnaires:  # the operator's page asks them now (the server keeps serving)
                hub.from_thread(hub.ask_questionnaires, [int(e["episode_index"]) for e in self.summary["episodes"]])
        except BaseException as e:  # shown on every page and raised by stop()
            self.error = e
            log.exception("the session failed")
            hub.from_thread(hub.set_session, "failed", f"the session stopped: {type(e).__name__}: {e}")
        finally:
            for part in (hub.encoder, hub.twin):
                if part is not None:
                    part.close()
            self._close_env()  # here: the env's renderers belong to this thread's OpenGL context

    def _close_env(self) -> None:
        try:
            self.env.close()
        except Exception:  # closing what is left; the session's own error is kept
            log.exception("closing the environment failed")

    def questionnaires_left(self) -> list[str]:
        """The questionnaires asked on the operator's page and not answered or skipped yet."""
        survey = self.hub.survey
        return list(survey["pending"]) if survey is not None else []

    # --- running -------------------------------------------------------------------------------

    def _serve_forever(self) -> None:
        import uvicorn  # deferred: uvicorn (~70 ms), as in _server_config

        config = self._server_config()
        self._server = server = uvicorn.Server(config)
        console = self

        async def main() -> None:
            config.load()
            console._on_startup()
            await server.serve(sockets=[console.socket])

        asyncio.run(main())

    def _share_the_gil(self) -> None:
        # the control loop shares the interpreter with the web server and the picture threads: a
        # thread waiting for the GIL gets it after at most this long (CPython's default is 5 ms,
        # most of a 125 Hz period). Process-wide, so `stop` puts the old value back
        self._switch_interval = interval = sys.getswitchinterval()
        sys.setswitchinterval(min(interval, GIL_SWITCH_S))

    def _restore_the_gil(self) -> None:
        interval = getattr(self, "_switch_interval", None)
        if interval is not None:
            sys.setswitchinterval(interval)
            self._switch_interval = None

    def start(self, timeout: float = 30.0) -> RemoteConsole:
        """Serve in a background thread; returns once the server answers."""
        self._share_the_gil()
        t = threading.Thread(target=self._serve_forever, name="roboscope-http", daemon=True)
        self._threads.insert(0, t)
        t.start()
        t_end = time.monotonic() + timeout
        while not (self._server is not None and self._server.started):
            if time.monotonic() > t_end or not t.is_alive():
                raise RuntimeError("the console's web server did not start")
            time.sleep(0.02)
        return self

    def run(self) -> None:
        """Serve in this thread until Ctrl-C (uvicorn handles the signal), then end the session."""
        self._share_the_gil()
        try:
            self._serve_forever()
        except KeyboardInterrupt:
            pass  # uvicorn re-raises the Ctrl-C it handled: the server has stopped, as asked
        finally:
            self._end_session()
            self._restore_the_gil()

    def _end_session(self, timeout: float = 60.0) -> None:
        if self.window is not None:
            self.window.quit_requested = True  # the session saves the episode in progress and ends
        for t in self._threads:
            if t.name == "roboscope-session":
                t.join(timeout)
        if not any(t.name == "roboscope-session" for t in self._threads):
            self._close_env()  # the session never started (it closes the env itself)

    def stop(self, timeout: float = 60.0) -> None:
        """End the session (the episode in progress is saved, as with Esc) and the server."""
        self._end_session(timeout)
        if self._server is not None:
            self._server.should_exit = True
        for t in self._threads:
            t.join(timeout)
        self.socket.close()
        self._restore_the_gil()

    def __enter__(self) -> RemoteConsole:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        raise ServeError(f"cannot listen on {host}:{port} ({e.strerror}): another program may use the port; "
                         "pick another with --port (0: any free one)") from None
    sock.listen(64)
    sock.set_inheritable(True)
    return sock
