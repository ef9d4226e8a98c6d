"""The `sim` backend: the MuJoCo twin is the trainer (`model.twin.Twin`).

Each control period the command path's joint commands go to the twin's servos for the period's
physics; MuJoCo's divergence flags are read (cheap, every period), then the measured state (the
actual joints and the contact forces on each tool) is judged by the measured rules.
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from roboscope_gym.backends.base import TickOutcome, judge
from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.model.twin import Twin, contact_forces, geom_owners

#: MuJoCo's warnings of a simulation that diverged (it resets the state and counts them)
_BAD_WARNINGS = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                 int(mujoco.mjtWarning.mjWARN_BADQPOS))


class SimBackend:
    """The twin alone: see the module docstring and `backends.base.Backend`."""

    name: ClassVar[str] = "sim"
    rule_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, twin: Twin, cfg: RoboScopeConfig, rig=None, objects_xml: str = ""):
        self.twin = twin
        self._jaw_owner: np.ndarray | None = None  # per geom: the tool whose jaw it is, or -1

    @classmethod
    def configure(cls, cfg: RoboScopeConfig, rig, control_rate_hz: float | None):
        if rig is not None:
            raise ValueError("rig= is for backend='ur' (the real arms); the sim backend builds the twin from cfg")
        return cfg, None

    def start(self, system, q0: np.ndarray) -> np.ndarray:
        return q0

    def placed(self) -> None:
        pass

    def tick(self, system, action: np.ndarray, speed=None, stop: bool = False) -> TickOutcome:
        if stop:
            system.stop()
        res = system.tick(action, speed)
        out = TickOutcome(res.events)
        self.twin.send(res.q, res.qd, res.jaw)
        out.unstable = self._diverged()
        if not out.unstable:
            state = self.twin.read()
            # the period's force on each tool from its port and from everything else (`assessment`),
            # squared: the runtime keeps the step's peaks and takes the root once per step
            rest = state.force - state.force_port
            out.port_sq = np.einsum("ij,ij->i", state.force_port, state.force_port)
            out.other_sq = np.einsum("ij,ij->i", rest, rest)
            judge(system, state, out)
        return out

    def _diverged(self) -> str:
        counts = self.twin.data.warning.number  # a view of MjData's counters (every tick: kept cheap)
        for w in _BAD_WARNINGS:
            if counts[w] > 0:
                return f"MuJoCo reported {mujoco.mjtWarning(w).name} (the simulation diverged)"
        return ""

    def tool_forces(self) -> np.ndarray:
        """(2, 3) contact force (N, world frame) that everything else exerts on each tool's jaws:
        what a Touch device renders as force feedback."""
        if self._jaw_owner is None:
            self._jaw_owner = geom_owners(self.twin.model, ("jaw_a", "jaw_b"))
        return contact_forces(self.twin.model, self.twin.data, self._jaw_owner)

    def twin_unstable(self, system, reason: str) -> None:
        return None  # the twin is all there is: the episode ends, nothing else to stop

    def restart_periods(self) -> None:
        pass  # the simulation keeps no schedule of its own

    def recover(self, guide=None) -> None:
        raise RuntimeError("recover() is for the ur backend: the simulation has no hardware to recover")

    def close(self) -> None:
        pass


BACKEND = SimBackend
