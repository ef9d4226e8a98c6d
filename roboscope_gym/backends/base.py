"""The backend protocol: what the controller loop needs of a robot, simulated or real.

Joint arrays are (2, 6) in the order of `config.ARM_NAMES` (left, right), rad and rad/s; jaw
targets are (2,) rad per jaw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class BackendState:
    q: np.ndarray  # (2, 6) measured joint positions (rad)
    qd: np.ndarray  # (2, 6) measured joint velocities (rad/s)
    jaw: np.ndarray  # (2,) measured jaw angle (rad per jaw)
    time: float  # s since reset


class Backend(Protocol):
    control_dt: float

    def reset(self, q: np.ndarray) -> BackendState: ...

    def read(self) -> BackendState: ...

    def send(self, q: np.ndarray, qd: np.ndarray, jaw: np.ndarray) -> None:
        """Stream one period's joint targets (and their velocity) and jaw targets."""

    def stop(self) -> None:
        """Hold still where the arms are now."""
