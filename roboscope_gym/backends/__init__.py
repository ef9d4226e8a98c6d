"""Backends: where the joint commands go, one module each (`sim`: the MuJoCo twin; `ur`: both UR3s
through ur_rtde). A backend is one file here whose module-level ``BACKEND`` is its class, behind the
`Backend` protocol (`backends.base`); `backend_class(name)` finds it by the module's name."""

from __future__ import annotations

import importlib
import pkgutil

from roboscope_gym.backends.base import Backend, MeasuredState, TickOutcome

#: the backends' names: every module of this package but the protocol's
BACKENDS: tuple[str, ...] = tuple(sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name != "base"))


def backend_class(name: str) -> type[Backend]:
    """The backend class called `name` (``BACKEND`` of `roboscope_gym.backends.<name>`); a
    `ValueError` naming the backends there are for anything else."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose one of {list(BACKENDS)}")
    return importlib.import_module(f"{__name__}.{name}").BACKEND


__all__ = ["BACKENDS", "Backend", "MeasuredState", "TickOutcome", "backend_class"]
