"""The FLS pattern-cutting analogue, as tracing (nothing is cut): follow a 5 cm circle marked by two
lines 2 mm apart on a gauze pad with the tool tip in light contact.

The gauze is a penalty-contact pad (solref = -500 N/m, -20 N s/m; a named simplification of a
cloth): the tip pressing 0.5 mm into it feels about 0.3 N.

- Reset: gauze pad (10 x 10 cm, 2 mm) on the box floor under the chosen tool, circle centre
  jittered +-5 mm; the circle has radius 25 mm, the band is 24-26 mm.
- Light contact: the jaws' force on the gauze between `FORCE_MIN` (0.05 N) and `FORCE_MAX` (1.5 N).
- environment_state (9): circle centre (3, m), tip (3, m), radial error (m), gauze force (N),
  coverage (0-1).
- Coverage: fraction of 72 five-degree sectors of the circle the tip has passed while in the band
  and in light contact. Scores: coverage, in-band fraction of the contact samples, RMS radial
  deviation. Reward (terms in ``info["reward_terms"]``): ``coverage`` = +1 per newly covered
  sector, ``radial`` = -|radial error| / 5 mm while in light contact, and ``approach`` = -0.1 x the
  tip's distance to the circle on the gauze's surface / 5 cm while not in light contact (so a
  learner away from the gauze is drawn to it).
- Success: coverage >= 95 % with at least 90 % of the contact samples in the band. The episode
  ends at success or at the FLS cut-off (300 s).
- Markers (`visual_markers`, drawn, never touched): the covered sectors as green lines along the
  circle, the next uncovered sector ahead of the tip on a pulsing disc of the tool's colour (left
  blue, right yellow), the tool's tip in that colour, a green disc under the tip while it is in the
  band and in light contact.
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import Task, TaskView, contact_force, jaw_geoms, soft_pad_xml, tool_words, xyz

RADIUS = 0.025
BAND = 0.001  # half-width of the band (lines 2 mm apart)
PAD_HALF = (0.05, 0.05, 0.001)
FORCE_MIN, FORCE_MAX = 0.05, 1.5
SECTORS = 72
#: success's two shares: the circle covered, and the contact samples in the band (`success`; the
#: outcome's words, `assessment.outcome`, and the report's note read the same figures)
COVERAGE_NEEDED, IN_BAND_NEEDED = 0.95, 0.9


def succeeded(coverage: float, in_band_fraction: float) -> bool:
    """The task's success rule on its two shares (`PatternTrace.success`)."""
    return coverage >= COVERAGE_NEEDED and in_band_fraction >= IN_BAND_NEEDED


def _ring(name: str, r: float, n: int = 64, z: float = 0.0021) -> str:
    seg = 2 * math.pi * r / n
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        qw, qz = math.cos(a / 2), math.sin(a / 2)
        out.append(f'<geom name="{name}_{k}" type="box" size="0.00025 {seg / 2 + 0.0001} 0.0001" '
                   f'pos="{r * math.cos(a):.6f} {r * math.sin(a):.6f} {z - PAD_HALF[2]}" quat="{qw:.6f} 0 0 {qz:.6f}" '
                   f'contype="0" conaffinity="0" rgba="0.1 0.1 0.6 1"/>')
    return "".join(out)


class PatternTrace(Task):
    name = "pattern_trace"
    description = "Trace the circle between its two lines with the tool tip, lightly touching the gauze."
    cutoff_time = 300.0
    #: |reward| of a step, 99th percentile over the expert's and a random policy's steps (0.9955, rounded up;
    #: scripts/reward_scales.py): what reward_mode="normalised" divides by
    reward_scale = 1.0
    event_kinds = ("band_exit",)  # per tool (`Task.emit`)

    def __init__(self, arm: int | None = None):
        self.fixed_arm = arm
        self.arm = 0
        self.covered = np.zeros(SECTORS, bool)

    def objects_xml(self) -> str:
        return soft_pad_xml("gauze", PAD_HALF, (-500, -20), "0.95 0.95 0.92 1", friction="0.6 0.005 0.0001",
                            children=_ring("line_in", RADIUS - BAND) + _ring("line_out", RADIUS + BAND))

    def tools(self) -> tuple[int, ...]:
        return (0, 1) if self.fixed_arm is None else (self.fixed_arm,)

    def state_names(self) -> list[str]:
        return xyz("centre") + xyz("tip") + ["radial_error", "gauze_force", "coverage"]

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        self.arm = int(rng.integers(2)) if self.fixed_arm is None else self.fixed_arm
        port = view.port(self.arm)
        inward = -np.sign(port[0])
        cx = port[0] + inward * 0.02 + rng.uniform(-0.005, 0.005)
        cy = port[1] + 0.025 + rng.uniform(-0.005, 0.005)
        view.data.mocap_pos[view.model.body("gauze").mocapid[0]] = [cx, cy, PAD_HALF[2]]
        self.centre = np.array([cx, cy, 2 * PAD_HALF[2]])  # on the gauze's surface
        self.covered = np.zeros(SECTORS, bool)
        self.contact_samples = 0
        self.in_band_samples = 0
        self.sq_dev = 0.0
        self._jaws = jaw_geoms(view.model, ("left", "right")[self.arm])
        self._gauze = {view.model.geom("gauze").id}
        self._force = 0.0
        self._radial = 0.0
        self._in_band = False  # the tip was in the band, in contact, at the last sample

    def observe(self, view: TaskView) -> np.ndarray:
        return np.concatenate([self.centre, view.tool_tip(self.arm), [self._radial, self._force, self.coverage]])

    @property
    def coverage(self) -> float:
        return float(self.covered.mean())

    def update(self, view: TaskView) -> float:
        tip = view.tool_tip(self.arm)
        d = tip[:2] - self.centre[:2]
        self._radial = float(np.hypot(*d)) - RADIUS
        self._force = contact_force(view.model, view.data, self._jaws, self._gauze)
        radial = coverage = approach = 0.0
        if not FORCE_MIN <= self._force <= FORCE_MAX:
            self._in_band = False  # a band exit counts only while the tip stays in contact
            approach = -0.1 * math.hypot(self._radial, float(tip[2] - self.centre[2])) / 0.05
        else:
            self.contact_samples += 1
            self.sq_dev += self._radial**2
            radial = -abs(self._radial) / 0.005
            if abs(self._radial) > BAND and self._in_band:
                self.emit("band_exit", self.arm)
            self._in_band = abs(self._radial) <= BAND
            if self._in_band:
                self.in_band_samples += 1
                sector = int((math.atan2(d[1], d[0]) % (2 * math.pi)) / (2 * math.pi) * SECTORS) % SECTORS
                if not self.covered[sector]:
                    self.covered[sector] = True
                    coverage = 1.0
        return self.reward(radial=radial, coverage=coverage, approach=approach)

    def _sector_point(self, j: int) -> np.ndarray:
        a = 2 * math.pi * (j + 0.5) / SECTORS
        return self.centre + np.array([RADIUS * math.cos(a), RADIUS * math.sin(a), 0.0003])

    def _covered_arcs(self, per: int = 6) -> list[Marker]:
        """The covered sectors as green chords along the circle, one line per run of at most `per`
        covered sectors in a row (few geoms: each costs the renderer as much as a big one)."""
        out: list[Marker] = []
        done = (*markers.DONE_RGB, 1.0)
        j = 0
        while j < SECTORS:
            if not self.covered[j]:
                j += 1
                continue
            k = j
            while k + 1 < SECTORS and self.covered[k + 1] and k + 1 - j < per:
                k += 1
            a0, a1 = 2 * math.pi * j / SECTORS, 2 * math.pi * (k + 1) / SECTORS
            p0 = self.centre + np.array([RADIUS * math.cos(a0), RADIUS * math.sin(a0), 0.0004])
            p1 = self.centre + np.array([RADIUS * math.cos(a1), RADIUS * math.sin(a1), 0.0004])
            out.append(markers.line(p0, p1, done, width=0.0008, emission=1.0))
            j = k + 1
        return out

    def _next_sector(self, view: TaskView) -> int | None:
        """The first uncovered sector from the tip's angle on (counter-clockwise), or None."""
        if self.covered.all():
            return None
        d = view.tool_tip(self.arm)[:2] - self.centre[:2]
        j0 = int((math.atan2(d[1], d[0]) % (2 * math.pi)) / (2 * math.pi) * SECTORS) % SECTORS
        return next((j0 + i) % SECTORS for i in range(SECTORS) if not self.covered[(j0 + i) % SECTORS])

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t, arm = view.time, self.arm
        done = (*markers.DONE_RGB, 1.0)
        out = self._covered_arcs()
        j = self._next_sector(view)
        if j is not None:
            out += markers.outlined_disc(self._sector_point(j), 0.003 + 0.001 * markers.pulse(t),
                                         markers.tool_rgba(arm), edge=0.0008)
        out += markers.tool_tip_ring(arm, True, t)
        if self._in_band and FORCE_MIN <= self._force <= FORCE_MAX:
            tip = view.tool_tip(arm)
            out.append(markers.disc([tip[0], tip[1], self.centre[2] + 0.0004], 0.0025, done, emission=1.0))
        return out

    def guidance(self, view: TaskView) -> str:
        head = f"trace the circle with {tool_words(self.arm)}: covered {100 * self.coverage:.0f} %"
        if self.success(view):
            band = 100 * self.in_band_fraction()
            return f"circle traced! covered {100 * self.coverage:.0f} %, {band:.0f} % in the band"
        if self._force < FORCE_MIN:
            return f"{head}; touch the gauze lightly at the marked spot"
        if self._force > FORCE_MAX:
            return f"{head}; press lighter ({self._force:.1f} N, at most {FORCE_MAX:.1f} N)"
        return f"{head}; " + ("in the band: go on round" if self._in_band else "back between the lines")

    def in_band_fraction(self) -> float:
        return self.in_band_samples / self.contact_samples if self.contact_samples else 0.0

    def success(self, view: TaskView) -> bool:
        return succeeded(self.coverage, self.in_band_fraction())

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {
            "coverage": self.coverage,
            "in_band_fraction": self.in_band_fraction(),
            "rms_deviation_m": math.sqrt(self.sq_dev / self.contact_samples) if self.contact_samples else 0.0,
            "gauze_force_N": self._force,
        }
