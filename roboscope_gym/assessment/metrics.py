"""Kinematic skill metrics of one tool's tip path (the first part of the assessment library).

Each function takes plain arrays (a tip path sampled at a fixed rate, as the recorder stores the
frames) and returns one number whose unit is in its name or docstring. Sources are in
docs/fls.md ("Kinematic skill metrics"): the metric list of the laparoscopic skill literature,
SPARC and LDLJ with the parameters of their authors' reference implementation.

Not here yet (issue 11): the force, RCM, drop, grasp and safety-event metrics from a LeRobot
dataset, the bimanual metrics beyond `bimanual_correlation`, and the task scores.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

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
    distance = max(1, int(round(min_gap_s / _rate(dt))))
    peaks, _ = find_peaks(np.r_[0.0, v, 0.0], height=min_peak, prominence=min_peak, distance=distance)
    return int(len(peaks))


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
