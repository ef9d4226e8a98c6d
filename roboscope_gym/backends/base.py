"""The backend protocol: what the controller loop needs of a robot, simulated or real.

Joint arrays are (2, 6) in the order of `config.ARM_NAMES` (left, right), rad and rad/s; jaw
targets are (2,) rad per jaw; forces are (2, 3) N in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class BackendState:
    q: np.ndarray  # (2, 6) measured joint positions (rad)
    qd: np.ndarray  # (2, 6) measured joint velocities (rad/s)
    jaw: np.ndarray  # (2,) measured jaw angle (rad per jaw)
    time: float  # s since reset
    #: (2, 3) external force on each tool (N, world frame): what a wrist force sensor measures of
    #: the forceps (housing, shaft, jaws) less its own weight. The simulation sums MuJoCo's contact
    #: forces on the tool's geoms; a UR3 gives its TCP force estimate, less its value at reset
    force: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    #: (2, 3) the part of `force` that the port rims and the box's top plate exert (N, world): the
    #: force on the trainee's port (the abdominal wall in surgery). The simulation tells it apart
    #: by the geoms touched; a wrist sensor cannot (the `ur` backend gives NaN)
    force_port: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))


class Backend(Protocol):
    control_dt: float

    def reset(self, q: np.ndarray) -> BackendState: ...

    def read(self) -> BackendState:
        """The measured state now: actual joints, jaws and the external force on each tool (the
        safety guard's measured rules judge it every control period)."""

    def send(self, q: np.ndarray, qd: np.ndarray, jaw: np.ndarray) -> None:
        """Stream one period's joint targets (and their velocity) and jaw targets."""

    def stop(self) -> None:
        """Hold still where the arms are now."""
