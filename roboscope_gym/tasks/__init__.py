"""Standardized training tasks, one folder each, registered by their specs.

A task is one folder (package) of this one, ``<name>/``, whose ``__init__.py`` holds its ``SPEC``
(`tasks.spec.TaskSpec`: its Gymnasium id, its classes, its assessment hooks, its version history);
every folder here is found and registered when this package is imported (`import roboscope_gym`
does, as gym-aloha registers its envs), and a task from elsewhere (a test's, a user's) is added
with `register_task(spec)`. Registration is cheap: a spec names its classes as strings, so a task's
code is imported when the task is first made. Adding a task touches nothing outside its folder.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from typing import TYPE_CHECKING

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

from roboscope_gym.config import DEFAULT
from roboscope_gym.tasks.spec import TaskSpec, load

if TYPE_CHECKING:  # pragma: no cover (types only: the classes load with their task)
    from roboscope_gym.tasks.base import Task
    from roboscope_gym.tasks.expert import Expert

#: registry name -> its spec, in the order registered
REGISTRY: dict[str, TaskSpec] = {}
#: the entry point every task's Gymnasium id is registered with (a string: the environments load on
#: the first `gym.make`); `gym.make` puts the one `TimeLimit` on at the registered ``max_episode_steps``
ENTRY_POINT = "roboscope_gym.envs:registered_env"
#: the goal kind's outermost wrapper (after `gym.make`'s `TimeLimit`): it offers `compute_reward`
GOAL_WRAPPER = "roboscope_gym.envs:GoalRewardAccess"


def registered_steps(spec: TaskSpec) -> int | None:
    """The ``max_episode_steps`` `spec` registers: its cut-off (s) at the default env step
    (`config.DEFAULT`'s 25 Hz); None for a spec that declares no cut-off."""
    if spec.cutoff_time is None:
        return None
    return round(spec.cutoff_time * DEFAULT.control.env_rate_hz)


def register_task(spec: TaskSpec) -> TaskSpec:
    """Register `spec`: its name for `make_task` and the rest of the package, its Gymnasium id for
    `gym.make` with ``max_episode_steps`` at its cut-off (`registered_steps`; what `gym.spec(id)`
    shows and `gym.make`'s one `TimeLimit` truncates at). The goal kind goes without the passive
    checker and order-enforcing wrappers, and with `GoalRewardAccess` outermost: Gymnasium 1.x
    wrappers do not forward `compute_reward`, which HER and SB3's check_env call. The same spec
    again is a no-op; another spec of a name or id already taken is a `ValueError`."""
    if not isinstance(spec, TaskSpec):
        raise TypeError(f"register_task takes a roboscope_gym.tasks.spec.TaskSpec, got {type(spec).__name__}")
    old = REGISTRY.get(spec.name)
    if old is not None:
        if old == spec:
            return old
        raise ValueError(f"a task named {spec.name!r} is registered already ({old.gym_id}, {old.task}); "
                         "give yours another name")
    taken = [s.name for s in REGISTRY.values() if _family(s.gym_id) == _family(spec.gym_id)]
    if taken:
        raise ValueError(f"Gymnasium id {spec.gym_id} is a version of task {taken[0]!r}'s "
                         f"{REGISTRY[taken[0]].gym_id}: give the task another id")
    REGISTRY[spec.name] = spec
    if spec.gym_id not in gym.registry:
        goal = spec.kind == "goal"
        extra = (WrapperSpec("GoalRewardAccess", GOAL_WRAPPER, {}),) if goal else ()
        gym.register(id=spec.gym_id, entry_point=ENTRY_POINT, kwargs={"task": spec.name},
                     max_episode_steps=registered_steps(spec), disable_env_checker=goal, order_enforce=not goal,
                     additional_wrappers=extra)
    return spec


def _family(gym_id: str) -> str:
    """A Gymnasium id without its version ("RoboScope/PegTransfer")."""
    return gym_id.rsplit("-v", 1)[0]


def _register_folders() -> None:
    """Every task folder of this package, in name order."""
    for m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if m.ispkg:
            register_task(importlib.import_module(f"{__name__}.{m.name}").SPEC)


def env_ids() -> list[str]:
    """Every registered task's Gymnasium id."""
    return [s.gym_id for s in REGISTRY.values()]


def resolve_task_name(name: str) -> str:
    """A registry name from a name or a Gymnasium id ("peg_transfer", "PegTransfer-v1" and
    "RoboScope/PegTransfer-v1" are the same task); a clear error for anything else, and for an
    older version of a task (with its current id)."""
    if not isinstance(name, str):
        raise ValueError(f"a task is named by a string; got {name!r} ({type(name).__name__})")
    if name in REGISTRY:
        return name
    for spec in REGISTRY.values():
        if name in (spec.gym_id, spec.gym_id.split("/", 1)[1]):
            return spec.name
    for spec in REGISTRY.values():
        family = _family(spec.gym_id)
        if _family(name) in (family, family.split("/", 1)[1]):
            raise ValueError(f"{name} is not this package's version of the task: {spec.name!r} is {spec.gym_id} "
                             "now (its version history says what changed: the task's docs page)")
    raise ValueError(f"unknown task {name!r}; choose one of {sorted(REGISTRY)} "
                     f"(or their Gymnasium ids {sorted(s.gym_id for s in REGISTRY.values())})")


def task_spec(name: str) -> TaskSpec:
    """The spec of the task called `name` (a registry name, or its Gymnasium id)."""
    return REGISTRY[resolve_task_name(name)]


def task_class(name: str) -> type[Task]:
    """The `Task` class of the task called `name` (a registry name, or its Gymnasium id)."""
    spec = task_spec(name)
    cls = load(spec.task)
    if getattr(cls, "name", None) != spec.name:
        raise ValueError(f"{spec.task} is named {getattr(cls, 'name', None)!r}; its spec names it {spec.name!r}")
    if spec.cutoff_time is not None and getattr(cls, "cutoff_time", None) != spec.cutoff_time:
        raise ValueError(f"{spec.task}.cutoff_time is {getattr(cls, 'cutoff_time', None)!r} s; its spec's cutoff_time "
                         f"(what {spec.gym_id} registers as max_episode_steps) is {spec.cutoff_time!r} s: make them "
                         "one figure")
    return cls


def make_task(name: str, **kwargs) -> Task:
    return task_class(name)(**kwargs)


def make_expert(name: str, **options) -> Expert:
    """The scripted expert of the task called `name` (`TaskSpec.expert`), made afresh, with
    `options` given to its constructor (PegTransfer's ``jaw_opening``, for example); an option the
    expert does not take is a ValueError naming the ones it does."""
    spec = task_spec(name)
    if spec.expert is None:
        with_one = sorted(s.name for s in REGISTRY.values() if s.expert is not None)
        raise ValueError(f"no scripted expert for task {spec.name!r}; experts exist for {with_one}")
    cls = load(spec.expert)
    if options:
        takes = [p for p in inspect.signature(cls).parameters if p not in ("self", "args", "kwargs")]
        unknown = sorted(set(options) - set(takes))
        if unknown:
            raise ValueError(f"the {spec.name} expert takes no option {', '.join(map(repr, unknown))}; "
                             f"its options: {', '.join(takes) or 'none'}")
    return cls(**options)


_register_folders()
#: the Gymnasium ids of the package's own tasks
ENV_IDS: list[str] = env_ids()

__all__ = ["ENV_IDS", "REGISTRY", "TaskSpec", "env_ids", "make_expert", "make_task", "register_task",
           "resolve_task_name", "task_class", "task_spec"]
