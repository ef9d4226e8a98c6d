"""Port geometry: RCM error, tool roll, and the paper's spherical coordinates (world frame, m, rad).

The tool frame is the flange frame: z along the shaft (toward the tip), the tip at ``L`` along z.
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym import kernels

rcm_error_vector = kernels.rcm_error_vector  # (R, p_flange, port) -> port offset in tool x, y (m)
rcm_error = kernels.rcm_error  # (R, p_flange, port) -> distance of the port from the shaft axis (m)
roll_angle = kernels.roll_angle  # R -> tool roll about the shaft from box x made perpendicular (rad)
wrap = kernels.wrap  # angle -> (-pi, pi]


# --- the paper's spherical coordinates (eqs. 1-3) ---------------------------------------------


def flange_spherical(p_flange: np.ndarray, port: np.ndarray) -> tuple[float, float, float]:
    """(theta latitude, phi longitude, r) of the flange about the port (eq. 2 inverted)."""
    d = p_flange - port
    r = float(np.linalg.norm(d))
    return math.asin(float(d[2]) / r), math.atan2(float(d[1]), float(d[0])), r


def spherical_flange(theta: float, phi: float, r: float, port: np.ndarray) -> np.ndarray:
    """Eq. (2): flange position from the spherical coordinates about the port."""
    ct = math.cos(theta)
    return port + r * np.array([ct * math.cos(phi), ct * math.sin(phi), math.sin(theta)])


def tip_to_spherical(tip: np.ndarray, port: np.ndarray, tip_offset: float) -> tuple[float, float, float]:
    """Spherical coordinates of the flange that puts the tip at `tip` with the shaft through the port."""
    v = tip - port
    depth = float(np.linalg.norm(v))
    return flange_spherical(port - (tip_offset - depth) * v / depth, port)


def rpy_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return (
        math.atan2(R[2, 1], R[2, 2]),
        -math.asin(max(-1.0, min(1.0, R[2, 0]))),
        math.atan2(R[1, 0], R[0, 0]),
    )


def matrix_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# --- the port frame: a tool's pose as insertion depth and two pivot angles --------------------


def port_coords(tip: np.ndarray, port: np.ndarray) -> tuple[float, float, float]:
    """(depth, pivot_x, pivot_y) of a tip about its port: the insertion depth (m, the distance of
    the tip from the pivot) and the shaft's two pivot angles (rad) in the port's frame, whose origin
    is the pivot and whose axes are the box's (x right, y away from the trainee, z up): pivot_x is
    the shaft's tilt from straight down toward +x (atan2(x, down)), pivot_y toward +y. The inverse
    is `port_tip`; the shaft must point down into the box (it always does: the tilt cone)."""
    v = np.asarray(tip, dtype=float) - port
    down = -float(v[2])
    return float(np.linalg.norm(v)), math.atan2(float(v[0]), down), math.atan2(float(v[1]), down)


def port_tip(depth: float, pivot_x: float, pivot_y: float, port: np.ndarray) -> np.ndarray:
    """The tip (world, m) at insertion `depth` (m) and pivot angles `pivot_x`, `pivot_y` (rad, each
    in (-pi/2, pi/2)) about `port`: the inverse of `port_coords`."""
    u = np.array([math.tan(pivot_x), math.tan(pivot_y), -1.0])
    return port + depth * u / np.linalg.norm(u)
