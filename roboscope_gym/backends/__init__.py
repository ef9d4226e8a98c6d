"""Backends: where joint commands go. `sim` is the MuJoCo twin; the UR3 backend (ur_rtde) follows."""

from roboscope_gym.backends.base import Backend, BackendState
from roboscope_gym.backends.sim import SimBackend

__all__ = ["Backend", "BackendState", "SimBackend"]
