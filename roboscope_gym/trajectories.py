"""Reference tool-tip paths: the paper's truncated cone and truncated pyramid (world frame, m).

Each path goes once round the bottom outline, up one edge (a generatrix of the cone), once round
the top outline and back down the same edge, at constant speed, sampled at the control rate. The
dimensions are realistic for a 30 x 20 x 15 cm training box and documented in `PathSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathSpec:
    """A truncated cone or pyramid, axis vertical (m, m/s)."""

    shape: str = "cone"  # "cone" or "pyramid"
    bottom: float = 0.025  # cone: bottom radius; pyramid: half the bottom square's side
    top: float = 0.0125  # cone: top radius; pyramid: half the top side
    height: float = 0.04  # bottom outline to top outline
    speed: float = 0.01  # along the path

    def __post_init__(self) -> None:
        if self.shape not in ("cone", "pyramid"):
            raise ValueError(f"unknown path shape {self.shape!r}; choose 'cone' or 'pyramid'")
        if not (self.bottom > 0 and self.top > 0 and self.height > 0 and self.speed > 0):
            raise ValueError(f"path dimensions and speed must be positive, got {self}")


def _outline(shape: str, half: float, n: int) -> np.ndarray:
    """Closed outline at z = 0 starting at (+half, 0): n points (the last equals the first)."""
    s = np.linspace(0.0, 1.0, n)
    if shape == "cone":
        a = 2 * math.pi * s
        return np.column_stack([half * np.cos(a), half * np.sin(a), np.zeros(n)])
    # square, counter-clockwise from the middle of the +x side, constant speed along the edges
    corners = np.array([[1, 0], [1, 1], [-1, 1], [-1, -1], [1, -1], [1, 0]], float) * half
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    xy = np.column_stack([np.interp(s, cum, corners[:, 0]), np.interp(s, cum, corners[:, 1])])
    return np.column_stack([xy, np.zeros(n)])


def path_points(spec: PathSpec, center: np.ndarray, resolution: float = 1e-4) -> np.ndarray:
    """Dense polyline of the whole path (m), points `resolution` apart at most."""
    def loop(half: float) -> np.ndarray:
        length = 2 * math.pi * half if spec.shape == "cone" else 8 * half
        return _outline(spec.shape, half, max(8, int(length / resolution)))

    bottom = loop(spec.bottom)
    top = loop(spec.top) + np.array([0.0, 0.0, spec.height])
    edge_n = max(2, int(math.hypot(spec.bottom - spec.top, spec.height) / resolution))
    up = np.linspace(bottom[-1], top[0], edge_n)
    down = up[::-1]
    return np.asarray(center, float) + np.vstack([bottom, up[1:], top[1:], down[1:]])


def resample(points: np.ndarray, speed: float, dt: float) -> np.ndarray:
    """Points along a polyline at constant `speed` (m/s), one per period `dt` (s)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, cum[-1], speed * dt)
    s = np.append(s, cum[-1])
    return np.column_stack([np.interp(s, cum, points[:, k]) for k in range(3)])


def trajectory(spec: PathSpec, center: np.ndarray, dt: float,
               start: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Tip targets, one per control period: an approach from `start` (if given) in a straight line
    at the path speed, then the path. Returns (targets (n, 3), index where the path begins)."""
    path = resample(path_points(spec, center), spec.speed, dt)
    if start is None:
        return path, 0
    approach = resample(np.vstack([start, path[0]]), spec.speed, dt)[:-1]
    return np.vstack([approach, path]), len(approach)
