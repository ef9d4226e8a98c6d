"""Synthetic trainees: the scripted experts made less skilled, factor by factor, for labelled data.

No human recordings exist yet, and a learned skill scorer needs labels. A synthetic subject is a
seed with a persistent style: a true latent skill in [0, 1] and the `SkillFactors` drawn from it
(`sample_subject`). A `SyntheticTrainee` wraps a task's scripted expert
(`roboscope_gym.tasks.make_expert`) and degrades its 10-number command, one factor at a time, before
it reaches the env; it acts only through the command, like any device. `synthetic_device` makes it
a `PolicyDevice`, so the recorder records it exactly like a trainee, and `recording.synthetic.generate_dataset` records
every subject of every level into one LeRobot dataset with the labels in each episode's line of
``meta/roboscope_episodes.jsonl`` (`EpisodeInfo.labels`).

The action (`roboscope_gym.rcm.action`), per tool: 0 in/out, 1 left/right, 2 up/down (the *motion*
components: a tip-velocity command, 1 = full scale), 3 roll, 4 grasp (+ close, - open); the
second tool's are 5..9. Every factor is 0 (or 1.0 for `speed`) for the expert's own command.

What each factor is, and what it does to the command (the order they are applied in):

1. hesitation: pauses; while one lasts the expert is not asked (its script waits too) and the
   motion and roll are zero, the jaws keep their last command.
2. path_inefficiency: a slowly varying detour (smooth low-pass noise, 1.5 s time constant) across the
   commanded direction; the command's norm is kept, so the tip goes further at the same speed.
3. speed: the motion and roll components scaled by `speed`.
4. overshoot: a second-order response (1.5 Hz natural frequency, the damping for the given peak
   overshoot of a step) on the motion components: at decelerations the command goes on, past.
5. excess_force: a push along the shaft (+ in/out) while the expert goes in or the jaws touch
   something, fading over 0.3 s after.
6. tremor: band-limited noise on the motion components (see `TREMOR_BAND_HZ`), always on.
7. grasp_failure and drop: only the grasp components (4 and 9).

The result is clipped to [-1, 1], the range the env accepts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from roboscope_gym.rcm.action import ACTION_DIM, GRASP, ROLL, TOOL_DOF

SKILL_LEVELS = ("novice", "intermediate", "expert")
#: the latent skill of a subject of each level, drawn uniformly in the range
SKILL_RANGES = {"novice": (0.0, 0.35), "intermediate": (0.4, 0.7), "expert": (0.8, 1.0)}
#: the tremor's band at the 25 Hz env rate (Nyquist 12.5 Hz). Physiological tremor is 8-12 Hz; a
#: novice's tense, tired hand adds slower 6-8 Hz components. A subject's centre frequency is drawn
#: in 7-10 Hz (`SkillFactors.tremor_hz`), the band pass is `TREMOR_Q` wide around it (about +-2 Hz)
TREMOR_BAND_HZ = (6.0, 12.0)
TREMOR_Q = 2.0
#: the detour's correlation time (s) and the overshoot response's natural frequency (Hz)
DETOUR_TAU_S = 1.5
OVERSHOOT_HZ = 1.5
#: a drop comes after the closed jaws have carried the tip this far (m, uniform): past the lift
#: off a peg (about 30 mm), so the object falls on the board, not back on its peg
DROP_AFTER_M = (0.035, 0.07)
#: a jaw "in contact" above this force (N), and how long the push of excess force fades (s)
CONTACT_N = 0.2
PUSH_FADE_S = 0.3
MOTION = np.array([0, 1, 2])  # a tool's motion components


@dataclass(frozen=True)
class SkillFactors:
    """How a synthetic trainee departs from the scripted expert. Each factor's unit and range
    (what `sample_subject` draws); the defaults are the expert's own command."""

    #: fraction of the expert's speed (the motion and roll commands are scaled): 1.0 expert, about
    #: 0.35-0.65 novice; range [0.3, 1]
    speed: float = 1.0
    #: tremor amplitude: RMS of the noise added to each motion component, in command units (1 =
    #: full scale, 30 mm/s at speed setting 1); range [0, 0.2] (novice about 0.08-0.15)
    tremor: float = 0.0
    #: centre of the tremor's band (Hz), a subject's style, not a skill; range [7, 10]
    tremor_hz: float = 9.0
    #: pauses per second of the episode (a Poisson process); range [0, 0.5]
    hesitation: float = 0.0
    #: a pause's duration (s), drawn uniformly in this range; lower >= 0.1, upper <= 2
    hesitation_s: tuple[float, float] = (0.3, 0.6)
    #: the detour across the commanded direction relative to the command (about the tangent of
    #: the angle it turns the direction by); range [0, 0.9]
    path_inefficiency: float = 0.0
    #: peak overshoot of the motion command's step response (fraction of the step); range [0, 0.6]
    overshoot: float = 0.0
    #: probability that a jaw close fails (per close): it comes late (0.2-0.6 s), or it lets go
    #: for 0.1-0.3 s after 0.2-0.8 s so the object slips; range [0, 0.7]
    grasp_failure: float = 0.0
    #: probability per carry (each close of a tool's jaws: each tool's grasp of an object in peg
    #: transfer) that the jaw opens mid-carry (after `DROP_AFTER_M` of tip travel) for 0.5 s;
    #: range [0, 0.5]
    drop: float = 0.0
    #: push along the shaft (in/out command units added, + = in) while going in or in contact;
    #: range [0, 0.25]
    excess_force: float = 0.0

    def __post_init__(self):
        checks = {"speed": (0.05, 1.0), "tremor": (0.0, 0.5), "tremor_hz": TREMOR_BAND_HZ, "hesitation": (0.0, 2.0),
                  "path_inefficiency": (0.0, 2.0), "overshoot": (0.0, 0.9), "grasp_failure": (0.0, 1.0),
                  "drop": (0.0, 1.0), "excess_force": (0.0, 0.5)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (isinstance(v, int | float) and lo <= v <= hi):
                raise ValueError(f"SkillFactors.{name} must be a number in [{lo}, {hi}], got {v!r}")
        lo, hi = self.hesitation_s
        if not (0.04 <= lo <= hi <= 5.0):
            raise ValueError(f"SkillFactors.hesitation_s must be (min, max) seconds, 0.04 <= min <= max <= 5; "
                             f"got {self.hesitation_s!r}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["hesitation_s"] = list(self.hesitation_s)
        return d


@dataclass(frozen=True)
class SyntheticSubject:
    """One synthetic trainee: its id, level, seed, latent skill and persistent factors."""

    id: str
    level: str
    seed: int
    skill: float
    factors: SkillFactors = field(default_factory=SkillFactors)

    def labels(self) -> dict:
        """What `EpisodeInfo.labels` holds for this subject's episodes."""
        return {"synthetic": True, "subject": self.id, "skill_level": self.level, "skill": float(self.skill),
                "factors": self.factors.as_dict()}


def _level_index(level: str) -> int:
    if level not in SKILL_LEVELS:
        raise ValueError(f"unknown skill level {level!r}; choose one of {list(SKILL_LEVELS)}")
    return SKILL_LEVELS.index(level)


_ENTROPY = 0x5E1F5  # keeps the subjects' streams apart from other seeded streams


def sample_subject(level: str, subject_seed: int) -> SyntheticSubject:
    """The subject `subject_seed` of `level`: its latent skill, uniform in `SKILL_RANGES[level]`,
    and its factors, each a function of the skill's deficit d = 1 - skill times a subject-specific
    log-normal multiplier (sigma 0.4, one per factor), so the levels' factor distributions overlap:
    speed 1 - 0.65 d, tremor 0.12 d, detour 0.6 d^1.5, overshoot 0.4 d^1.5, push 0.15 d^1.5; the
    faults from e = max(0, d - 0.2) / 0.8 (none for skill >= 0.8): pauses 0.3 e per s, grasp
    failures 0.35 e^2, drops 0.2 e^2. The tremor's centre frequency is drawn in 7-10 Hz.
    Deterministic in (level, subject_seed)."""
    li = _level_index(level)
    if not (isinstance(subject_seed, int | np.integer) and subject_seed >= 0):
        raise ValueError(f"subject_seed must be a whole number >= 0, got {subject_seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence((_ENTROPY, li, int(subject_seed))))
    skill = float(rng.uniform(*SKILL_RANGES[level]))
    d = 1.0 - skill
    # the faults (pauses, fumbled grasps, drops) only below skill 0.8: an expert does not fumble
    e = max(0.0, d - 0.2) / 0.8
    m = np.exp(0.4 * rng.standard_normal(9))  # one multiplier per factor, drawn in this order

    def clip(v, lo, hi):
        return float(min(max(v, lo), hi))

    factors = SkillFactors(
        speed=clip(1.0 - 0.65 * d * m[0], 0.3, 1.0),
        tremor=clip(0.12 * d * m[1], 0.0, 0.2),
        tremor_hz=float(rng.uniform(7.0, 10.0)),
        hesitation=clip(0.3 * e * m[2], 0.0, 0.5),
        hesitation_s=(0.3, clip(0.3 + 1.5 * d * m[3], 0.3, 2.0)),
        path_inefficiency=clip(0.6 * d**1.5 * m[4], 0.0, 0.9),
        overshoot=clip(0.4 * d**1.5 * m[5], 0.0, 0.6),
        grasp_failure=clip(0.35 * e * e * m[6], 0.0, 0.7),
        drop=clip(0.2 * e * e * m[7], 0.0, 0.5),
        excess_force=clip(0.15 * d**1.5 * m[8], 0.0, 0.25),
    )
    return SyntheticSubject(id=f"syn-{level}-{int(subject_seed):02d}", level=level, seed=int(subject_seed),
                            skill=skill, factors=factors)


# --- the signal pieces ------------------------------------------------------------------------------


class _Bandpass:
    """RBJ biquad band pass (0 dB peak) on white noise, scaled to unit RMS: streaming tremor."""

    def __init__(self, f0: float, fs: float, q: float, shape: tuple[int, ...], rng: np.random.Generator):
        w0 = 2 * math.pi * f0 / fs
        alpha = math.sin(w0) / (2 * q)
        a0 = 1 + alpha
        self.b = np.array([alpha, 0.0, -alpha]) / a0
        self.a = np.array([-2 * math.cos(w0), 1 - alpha]) / a0
        # the filter's RMS gain on unit white noise, from its impulse response
        h = np.zeros(2000)
        x1 = x2 = y1 = y2 = 0.0
        for n in range(len(h)):
            x = 1.0 if n == 0 else 0.0
            y = self.b[0] * x + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2
            x2, x1, y2, y1 = x1, x, y1, y
            h[n] = y
        self.gain = float(np.sqrt(np.sum(h * h)))
        self.rng, self.shape = rng, shape
        self.x = np.zeros((2, *shape))
        self.y = np.zeros((2, *shape))
        for _ in range(int(4 * q * fs / f0) + 10):  # start in the steady state
            self.next()

    def next(self) -> np.ndarray:
        x = self.rng.standard_normal(self.shape)
        y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1] - self.a[0] * self.y[0] - self.a[1] * self.y[1]
        self.x = np.stack([x, self.x[0]])
        self.y = np.stack([y, self.y[0]])
        return y / self.gain


class _SecondOrder:
    """y'' = wn^2 (x - y) - 2 zeta wn y' per component, sub-stepped (semi-implicit Euler)."""

    def __init__(self, overshoot: float, dt: float, shape: tuple[int, ...], hz: float = OVERSHOOT_HZ, substeps: int = 10):
        lo = math.log(overshoot)
        self.zeta = -lo / math.sqrt(math.pi**2 + lo * lo)
        self.wn = 2 * math.pi * hz
        self.h, self.n = dt / substeps, substeps
        self.y = np.zeros(shape)
        self.v = np.zeros(shape)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for _ in range(self.n):
            self.v += self.h * (self.wn**2 * (x - self.y) - 2 * self.zeta * self.wn * self.v)
            self.y += self.h * self.v
        return self.y.copy()


class SyntheticTrainee:
    """A scripted expert with a subject's factors: ``reset(view, task, episode_seed)``, then
    ``trainee(view, task, obs) -> action`` (10 numbers in [-1, 1]) once per env step.

    `expert`: the expert to degrade (default: `make_expert(task.name)` at each reset). `forces`:
    optional, ``forces() -> (2, 3)`` contact force on each tool's jaws (N; `TrainerRuntime.tool_forces`)
    for `excess_force`'s "in contact". The randomness of an episode comes from (the subject's level
    and seed, `episode_seed`), one independent stream per factor: the same seeds give the same
    actions on the same states, and changing one factor does not change another's noise."""

    def __init__(self, subject: SyntheticSubject, expert=None, forces: Callable[[], np.ndarray] | None = None):
        self.subject, self.factors = subject, subject.factors
        self._fixed_expert = expert
        self.expert = expert
        self.forces = forces
        self._ready = False

    def reset(self, view, task, episode_seed: int | None = 0) -> None:
        from roboscope_gym.tasks import make_expert

        self.expert = self._fixed_expert if self._fixed_expert is not None else make_expert(task.name)
        self.expert.reset(view, task)
        f, dt = self.factors, float(view.dt)
        self.dt = dt
        seq = np.random.SeedSequence((_ENTROPY, _level_index(self.subject.level), self.subject.seed,
                                      int(episode_seed or 0)))
        r = [np.random.default_rng(s) for s in seq.spawn(6)]
        self._rng_pause, self._rng_detour, self._rng_grasp, self._rng_drop = r[0], r[1], r[3], r[4]
        self._tremor = _Bandpass(f.tremor_hz, 1.0 / dt, TREMOR_Q, (2, 3), r[2]) if f.tremor > 0 else None
        self._overshoot = _SecondOrder(f.overshoot, dt, (2, 3)) if f.overshoot > 0 else None
        self._detour_ou = r[1].standard_normal((2, 3))  # started in the steady state
        self._detour = self._detour_ou / math.sqrt(2.0)
        self._pause_left = 0
        self._push = np.zeros(2)
        self._grasp_prev = np.zeros(2)  # the expert's last grasp command
        self._grasp_out = np.zeros(2)  # what was sent
        self._late = [0, 0]  # steps the close is still held back
        self._slip = [None, None]  # (steps until the slip, steps it lasts)
        self._drop = [None, None]  # tip travel (m) with the jaws closed before they open, or None
        self._drop_open = [0, 0]
        self._tips = [np.asarray(view.tool_tip(t), dtype=float) for t in (0, 1)]
        self.events: list[tuple[int, str, int]] = []  # (step, what, arm): what the trainee did
        self._step = 0
        self._ready = True

    def _steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    def __call__(self, view, task, obs=None) -> np.ndarray:
        if not self._ready:
            raise RuntimeError("call SyntheticTrainee.reset(view, task, episode_seed) before the episode")
        f, dt = self.factors, self.dt
        self._step += 1
        # 1. hesitation: a pause starts (Poisson), or goes on; the expert waits
        if self._pause_left <= 0 and f.hesitation > 0 and self._rng_pause.random() < 1 - math.exp(-f.hesitation * dt):
            self._pause_left = self._steps(self._rng_pause.uniform(*f.hesitation_s))
            self.events.append((self._step, "pause", -1))
        if self._pause_left > 0:
            self._pause_left -= 1
            a = np.zeros(ACTION_DIM)
            a[GRASP::TOOL_DOF] = self._grasp_prev  # the jaws as the expert last had them
            paused = True
        else:
            a = np.asarray(self.expert(view, task, obs), dtype=float).reshape(ACTION_DIM).copy()
            paused = False
        m = a.reshape(2, TOOL_DOF)[:, MOTION].copy()  # (tool, in/right/up)
        raw_in = m[:, 0].copy()
        # 2. path inefficiency: turn the direction by the slowly varying detour, keep the norm
        if f.path_inefficiency > 0:
            # Ornstein-Uhlenbeck noise through a first-order low pass of the same time constant:
            # smooth (its derivative is finite), unit variance once scaled by sqrt(2)
            k = dt / DETOUR_TAU_S
            self._detour_ou += -k * self._detour_ou + math.sqrt(2 * k) * self._rng_detour.standard_normal((2, 3))
            self._detour += k * (self._detour_ou - self._detour)
            for t in range(2):
                n = float(np.linalg.norm(m[t]))
                if n > 1e-9:
                    u = m[t] / n
                    d = math.sqrt(2.0) * (self._detour[t] - (self._detour[t] @ u) * u)
                    w = u + f.path_inefficiency * d
                    m[t] = n * w / max(float(np.linalg.norm(w)), 1e-9)
        # 3. speed (and the roll rate with it)
        m *= f.speed
        roll = a[ROLL::TOOL_DOF] * f.speed
        # 4. overshoot: the command's second-order response
        if self._overshoot is not None:
            m = self._overshoot(m)
        # 5. excess force: push in while going in or touching
        if f.excess_force > 0:
            touching = np.zeros(2, bool)
            if self.forces is not None:
                touching = np.linalg.norm(np.asarray(self.forces(), dtype=float).reshape(2, -1), axis=1) > CONTACT_N
            trigger = ((raw_in > 0.02) & (not paused)) | touching
            self._push = np.maximum(trigger.astype(float), self._push * math.exp(-dt / PUSH_FADE_S))
            m[:, 0] += f.excess_force * self._push
        # 6. tremor
        if self._tremor is not None:
            m += f.tremor * self._tremor.next()
        # 7. the jaws: grasp failures and drops
        g = a[GRASP::TOOL_DOF].copy()
        out = g.copy()
        tips = [np.asarray(view.tool_tip(t), dtype=float) for t in (0, 1)] if f.drop > 0 else self._tips
        for t in range(2):
            onset = g[t] > 0 and self._grasp_prev[t] <= 0 and not paused
            if g[t] <= 0:  # the expert opens: whatever was planned for this grasp is off
                self._late[t], self._slip[t], self._drop[t], self._drop_open[t] = 0, None, None, 0
            if onset:
                if f.grasp_failure > 0 and self._rng_grasp.random() < f.grasp_failure:
                    if self._rng_grasp.random() < 0.5:
                        self._late[t] = self._steps(self._rng_grasp.uniform(0.2, 0.6))
                        self.events.append((self._step, "late_close", t))
                    else:
                        self._slip[t] = (self._steps(self._rng_grasp.uniform(0.2, 0.8)),
                                         self._steps(self._rng_grasp.uniform(0.1, 0.3)))
                        self.events.append((self._step, "slip", t))
                if f.drop > 0 and self._rng_drop.random() < f.drop:
                    self._drop[t] = self._rng_drop.uniform(*DROP_AFTER_M)
            if self._late[t] > 0:
                self._late[t] -= 1
                out[t] = min(self._grasp_out[t], 0.0)  # the command before the close, held on
            elif self._slip[t] is not None:
                wait, last = self._slip[t]
                if wait > 0:
                    self._slip[t] = (wait - 1, last)
                elif last > 0:
                    out[t] = -1.0
                    self._slip[t] = (0, last - 1)
                else:
                    self._slip[t] = None
            if self._drop_open[t] > 0:
                self._drop_open[t] -= 1
                out[t] = -1.0
            elif self._drop[t] is not None and g[t] > 0:
                self._drop[t] -= float(np.linalg.norm(tips[t] - self._tips[t]))  # carrying: closed and moving
                if self._drop[t] <= 0:
                    self._drop[t] = None
                    self._drop_open[t] = self._steps(0.5)
                    out[t] = -1.0
                    self.events.append((self._step, "drop", t))
        self._tips = tips
        if not paused:
            self._grasp_prev = g
        self._grasp_out = out
        res = np.zeros(ACTION_DIM)
        r2 = res.reshape(2, TOOL_DOF)
        r2[:, MOTION] = m
        r2[:, ROLL] = roll
        r2[:, GRASP] = out
        return np.clip(res, -1.0, 1.0)


def synthetic_device(env, subject: SyntheticSubject, episode_seed_fn: Callable[[], int] | None = None):
    """`subject` as an input device for `env` (unwrapped, a `RoboScopeEnv`), as `expert_device`
    makes the expert one: a `PolicyDevice` named "synthetic". At each reset the episode's seed is
    `episode_seed_fn()` (default: the seed the env was just reset with)."""
    from roboscope_gym.teleop.devices.policy import PolicyDevice

    trainee = SyntheticTrainee(subject, forces=env.runtime.tool_forces)
    view, task = env.view, env.task
    seed_fn = episode_seed_fn or (lambda: env.np_random_seed)

    def on_reset():
        trainee.reset(view, task, int(seed_fn()))

    dev = PolicyDevice(lambda obs: trainee(view, task, obs), name="synthetic", on_reset=on_reset)
    dev.trainee = trainee
    return dev


# --- a labelled dataset of synthetic subjects ---------------------------------------------------------


def make_subjects(subjects_per_level: int, seed: int = 0, levels: tuple[str, ...] = SKILL_LEVELS) -> list[SyntheticSubject]:
    """`subjects_per_level` subjects of each level, seeds seed, seed + 1, ..."""
    if subjects_per_level < 1:
        raise ValueError(f"subjects_per_level must be >= 1, got {subjects_per_level}")
    return [sample_subject(level, seed + i) for level in levels for i in range(subjects_per_level)]


def band_rms(tips: np.ndarray, dt: float, band: tuple[float, float] = TREMOR_BAND_HZ) -> float:
    """RMS (mm/s) of the tool tips' velocity within `band` (Hz), the larger of the two tools:
    tremor in the tip motion (tips: frames x 2 tools x 3, m)."""
    v = np.diff(np.asarray(tips, dtype=float), axis=0) / dt
    v = v - v.mean(axis=0)
    f = np.fft.rfftfreq(len(v), dt)
    spec = np.fft.rfft(v, axis=0)
    spec[(f < band[0]) | (f > band[1])] = 0
    vb = np.fft.irfft(spec, n=len(v), axis=0)
    return float(1e3 * np.sqrt((vb**2).sum(axis=2).mean(axis=0)).max())

