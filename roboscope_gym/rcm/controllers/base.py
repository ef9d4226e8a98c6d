"""The controller interface: one arm, targets in, the next joint command out.

A controller keeps its own commanded joint configuration ``q`` (what was last sent to the arm) and
linearizes about it, as a servoJ stream does; `sync` re-seeds it, for instance with the measured
joints after the safety guard held the arm.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics


class ArmController(ABC):
    name: ClassVar[str]

    def __init__(self, kin: ArmKinematics, port: np.ndarray, cfg: RoboScopeConfig = DEFAULT):
        self.kin = kin
        self.port = np.asarray(port, dtype=float)
        self.cfg = cfg
        self.q: np.ndarray = np.zeros(6)

    def reset(self, q: np.ndarray, roll: float) -> np.ndarray:
        """Start from joints `q` with the tool's roll target `roll`; returns the joints control
        starts from (a controller may first move wrist 3, as the paper's does)."""
        self.sync(q)
        return self.q.copy()

    def sync(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float)

    @property
    def tip(self) -> np.ndarray:
        """Tool-tip position (world, m) of the last command."""
        return self.kin.tip(self.q)

    @abstractmethod
    def step(self, tip: np.ndarray, roll: float, dt: float) -> np.ndarray:
        """Next joint command (rad) for tip target `tip` (world, m) and roll `roll` (rad) after `dt` s."""


_REGISTRY: dict[str, type[ArmController]] = {}


def register(cls: type[ArmController]) -> type[ArmController]:
    _REGISTRY[cls.name] = cls
    return cls


def controller_names() -> list[str]:
    return sorted(_REGISTRY)


def make_controller(name: str, kin: ArmKinematics, port: np.ndarray, cfg: RoboScopeConfig = DEFAULT) -> ArmController:
    try:
        cls = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {controller_names()}") from None
    return cls(kin, port, cfg)
