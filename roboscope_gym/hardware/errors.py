"""What goes wrong with real hardware, as one exception type the env, the recorder and the CLI catch."""

from __future__ import annotations


class HardwareError(RuntimeError):
    """A hardware fault or a refused connection. `reason` is short and machine-readable
    ("protective_stop", "emergency_stop", "connection_lost", "stale_state", "divergence",
    "connect", "jaw_no_answer", ...), `arm` the arm ("left" / "right") or None; the message says
    what happened and what to do."""

    def __init__(self, message: str, reason: str = "hardware", arm: str | None = None):
        super().__init__(message)
        self.reason = reason
        self.arm = arm

    def to_dict(self) -> dict:
        return {"reason": self.reason, "arm": self.arm, "message": str(self)}
