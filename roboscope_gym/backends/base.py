"""The backend protocol: where one control period's joint commands go, simulated or real.

A backend is one class in one module of this package (`roboscope_gym.backends.<name>`, which names
it in its module-level ``BACKEND``). The trainer runtime (`roboscope_gym.runtime`) owns one and
calls it once per control period with the RCM system (`rcm.system.RCMSystem`: the command path,
controller and guard, which never know the backend) and the period's action; the backend runs the
command path, sends what it allows, judges what it measured (the measured rules,
`RCMSystem.observe`) and returns everything that happened as a `TickOutcome`: nothing calls back
into the runtime or the environment.

Every backend works on the MuJoCo twin (`model.twin.Twin`, ``backend.twin``): the sim backend is
the twin alone; the ur backend mirrors the real arms into it and checks each command on it.
Joint arrays are (2, 6) in the order of `config.ARM_NAMES` (left, right), rad and rad/s; forces
are (2, 3) N in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.model.twin import MeasuredState, Twin
from roboscope_gym.safety import SafetyEvent

if TYPE_CHECKING:  # pragma: no cover (types only: the command path sits above this protocol's data)
    from roboscope_gym.rcm.system import RCMSystem

__all__ = ["Backend", "MeasuredState", "TickOutcome", "judge"]


@dataclass
class TickOutcome:
    """What one control period did, as the backend reports it to the runtime."""

    #: the period's safety events in order: the command path's (guard, targets), the measured
    #: rules', the backend's own (a twin check, a hardware stop)
    events: list[SafetyEvent] = field(default_factory=list)
    #: the period's measured stop (the first stop-level event of the measured rules), if any
    stop: SafetyEvent | None = None
    #: a hardware fault that stopped both tools in this period (kept by the backend until `recover`)
    fault: HardwareError | None = None
    #: why the twin became unstable in this period ("" when all is well): the step ends there
    unstable: str = ""
    #: (2,) the squared force (N^2) on each tool from its port, and (2,) from everything else, as
    #: measured in this period (NaN where the backend cannot tell); None when nothing was measured
    port_sq: np.ndarray | None = None
    other_sq: np.ndarray | None = None
    #: (2,) the shaft's largest distance from its port in this period (m), as the measured rules
    #: judged it (every physics step where the backend saw them); None when nothing was judged
    rcm_peak: np.ndarray | None = None


class Backend(Protocol):
    """See the module docstring. Made as ``cls(twin, cfg, rig, objects_xml)`` after
    ``cls.configure``."""

    #: the backend's name: the ``backend=`` an environment is made with
    name: ClassVar[str]
    #: the rule names of the backend's own events (beyond the command path's and measured rules')
    rule_names: ClassVar[tuple[str, ...]]
    #: the MuJoCo twin: the simulation itself, or the model the real arms are mirrored into
    twin: Twin

    def __init__(self, twin: Twin, cfg: RoboScopeConfig, rig, objects_xml: str) -> None: ...

    @classmethod
    def configure(cls, cfg: RoboScopeConfig, rig, control_rate_hz: float | None) -> tuple[RoboScopeConfig, object]:
        """(cfg, rig) this backend runs: `rig` (a path or a `roboscope_gym.rig.Rig`) checked and loaded,
        and the configuration it implies (the ur backend's rig sets the servo rate and where things
        are); a `ValueError` that says what to give where the backend needs a rig or takes none."""

    def start(self, system: RCMSystem, q0: np.ndarray) -> np.ndarray:
        """Bring both tools to the episode's start `q0` (2 x 6 rad) and return the joints control
        starts from (`system` is reset to them by the runtime)."""

    def placed(self) -> None:
        """The task has placed its objects in the twin (after `start`): a backend with a world of
        its own sets it up the same way."""

    def tick(self, system: RCMSystem, action: np.ndarray, speed=None, stop: bool = False) -> TickOutcome:
        """One control period: the command path for `action` (at `speed`, see `RCMSystem.tick`;
        `stop` first halts both tools), the command sent, the measured state judged."""

    def tool_forces(self) -> np.ndarray:
        """(2, 3) the force (N, world) on each tool that a haptic device renders as feedback."""

    def twin_unstable(self, system: RCMSystem, reason: str) -> TickOutcome | None:
        """The twin became unstable (`reason`): what that means for the arms (a fault that stopped
        them, with its event), or None where the twin is all there is."""

    def restart_periods(self) -> None:
        """The next period starts the periods' schedule afresh (a backend that paces itself)."""

    def recover(self, guide) -> None:
        """The guided recovery after a hardware fault; then the next episode may start."""

    def close(self) -> None: ...


def judge(system: RCMSystem, state: MeasuredState, out: TickOutcome) -> None:
    """The measured rules on the measured state (`RCMSystem.observe`): their events join the
    period's in `out`, with its stop, if any."""
    seen = system.observe(state.q, state.force, state.rcm_peak, state.force_peak, state.q_extreme)
    if system.measured is not None:
        out.rcm_peak = system.measured.metrics[:, kernels.M_RCM].copy()  # the period's worst
    if seen is not None and seen.events:
        out.events.extend(seen.events)
        if seen.stopped.any():
            out.stop = next(e for e in seen.events if e.level == "stop")

