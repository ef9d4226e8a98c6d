"""The shared action: 5 numbers per tool in [-1, 1], 10 for the two tools (left first).

| index | meaning (tool tip)                                   | keys left / right |
|-------|------------------------------------------------------|-------------------|
| 0     | in (+) / out (-) along the shaft                     | W / S  ·  I / K   |
| 1     | right (+) / left (-): box x, made perpendicular to the shaft | D / A · L / J |
| 2     | up (+) / down (-): the third direction, shaft x left/right | Q / E · U / O |
| 3     | roll CW (+) / CCW (-) about the shaft, seen from behind the tool | C / X · M / N |
| 4     | grasp (+, close) / release (-, open) the jaws        | R / F  ·  Y / H   |

Indices 0-2 are the paper's spherical coordinates about the port (radius, longitude, latitude)
made into a tip velocity: the tip moves along the shaft or across it, which is what a tool through
a fixed port can do. With the shaft in the box's x-z plane, "up" is +y of the box (away from the
trainee), which the endoscope shows as up the screen. Every number is a *rate*: holding a key
moves continuously, releasing stops. The speed setting (the paper's speed keys and slider) scales
linear and roll rates; it is not an action dimension.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import DEFAULT, CommandScale

TOOL_DOF = 5
N_TOOLS = 2
ACTION_DIM = TOOL_DOF * N_TOOLS
IN_OUT, LEFT_RIGHT, UP_DOWN, ROLL, GRASP = range(TOOL_DOF)
DOF_NAMES = ("in_out", "left_right", "up_down", "roll", "grasp")
ACTION_NAMES = tuple(f"{arm}.{n}" for arm in ("left", "right") for n in DOF_NAMES)

#: the representations of the shared action (`RoboScopeEnv(action_mode=...)`): "rate" (the numbers
#: above, in [-1, 1]: the keyboard's), "absolute" (each tool's target in port coordinates) and
#: "delta" (the target less a reference target the caller sets). The same 5 degrees of freedom per
#: tool in the same order; see docs/environments.md, "Action modes"
ACTION_MODES = ("rate", "absolute", "delta")
#: a tool target's 5 port coordinates, in the order of the 5 degrees of freedom: insertion depth
#: (m), the shaft's pivot angles toward box x and y (rad, `rcm.geometry.port_coords`), roll about
#: the shaft (rad, unwrapped) and jaw opening (0 closed, 1 open)
TARGET_DOF_NAMES = ("depth", "pivot_x", "pivot_y", "roll", "jaw")
TARGET_NAMES = tuple(f"{arm}.{n}" for arm in ("left", "right") for n in TARGET_DOF_NAMES)


class ActionError(ValueError):
    """An action that cannot be executed (wrong shape, NaN or infinite elements)."""


def check_action(action, dim: int = ACTION_DIM, strict: bool = False) -> tuple[np.ndarray, list[str]]:
    """Validate an action; returns (float64 copy clipped to [-1, 1], notes on clipped elements).

    Wrong shapes and non-finite elements raise `ActionError` naming the element. Elements outside
    [-1, 1] are clipped (and named in the notes), or raise when `strict`.
    """
    if type(action) is np.ndarray and action.shape == (dim,) and action.dtype == np.float64:
        a = action
        if kernels.max_abs(a, dim) <= 1.0:  # the common case: finite and in range (NaN, inf fail <=)
            return a.copy(), []
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ActionError(f"action must be {dim} numbers in [-1, 1]; could not read {action!r}: {e}") from None
    if a.shape != (dim,):
        raise ActionError(
            f"action must have shape ({dim},) = 5 per tool {list(ACTION_NAMES[:dim])}; got shape {a.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        names = ", ".join(f"{ACTION_NAMES[i]} (index {i}) = {a[i]}" for i in bad)
        raise ActionError(f"action has non-finite elements: {names}; each must be a number in [-1, 1]")
    out = np.flatnonzero(np.abs(a) > 1.0)
    notes = [f"{ACTION_NAMES[i]} (index {i}) = {a[i]:.4g} clipped to [-1, 1]" for i in out]
    if out.size and strict:
        raise ActionError("action out of range: " + "; ".join(notes))
    return np.clip(a, -1.0, 1.0), notes


def tip_basis(shaft_axis: np.ndarray) -> np.ndarray:
    """Columns: the in, right and up directions of the tip for a shaft along `shaft_axis`
    (unit vector from the port toward the tip, world frame)."""
    return kernels.tip_basis(np.asarray(shaft_axis, dtype=float))


@dataclass
class SpeedSetting:
    """One tool's speed slider: a factor in [speed_min, speed_max], stepped by the speed keys.

    `set` refuses a value outside the range (`ValueError` naming it); `step` moves by whole speed
    steps and stops at the ends, as a slider does. Values are kept as float32 numbers, so a
    setting recorded as float32 (the recorder's tick commands) replays exactly."""

    value: float = DEFAULT.command.speed_default
    scale: CommandScale = DEFAULT.command

    def __post_init__(self) -> None:
        self.set(self.value)

    def set(self, value: float) -> float:
        s = self.scale
        try:
            value = float(value)  # plain floats: called every control tick on replay
        except (TypeError, ValueError):
            value = math.nan
        if not (s.speed_min - 1e-6 <= value <= s.speed_max + 1e-6):  # NaN fails too
            raise ValueError(f"speed must be a number in [{s.speed_min}, {s.speed_max}] (the speed slider's range), "
                             f"got {value}")
        self.value = float(np.float32(min(max(value, s.speed_min), s.speed_max)))
        return self.value

    def step(self, n: int) -> float:
        """Move by `n` speed steps (negative: slower), stopping at the ends of the range."""
        s = self.scale
        return self.set(min(max(round(self.value + n * s.speed_step, 6), s.speed_min), s.speed_max))

    def increase(self) -> float:
        return self.step(1)

    def decrease(self) -> float:
        return self.step(-1)
