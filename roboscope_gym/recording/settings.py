"""A recording session's settings (`SessionConfig`): the one place their defaults are written.

This module imports nothing heavy (no MuJoCo, numba or LeRobot), so that `roboscope`'s commands
read the defaults when the command line is built and `roboscope --help` stays fast; the session
itself is `recording.session`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from roboscope_gym.dataset.durability import default_repo_id

if TYPE_CHECKING:
    from roboscope_gym.policies.assist import Assistance

#: the scorecard's default time on screen in real-time sessions (s)
SCORECARD_S = 5.0


@dataclass
class SessionConfig:
    """What a recording session records and how: `task` from `device` into the dataset at `root`
    (`recording.session.record_session` runs it; `roboscope record` and `roboscope serve` build it
    from their options, whose defaults are these)."""

    task: str
    root: Path
    episodes: int = 1
    device: str = "keyboard"
    repo_id: str | None = None  # default: local/<folder name>
    cameras: tuple[str, ...] = ("endoscope",)
    image_size: tuple[int, int] = (240, 320)
    trainee: str = "anonymous"
    seed: int = 0  # episode k of the dataset uses seed + k
    realtime: bool = True
    reset_time_s: float = 0.0
    episode_time_s: float | None = None  # default: the task's FLS cut-off
    #: both tools' starting speed (one number or a (left, right) pair); default: the env's (1.0)
    #: for policies, the slider's default for people
    speed: float | tuple[float, float] | None = None
    control_rate_hz: float | None = None  # default: the configuration's (125 Hz, UR3 CB3)
    #: the video codec of the cameras' streams: h264 plays in every browser and player (LeRobot's own
    #: default, AV1 libsvtav1, is smaller and plays in fewer)
    vcodec: str = "h264"
    resume: bool = False
    #: how long the window shows the scorecard after each episode (s; the Right arrow dismisses
    #: it, Esc stops); default: 5 s in real-time sessions, none otherwise
    scorecard_s: float | None = None
    #: the task's arguments (e.g. {"n_objects": 2, "round_trip": False} for peg_transfer)
    task_kwargs: dict | None = None
    #: stored with every episode (`EpisodeInfo.labels`): a dict, or `labels(episode_index, seed)`
    #: giving each episode's (e.g. a synthetic trainee's true skill); None: no labels
    labels: dict | Callable[[int, int], dict | None] | None = None
    #: learned assistance (`policies.assist.Assistance`: the starting mode and authority; F5 / F6 /
    #: F7 switch them in the window) with `assist_policy` (a baseline's folder, or "expert"); None:
    #: no assistant at all. An assisted session stores the mode, authority and the trainee's own
    #: command per frame (`ASSIST_FEATURES`) and a summary per episode (`EpisodeInfo.assistance`)
    assistance: Assistance | None = None
    assist_policy: str | None = None
    #: "sim" (the twin) or "ur" (the real arms through ur_rtde, or their stand-in: `rig`)
    backend: str = "sim"
    #: the rig file (path) of the ur backend
    rig: str | Path | None = None
    #: after a hardware stop (the episode it ended is saved, truncated; or the reset before an
    #: episode refused): `recovery(env, stop, episode)` (the `HardwareError.to_dict()`, the saved
    #: episode's index or None) runs the guided recovery and returns True to go on recording,
    #: False to stop (everything saved stays). None: the session stops
    recovery: Callable | None = None
    #: "onsite" (the window beside the trainer) or "remote" (the browser console, `roboscope serve`):
    #: stored with every episode (`EpisodeInfo.mode`)
    mode: str = "onsite"
    #: the reset phase before each episode lasts until the device sends NEXT (the remote console's
    #: Start button or Right arrow) instead of `reset_time_s`: nobody may be at the keys yet
    wait_for_start: bool = False
    #: the usability study's questionnaires asked at the session's end ("sus", "tlx":
    #: `assessment.questionnaires`), stored in the dataset's meta/roboscope_questionnaires.jsonl;
    #: () asks none
    questionnaires: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        """The numbers a session runs by, checked before anything is built or written: a
        `ValueError` naming the setting and what it takes."""
        def whole(name: str, value, low: int) -> None:
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}, got {value!r}")

        whole("episodes", self.episodes, 1)
        # resumed, episode k is the dataset's k-th (after those saved): a negative seed may then
        # give seeds >= 0 (the synthetic trainees' datasets replay seeds 0.. for every subject);
        # the session refuses an episode whose seed would be negative (`record_session`)
        whole("seed (episode k uses seed + k; Gymnasium takes no negative seed)", self.seed,
              -(1 << 62) if self.resume else 0)
        for name, value, zero_ok in (("episode_time_s (--episode-time)", self.episode_time_s, False),
                                     ("reset_time_s (--reset-time)", self.reset_time_s, True),
                                     ("scorecard_s", self.scorecard_s, True)):
            if value is None:
                continue
            if (isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
                    or value < 0 or (value == 0 and not zero_ok)):
                raise ValueError(f"{name} must be a finite number of seconds {'>= 0' if zero_ok else '> 0'}, got "
                                 f"{value!r}")

    @property
    def dataset_repo_id(self) -> str:
        return self.repo_id or default_repo_id(self.root)

    @property
    def scorecard_hold_s(self) -> float:
        if self.scorecard_s is not None:
            return max(0.0, float(self.scorecard_s))
        return SCORECARD_S if self.realtime else 0.0
