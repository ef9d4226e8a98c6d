"""Kinematic skill metrics of one tool's tip path (the first part of the assessment library).

Each function takes plain arrays (a tip path sampled at a fixed rate, as the recorder stores the
frames) and returns one number whose unit is in its name or docstring. Sources are in
docs/fls.md ("Kinematic skill metrics"): the metric list of the laparoscopic skill literature,
SPARC and LDLJ with the parameters of their authors' reference implementation.

`episode_metrics(episode)` computes every metric of an `assessment.episode.Episode` (from a
recording or live): per tool (``<metric>.left``, ``<metric>.right``) and bimanual, with the
forces, RCM errors, grasps, safety events, and the counts of the task's own events (each task's
spec names them: `tasks.spec.TaskSpec.events`). `METRICS` describes the generic ones, `describe`
any: unit, what it measures, whether lower is better, and its source.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from roboscope_gym.tasks import REGISTRY

if TYPE_CHECKING:  # pragma: no cover
    from roboscope_gym.assessment.episode import Episode

#: SPARC's published defaults (Balasubramanian et al. 2015, the reference implementation's `sparc()`)
SPARC_FC_HZ = 10.0
SPARC_AMP_TH = 0.05
SPARC_PADLEVEL = 4
#: a tool counts as idle below this tip speed (m/s): our choice, under the 3 mm/s of a full key
#: press at the slowest speed setting (30 mm/s x 0.1)
IDLE_SPEED = 0.002


def _path(p) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise ValueError(f"a tip path is an (n, 3) array of positions (m) with n >= 2; got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("the tip path has non-finite positions (NaN or inf)")
    return p


def _rate(dt: float) -> float:
    if not (isinstance(dt, int | float | np.floating) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"the sample period dt must be a positive number of seconds; got {dt!r}")
    return float(dt)


def path_length_m(p) -> float:
    """Distance travelled by the tip (m): the sum of the steps between samples."""
    p = _path(p)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def economy_of_motion(p) -> float:
    """The straight-line distance from the first to the last position over the path length
    (dimensionless, in (0, 1]; 1 is a straight path). 1.0 for a path that does not move."""
    length = path_length_m(p)
    p = np.asarray(p, dtype=float)
    return 1.0 if length == 0.0 else float(np.linalg.norm(p[-1] - p[0]) / length)


def depth_path_m(p, port) -> float:
    """Motion along the shaft (m): the summed change of the tip's distance from its port, in
    and out (the literature's "depth perception")."""
    p = _path(p)
    d = np.linalg.norm(p - np.asarray(port, dtype=float), axis=1)
    return float(np.abs(np.diff(d)).sum())


def tip_speed(p, dt: float) -> np.ndarray:
    """Tip speed (m/s) at every sample (central differences)."""
    p, dt = _path(p), _rate(dt)
    return np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)


def idle_time_s(speed, dt: float, threshold: float = IDLE_SPEED) -> float:
    """Time (s) the tip moves slower than `threshold` (m/s)."""
    v = np.asarray(speed, dtype=float)
    return float(np.count_nonzero(v < threshold) * _rate(dt))


def submovements(speed, dt: float, min_peak: float = IDLE_SPEED, min_gap_s: float = 0.1) -> int:
    """Number of sub-movements: speed peaks at least `min_peak` (m/s) high that rise at least
    `min_peak` above the valleys beside them, `min_gap_s` apart at the least."""
    # to a micrometre per second: a constant speed is one flat peak, not rounding noise's many
    v = np.round(np.asarray(speed, dtype=float), 6)
    # deferred: scipy.signal (~2 s) is needed at an episode's end only; the session imports this module before
    # the trainee's window shows the scene
    from scipy.signal import find_peaks

    distance = max(1, round(min_gap_s / _rate(dt)))
    peaks, _ = find_peaks(np.r_[0.0, v, 0.0], height=min_peak, prominence=min_peak, distance=distance)
    return len(peaks)


def ldlj(speed, dt: float) -> float:
    """Log dimensionless jerk of a speed profile (dimensionless; closer to 0 is smoother):
    -ln|DLJ|, DLJ = -(T^3 / v_peak^2) * integral of (d^2 v / dt^2)^2 over the movement's duration T
    (Balasubramanian et al. 2012, as their 2015 reference implementation computes it). A minimum-jerk
    reach gives -ln(204.8) = -5.32."""
    v, dt = np.asarray(speed, dtype=float), _rate(dt)
    if len(v) < 3 or not np.isfinite(v).all() or np.abs(v).max() == 0.0:
        raise ValueError("LDLJ needs a finite speed profile of at least 3 samples that moves")
    duration = len(v) * dt
    jerk = np.diff(v, 2) / dt**2
    dlj = -(duration**3 / np.abs(v).max() ** 2) * float((jerk**2).sum()) * dt
    return float(-np.log(abs(dlj)))


def sparc(speed, dt: float, padlevel: int = SPARC_PADLEVEL, fc: float = SPARC_FC_HZ,
          amp_th: float = SPARC_AMP_TH) -> float:
    """Spectral arc length of a speed profile (dimensionless; closer to 0 is smoother): minus the
    arc length of its normalised magnitude spectrum from 0 Hz to the last frequency under `fc`
    where the spectrum is at least `amp_th` (Balasubramanian et al. 2015, their reference
    implementation's defaults)."""
    v, dt = np.asarray(speed, dtype=float), _rate(dt)
    if len(v) < 2 or not np.isfinite(v).all() or np.abs(v).max() == 0.0:
        raise ValueError("SPARC needs a finite speed profile of at least 2 samples that moves")
    fs = 1.0 / dt
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + padlevel))
    f = np.arange(nfft) * (fs / nfft)
    mag = np.abs(np.fft.fft(v, nfft))
    mag = mag / mag.max()
    keep = f <= fc
    f_sel, m_sel = f[keep], mag[keep]
    above = np.flatnonzero(m_sel >= amp_th)
    f_sel, m_sel = f_sel[above[0] : above[-1] + 1], m_sel[above[0] : above[-1] + 1]
    if len(f_sel) < 2:
        return 0.0
    return float(-np.sqrt((np.diff(f_sel) / (f_sel[-1] - f_sel[0])) ** 2 + np.diff(m_sel) ** 2).sum())


def bimanual_correlation(speed_left, speed_right) -> float:
    """Pearson correlation of the two tools' speed profiles (-1..1): how far the hands move
    together (the literature's bimanual dexterity; docs/fls.md). 0 when either tool never moves."""
    a, b = np.asarray(speed_left, dtype=float), np.asarray(speed_right, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"the two speed profiles must be 1-D and of one length; got {a.shape} and {b.shape}")
    if a.std() == 0.0 or b.std() == 0.0:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def moving_fraction(speed_left, speed_right, threshold: float = IDLE_SPEED) -> float:
    """Of the time at least one tool moves (faster than `threshold`, m/s), the fraction in which
    both do (0..1): the two hands working at once. 0 when neither moves."""
    a = np.asarray(speed_left, dtype=float) >= threshold
    b = np.asarray(speed_right, dtype=float) >= threshold
    either = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / either) if either else 0.0


def movement_economy(p, speed, threshold: float = IDLE_SPEED) -> float:
    """Economy of motion of a whole episode (dimensionless, (0, 1]; 1 = every movement straight):
    the path is cut into movements where the tip is idle (slower than `threshold`, m/s), and the
    movements' straight start-to-end distances are summed over their path lengths. (A whole
    episode's start-to-end distance, `economy_of_motion`, says nothing of a task that returns to
    where it began.) NaN when the tip never moves."""
    p = _path(p)
    moving = np.asarray(speed, dtype=float) >= threshold
    chord = length = 0.0
    edges = np.flatnonzero(np.diff(np.r_[0, moving.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        seg = p[max(a - 1, 0) : b + 1]  # from the last idle sample to the first idle one
        if len(seg) >= 2:
            chord += float(np.linalg.norm(seg[-1] - seg[0]))
            length += path_length_m(seg)
    return chord / length if length > 0 else float("nan")


def depth_along_axis_m(p, axis) -> float:
    """Motion along the shaft (m): the summed magnitude of each step's displacement projected on
    the shaft's direction (`axis`, (n, 3) unit vectors). Through a fixed pivot this is the change
    of insertion depth, the literature's "depth perception", without needing the pivot."""
    p = _path(p)
    a = np.asarray(axis, dtype=float)
    if a.shape != p.shape:
        raise ValueError(f"axis must match the path's shape {p.shape}; got {a.shape}")
    mid = a[1:] + a[:-1]
    mid /= np.maximum(np.linalg.norm(mid, axis=1, keepdims=True), 1e-12)
    return float(np.abs(np.einsum("ij,ij->i", np.diff(p, axis=0), mid)).sum())


def rms(x) -> float:
    """Root mean square of `x` (its unit); NaN samples are left out, NaN if none is finite."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def peak(x) -> float:
    """Largest finite value of `x` (its unit), NaN if none is finite."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.max()) if len(x) else float("nan")


def time_over_s(x, dt: float, threshold: float) -> float:
    """Time (s) the sampled signal `x` is above `threshold` (NaN samples do not count)."""
    x = np.asarray(x, dtype=float)
    return float(np.count_nonzero(np.nan_to_num(x, nan=-np.inf) > threshold) * _rate(dt))


def onsets(active) -> int:
    """Number of runs of True in a boolean sequence: separate events, not samples."""
    a = np.asarray(active, dtype=bool).astype(np.int8)
    return int(np.count_nonzero(np.diff(np.r_[0, a]) == 1))


def warning_events(ep: Episode, rules) -> int:
    """Separate warning events (runs of ticks at warn or worse, per tool) of `rules` together."""
    levels = [ep.safety[r] for r in rules if r in ep.safety]
    if not levels:
        return 0
    active = np.any([lv >= 1 for lv in levels], axis=0)
    return sum(onsets(active[:, k]) for k in range(active.shape[1]))


@dataclass(frozen=True)
class Metric:
    """What a metric of `episode_metrics` is: its unit, its meaning, which way is better, where it
    comes from (docs/assessment.md)."""

    unit: str
    what: str
    lower_is_better: bool = True
    source: str = "ours"


TOOLS = ("left", "right")
#: a tool whose tip travelled less than this (m) was not used in the episode: its shape metrics
#: (economy, smoothness) are NaN, not the shape of noise (ours)
USED_PATH = 0.005
#: the force above which time is counted ("time over threshold", N): the measured guard's
#: `tool_force` warning (`SafetyConfig.force_warn`, docs/safety.md), for the port and for tissue
FORCE_THRESHOLD_N = 5.0

#: every metric's description, by name (per-tool ones without the ``.left``/``.right`` suffix)
METRICS: dict[str, Metric] = {
    "completion_time_s": Metric("s", "time from the start to the end of the episode", source="FLS-guide"),
    "success": Metric("-", "1 if the task's success test passed", lower_is_better=False),
    "path_length_m": Metric("m", "distance travelled by the tool tip", source="literature (docs/fls.md)"),
    "economy_of_motion": Metric("-", "each movement's straight start-to-end distance over its path length, summed "
                                "(1 = every movement straight)", lower_is_better=False,
                                source="literature (docs/fls.md); per movement: ours"),
    "depth_m": Metric("m", "motion along the shaft, in and out", source="literature (docs/fls.md)"),
    "mean_speed_m_s": Metric("m/s", "path length over the time the tool moved", lower_is_better=False),
    "idle_time_s": Metric("s", "time with the tip slower than 2 mm/s", source="literature; threshold ours"),
    "submovements": Metric("-", "number of speed peaks (sub-movements)", source="literature (docs/fls.md)"),
    "ldlj": Metric("-", "log dimensionless jerk of the whole episode's tip speed (closer to 0 is smoother)",
                   lower_is_better=False, source="LDLJ 2012"),
    "sparc": Metric("-", "spectral arc length of the tip speed (closer to 0 is smoother)", lower_is_better=False,
                    source="SPARC 2015"),
    "bimanual_correlation": Metric("-", "correlation of the two tools' speed profiles", lower_is_better=False,
                                   source="literature; our reading"),
    "bimanual_moving_fraction": Metric("-", "of the time a tool moves, the fraction both move",
                                       lower_is_better=False, source="ours"),
    "rcm_error_max_m": Metric("m", "largest distance of the shaft from its port's pivot", source="the paper (RCM)"),
    "rcm_error_rms_m": Metric("m", "RMS distance of the shaft from its port's pivot", source="the paper (RCM)"),
    "force_port_peak_N": Metric("N", "peak force from the port on the tool (the abdominal wall's share)"),
    "force_port_over_s": Metric("s", "time the port force exceeds 5 N"),
    "force_tissue_peak_N": Metric("N", "peak force on the tool from tissue, objects and the floor",
                                  source="Horeman 2010 (docs/safety.md)"),
    "force_tissue_over_s": Metric("s", "time the tissue force exceeds 5 N", source="threshold: docs/safety.md"),
    "grasp_attempts": Metric("-", "jaw closures (grasps and failed grasps: the task events grasp and grasp_fail)"),
    "failed_grasps": Metric("-", "jaw closures that caught nothing"),
    "safety_warnings": Metric("-", "safety-guard warnings (separate events, every rule)"),
    "safety_clips": Metric("-", "commands the guard limited (separate events)"),
    "safety_stops": Metric("-", "safety stops: the measured state broke a limit and the tools were halted "
                           "(separate events per tool)"),
    "commands_refused": Metric("-", "commands the guard refused before they were sent (a stop-level event of a "
                               "command-side rule: collision, tilt, reach...; separate events per tool)"),
}
PER_TOOL = ("path_length_m", "economy_of_motion", "depth_m", "mean_speed_m_s", "idle_time_s", "submovements",
            "ldlj", "sparc", "rcm_error_max_m", "rcm_error_rms_m", "force_port_peak_N", "force_port_over_s",
            "force_tissue_peak_N", "force_tissue_over_s", "grasp_attempts", "failed_grasps")
#: the rules that judge the measured state (`safety.measured`): their stop halts the tools; a
#: stop of any other rule refuses one command before it is sent
MEASURED_RULES = ("rcm_measured", "following", "joint_limit_measured", "tool_force")


def task_metrics(task: str) -> dict[str, Metric]:
    """The metrics `task` adds by its spec (`TaskSpec.events`: the count of each of its task
    events), as `Metric`s; none for a task this package does not know (a dataset of another one)."""
    spec = REGISTRY.get(task)
    if spec is None:
        return {}
    return {m.name: Metric(m.unit, m.what, m.lower_is_better, m.source) for m in spec.events.values()}


def describe(name: str, task: str | None = None) -> Metric:
    """The `Metric` of a metric name (with or without its ``.left``/``.right`` suffix): a generic
    one (`METRICS`), or one a task's spec adds (`task`'s, or any registered task's)."""
    base = name.rsplit(".", 1)[0] if name.endswith((".left", ".right")) else name
    if base in METRICS:
        return METRICS[base]
    for t in (task,) if task is not None else tuple(REGISTRY):
        found = task_metrics(t).get(base)
        if found is not None:
            return found
    raise KeyError(f"no metric {name!r} (generic, or of {'task ' + repr(task) if task else 'any task'})")


def _smoothness(fn, speed, dt: float) -> float:
    try:
        return fn(speed, dt)
    except ValueError:  # a tool that never moved has no smoothness
        return float("nan")


def episode_metrics(ep: Episode) -> dict[str, float]:
    """Every metric of one episode, by name: per tool ``<metric>.left`` / ``<metric>.right`` (see
    `PER_TOOL`) and for both tools (the others in `METRICS`); counts as floats. A tool that was
    not used (its tip travelled under `USED_PATH`) has NaN economy and smoothness. An episode of
    fewer than 2 frames is a ValueError."""
    if ep.frames < 2:
        raise ValueError(f"episode {ep.key} has {ep.frames} frame(s); the metrics need at least 2")
    dt = ep.dt
    out: dict[str, float] = {"completion_time_s": ep.duration_s, "success": float(ep.success)}
    speeds = []
    for k, tool in enumerate(TOOLS):
        p = ep.tip[:, k]
        v = tip_speed(p, dt)
        speeds.append(v)
        moving = np.count_nonzero(v >= IDLE_SPEED) * dt
        length = path_length_m(p)
        used = length >= USED_PATH
        out[f"path_length_m.{tool}"] = length
        out[f"economy_of_motion.{tool}"] = movement_economy(p, v) if used else float("nan")
        out[f"depth_m.{tool}"] = depth_along_axis_m(p, ep.axis[:, k])
        out[f"mean_speed_m_s.{tool}"] = length / moving if moving else 0.0
        out[f"idle_time_s.{tool}"] = idle_time_s(v, dt)
        out[f"submovements.{tool}"] = float(submovements(v, dt))
        out[f"ldlj.{tool}"] = _smoothness(ldlj, v, dt) if used else float("nan")
        out[f"sparc.{tool}"] = _smoothness(sparc, v, dt) if used else float("nan")
        out[f"rcm_error_max_m.{tool}"] = peak(ep.rcm_error[:, k])
        out[f"rcm_error_rms_m.{tool}"] = rms(ep.rcm_error[:, k])
        out[f"force_port_peak_N.{tool}"] = peak(ep.force_port[:, k])
        out[f"force_port_over_s.{tool}"] = time_over_s(ep.force_port[:, k], dt, FORCE_THRESHOLD_N)
        out[f"force_tissue_peak_N.{tool}"] = peak(ep.force_tissue[:, k])
        out[f"force_tissue_over_s.{tool}"] = time_over_s(ep.force_tissue[:, k], dt, FORCE_THRESHOLD_N)
        grasp = ep.task_events.get("grasp")
        fail = ep.task_events.get("grasp_fail")
        if grasp is not None and fail is not None:
            out[f"grasp_attempts.{tool}"] = float(grasp[:, k].sum() + fail[:, k].sum())
            out[f"failed_grasps.{tool}"] = float(fail[:, k].sum())
    left, right = speeds
    out["bimanual_correlation"] = bimanual_correlation(left, right)
    out["bimanual_moving_fraction"] = moving_fraction(left, right)
    spec = REGISTRY.get(ep.task)
    counted = {kind: m.name for kind, m in spec.events.items()} if spec is not None else {}
    for kind, counts in ep.task_events.items():
        if kind in counted:
            out[counted[kind]] = float(counts.sum())
    for tool in TOOLS:
        if f"grasp_attempts.{tool}" in out:
            out["grasp_attempts"] = out.get("grasp_attempts", 0.0) + out[f"grasp_attempts.{tool}"]
            out["failed_grasps"] = out.get("failed_grasps", 0.0) + out[f"failed_grasps.{tool}"]
    warn = clip = stop = refused = 0
    for rule, levels in ep.safety.items():
        for k in range(2):
            col = levels[:, k]
            warn += onsets(col == 1)
            clip += onsets(col == 2)
            if rule in MEASURED_RULES:
                stop += onsets(col == 3)
            else:
                refused += onsets(col == 3)
    out["safety_warnings"], out["safety_clips"] = float(warn), float(clip)
    out["safety_stops"], out["commands_refused"] = float(stop), float(refused)
    return out
