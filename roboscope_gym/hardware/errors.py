"""Errors of the real hardware, for every driver (jaw servos, arms).

A `HardwareError` carries a short machine-readable `reason` (``"jaw_no_answer"``,
``"jaw_hardware_error"``, ...), the `arm` it concerns (``"left"``, ``"right"`` or None) and a
message for the operator: what happened and what to check. Each device kind subclasses it
(`roboscope_gym.hardware.jaw.JawError`); code that only needs to stop safely catches
`HardwareError`.
"""

from __future__ import annotations


class HardwareError(RuntimeError):
    """A device failed or cannot be used: `reason` (short, machine-readable), `arm` ("left",
    "right" or None) and `message` (what happened and what to do).

    The arguments are positional and kept in ``args``, so the error pickles (it may cross a process
    boundary) and a subclass with the same signature needs no code of its own."""

    def __init__(self, reason: str, message: str, arm: str | None = None):
        super().__init__(reason, message, arm)
        self.reason = reason
        self.message = message
        self.arm = arm

    def __str__(self) -> str:
        where = f"{self.arm} arm: " if self.arm else ""
        return f"{where}{self.message} [{self.reason}]"

    def to_dict(self) -> dict:
        """What an episode's info and metadata keep of it: reason, arm and message."""
        return {"reason": self.reason, "arm": self.arm, "message": self.message}
