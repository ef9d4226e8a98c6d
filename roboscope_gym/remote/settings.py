"""`roboscope serve`'s settings, checked before anything is built (this module imports nothing heavy,
so a refused setting is refused at once)."""

from __future__ import annotations

import ipaddress
import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from roboscope_gym.recording.settings import SessionConfig

ROLES = ("operator", "supervisor", "observer", "instructor")
DEFAULT_PORT = 8765
#: the interpreter's thread switch interval while the console runs (s)
GIL_SWITCH_S = 0.0005


def new_tokens() -> dict[str, str]:
    """One random token per role (192 bits each)."""
    return {role: secrets.token_urlsafe(24) for role in ROLES}


class ServeError(ValueError):
    """A setting `roboscope serve` refuses (it names the setting and what to do)."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve anywhere


@dataclass
class ServeConfig:
    """`roboscope serve`'s settings: the server's, and those of the session it records (whose
    defaults are `SessionConfig`'s, but for the task and the number of episodes)."""

    task: str = "peg_transfer"
    backend: str = SessionConfig.backend
    rig: Path | None = None
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT  # 0: any free port
    #: binding anywhere but loopback needs this (and prints a warning)
    allow_remote: bool = False
    #: origins of pages allowed besides the server's own (a reverse proxy's public https address)
    allow_origins: tuple[str, ...] = ()
    #: the dataset folder (default: recordings/<task>-<UTC time>, in the working folder)
    root: Path | None = None
    trainee: str = SessionConfig.trainee
    episodes: int = 10
    seed: int = SessionConfig.seed
    episode_time_s: float | None = SessionConfig.episode_time_s
    image_size: tuple[int, int] = SessionConfig.image_size
    twin_size: tuple[int, int] = (240, 320)
    twin_fps: float = 5.0
    jpeg_quality: int = 80
    vcodec: str = SessionConfig.vcodec
    control_rate_hz: float | None = SessionConfig.control_rate_hz
    resume: bool = SessionConfig.resume
    task_kwargs: dict | None = SessionConfig.task_kwargs
    scorecard_s: float | None = SessionConfig.scorecard_s
    #: with the ur backend: the guided recovery after a hardware stop (on the server's terminal)
    recovery: Callable[..., bool] | None = None
    #: the usability study's questionnaires ("sus", "tlx") the operator's page asks at the session's end
    questionnaires: tuple[str, ...] = SessionConfig.questionnaires
    #: the tokens of the roles (default: new random ones)
    tokens: dict[str, str] = field(default_factory=new_tokens)

    def checked(self) -> ServeConfig:
        if not is_loopback(self.host) and not self.allow_remote:
            raise ServeError(f"--host {self.host} would let other machines reach the console: bind to 127.0.0.1 "
                             "(the default) behind a reverse proxy with TLS, or add --allow-remote if you mean it")
        if not 0 <= int(self.port) <= 65535:
            raise ServeError(f"--port {self.port}: a port is 0 (any free one) to 65535")
        if self.backend not in ("sim", "ur"):
            raise ServeError(f"--backend {self.backend!r}: sim (the simulation) or ur (the real arms, with --rig)")
        if self.backend == "ur" and self.rig is None:
            raise ServeError("--backend ur needs --rig: the trainer's rig file (a template: roboscope rig init "
                             "rig.toml)")
        if self.backend == "sim" and self.rig is not None:
            raise ServeError("--rig is for --backend ur (the real arms); the simulation needs no rig file")
        if self.episodes < 1:
            raise ServeError(f"--episodes {self.episodes}: at least 1")
        for o in self.allow_origins:
            if not o.startswith(("http://", "https://")) or o.rstrip("/") != o:
                raise ServeError(f"--allow-origin {o!r}: an origin is scheme://host[:port], e.g. https://trainer.example.org")
        if self.root is None:
            stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
            self.root = Path("recordings") / f"{self.task}-{stamp}"
        return self


