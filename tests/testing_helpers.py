"""What several test modules share that is not a fixture: a synthetic episode with known answers,
the real pygame keyboard with scripted key events, and the real-time loop's pacing check."""

from __future__ import annotations

import time

import numpy as np

from roboscope_gym.assessment.episode import Episode
from roboscope_gym.teleop.device import InputDevice

FPS = 25.0
DT = 1 / FPS


def synthetic(task="target_touch", n=100, speed=0.02, **kw) -> Episode:
    """Both tips on straight lines at `speed` (m/s) along x, the shafts along -z."""
    t = np.arange(n) * DT
    tip = np.zeros((n, 2, 3))
    tip[:, 0, 0] = speed * t
    tip[:, 1, 0] = -speed * t
    axis = np.tile([0.0, 0.0, -1.0], (n, 2, 1))
    base = dict(source="synthetic", index=0, task=task, trainee="t", fps=FPS, ticks_per_step=5, tip=tip, axis=axis,
                jaw=np.zeros((n, 2)), rcm_error=np.zeros((n, 2)), force_port=np.zeros((n, 2)),
                force_tissue=np.zeros((n, 2)), action=np.zeros((n, 10)), success=True)
    base.update(kw)
    return Episode(**base)


class PostingKeys(InputDevice):
    """The real pygame keyboard, with key events posted to the window's queue at given polls of the
    control loop (`teleop.loop`, which polls with the env's view, once a tick), as a trainee's key
    presses arrive from the OS. The session's own polls between episodes (the reset phase while
    the writer gets ready, the scorecard: `poll(None)`) pass the events on but count for nothing:
    how many there are depends on how busy the machine is."""

    name = "keyboard"

    def __init__(self, keyboard, script: dict[int, tuple[int, bool]]):
        self.kb, self.script, self.polls = keyboard, script, 0
        self.times: list[float] = []  # the wall clock at each poll (one per control tick)

    def open(self):
        self.kb.open()

    def close(self):
        self.kb.close()

    def reset(self):
        self.kb.reset()

    def poll(self, view=None):
        import pygame

        if view is None:  # not the control loop's
            return self.kb.poll(view)
        self.polls += 1
        self.times.append(time.perf_counter())
        if self.polls in self.script:
            key, down = self.script[self.polls]
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN if down else pygame.KEYUP, key=key, mod=0))
        return self.kb.poll(view)


def assert_paced(loop: dict, times: list[float]) -> None:
    """The loop ran on the wall clock, period by period: it measured each tick's lateness, and no
    tick started before its deadline (the second tick's is at least a period after the first
    tick's start, each later one a period after the one before, a late tick only moves them
    later), so 80 ticks span at least 78 periods; one more of slack for the moment between the
    first tick's start and its poll. A loop running flat out takes a fraction of that; a busy
    machine only makes ticks later, and how late (the jitter) is the benchmarks' figure
    (`roboscope bench teleop`), not a test's."""
    period = loop["period_ms"] / 1e3
    assert loop["ticks"] == 80 and len(times) >= 80 and loop["jitter_ms"]["median"] >= 0, loop
    span = times[79] - times[0]
    assert span >= 77 * period, (span, loop)


def save_act(folder, cfg, stats: dict):
    """An untrained ACT policy of `cfg` saved to `folder` as lerobot-train saves a checkpoint: the
    weights and the pre- and post-processors made from `stats` (feature -> {"mean", "std"})."""
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    ACTPolicy(cfg).save_pretrained(folder)
    pre.save_pretrained(folder)
    post.save_pretrained(folder)
    return folder
