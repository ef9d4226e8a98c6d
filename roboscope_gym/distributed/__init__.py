"""Episodes sharded over Ray workers: `roboscope eval --ray` and `roboscope record --ray`.

Ray is an optional extra (``pip install 'roboscope-gym[ray]'``); nothing here imports it before
it is needed, and without it `RayUnavailable` says how to install it.

How the work is split (`run_pool`): a pool of Ray actors, one CPU each, each holding its own env
(and policy), fed **one episode at a time**: the driver sends an actor its next episode only when
the last one came back. An episode is run by the same function as in one process
(`policies.evaluate.run_episode`, `recording.session.record_session` with one episode), with the
episode's own seed, so where it runs does not change what it does. A worker that dies (killed,
out of memory, its machine gone) takes with it only the episode it was running: the driver sees
the actor die, puts that episode back at the head of the queue, where the first worker free runs
it again from its start, and starts a fresh worker in the dead one's place; the result says which
episodes were retried. Results are put back in episode order, whatever order
they finished in.

The fault-injection hook (`KILL_AT_STEP`, the hidden ``--ray-kill-episode`` option of the
commands) kills a worker with SIGKILL in the middle of the first attempt at one episode, which is
how the tests check the retry.
"""

from __future__ import annotations

import os
import signal
import socket
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

RAY_MISSING = ("--ray needs Ray, which is not installed: install the ray extra "
               "(pip install 'roboscope-gym[ray]', or uv sync --extra ray)")

#: the step (or frame) of an episode at which `kill_hook` kills its worker
KILL_AT_STEP = 5

#: attempts at one episode before the run gives up (each lost to a dead worker)
MAX_ATTEMPTS = 3


class RayUnavailable(Exception):
    """Ray is not installed, or the cluster at the address given cannot be reached."""


@dataclass
class RayOptions:
    """How to run episodes over Ray: `address` None starts a local Ray instance on this machine
    (with `workers` CPUs, default all of them); an address (``HOST:6379``, ``ray://HOST:10001``,
    ``auto``) connects to a running cluster. `workers`: actors running episodes at once (default:
    the CPUs of the local instance or of the cluster). `kill_episode`: fault injection (the first
    attempt at that episode kills its worker; tests only)."""

    address: str | None = None
    workers: int | None = None
    kill_episode: int | None = None


@dataclass
class PoolResult:
    """What `run_pool` gives back: each item's result in item order, the items retried after
    their worker died (one entry per retry), the workers used and the wall time of the episodes
    (s, from the first submission to the last result: the actors' start-up included)."""

    results: list
    retried: list[int] = field(default_factory=list)
    workers: int = 0
    wall_s: float = 0.0

    def retry_text(self, what: str = "episode") -> str:
        """The summary's line: "no episode retried", or "1 episode retried after a worker died (episode 3)"."""
        n = len(self.retried)
        if not n:
            return f"no {what} retried"
        s = "" if n == 1 else "s"
        return (f"{n} {what}{s} retried after a worker died ({what}{s} "
                f"{', '.join(str(i) for i in sorted(set(self.retried)))})")


def import_ray():
    """The `ray` module, or `RayUnavailable` saying how to install it."""
    try:
        # deferred: Ray is optional (the ray extra; ~0.7 s): a missing one is a clear error, and `roboscope --help`,
        # which imports this module, needs none
        import ray
    except ImportError:
        raise RayUnavailable(RAY_MISSING) from None
    return ray


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """`RayUnavailable` unless something answers at `address`'s host and port (``HOST:PORT`` or
    ``ray://HOST:PORT``): `ray.init` on an address where nothing listens retries for minutes.
    ``auto`` (the cluster this machine belongs to) is left to Ray."""
    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise RayUnavailable(f"--ray-address {address}: give HOST:PORT (the head node's GCS port, 6379 unless "
                             "`ray start --head --port` said otherwise), ray://HOST:10001 or auto")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise RayUnavailable(f"no Ray cluster answers at {address} ({e.strerror or e}): start one with "
                             "`ray start --head` on that machine, or check the host and port") from None


@contextmanager
def ray_session(options: RayOptions) -> Iterator[int]:
    """Ray, ready for `run_pool`; yields the number of workers to use. A Ray already initialised
    in this process (a test's, a notebook's) is used as it is and left running; otherwise a local
    instance is started (`options.address` None) or the cluster at the address joined, and shut
    down at the end."""
    ray = import_ray()
    if options.workers is not None and options.workers < 1:
        raise RayUnavailable(f"--workers must be at least 1, got {options.workers}")
    started = False
    if options.address is not None:
        check_reachable(options.address)
    if not ray.is_initialized():
        quiet = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        if options.address is None:
            ray.init(address="local", num_cpus=options.workers or os.cpu_count() or 1, **quiet)
        else:
            try:
                ray.init(address=options.address, **quiet)
            except (ConnectionError, RuntimeError, TimeoutError, ValueError) as e:
                raise RayUnavailable(f"cannot join the Ray cluster at {options.address}: {e}") from None
        started = True
    try:
        # each worker holds one CPU for its life: more workers than CPUs would wait for ever
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        yield min(options.workers or cpus, cpus)
    finally:
        if started:
            ray.shutdown()


def kill_hook(kill_episode: int | None, index: int, attempt: int) -> Callable[..., None] | None:
    """Fault injection: for the first attempt at episode `kill_episode`, a per-step hook that
    SIGKILLs this worker's own process at step `KILL_AT_STEP` (mid-episode, nothing of it
    returned); None for every other episode and attempt."""
    if kill_episode is None or index != kill_episode or attempt != 0:
        return None

    def hook(*args) -> None:
        n = args[-1] if len(args) == 1 else args[1]  # on_step(n) or on_frame(k, n, frame)
        if n >= KILL_AT_STEP:
            os.kill(os.getpid(), signal.SIGKILL)

    return hook


def run_pool(worker_cls: type, worker_args: tuple, items: Sequence, workers: int,
             on_result: Callable[[int, Any], None] | None = None, max_attempts: int = MAX_ATTEMPTS) -> PoolResult:
    """Run ``worker_cls(*worker_args).run(index, item, attempt)`` for every item on up to `workers`
    Ray actors (one CPU each), one item per actor at a time. Each actor first runs
    ``ready()`` (building its env and policy: the imports and loading of a fresh process) and is
    given items once that returns. A dead actor's item goes back to the head of the queue, for
    whichever actor is free first (at most `max_attempts` attempts in all), and a fresh actor
    starts in the dead one's place. `on_result(index, result)` is called in the driver as each
    item completes (in completion order). An exception raised by the worker's own code (not a
    dead worker) stops the run and is raised here as it was raised there."""
    ray = import_ray()
    from ray.exceptions import RayActorError, RayTaskError  # deferred: Ray is optional, as in import_ray

    actor = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(worker_cls)
    pending = deque(range(len(items)))
    attempts = [0] * len(items)
    out = PoolResult(results=[None] * len(items), workers=min(workers, len(items)))
    warming: dict = {}  # ready() in flight -> actor
    inflight: dict = {}  # run() in flight -> (actor, item index)
    idle: list = []
    actors: list = []
    starts_lost = 0
    t0 = time.perf_counter()

    def start() -> None:
        a = actor.remote(*worker_args)
        actors.append(a)
        warming[a.ready.remote()] = a

    def free(a) -> None:
        if pending:
            i = pending.popleft()
            inflight[a.run.remote(i, items[i], attempts[i])] = (a, i)
        else:
            idle.append(a)

    def unwrapped(e: BaseException) -> BaseException:
        cause = getattr(e, "cause", None)
        return cause if isinstance(cause, Exception) else e

    try:
        for _ in range(out.workers):
            start()
        done = 0
        while done < len(items):
            (ref,), _ = ray.wait([*inflight, *warming], num_returns=1)
            if ref in warming:
                a = warming.pop(ref)
                try:
                    ray.get(ref)
                except RayActorError:  # died before it ran anything: nothing lost; start another
                    starts_lost += 1
                    if starts_lost > max_attempts * out.workers:
                        raise RuntimeError("Ray workers keep dying as they start: look at the Ray logs") from None
                    start()
                    continue
                except RayTaskError as e:  # building the env or the policy failed: the same error here
                    raise unwrapped(e) from None
                free(a)
                continue
            a, i = inflight.pop(ref)
            try:
                result = ray.get(ref)
            except RayActorError:
                # the worker died with item i in progress: that item only is lost, and runs again
                # from its start; the other workers' items are untouched
                attempts[i] += 1
                out.retried.append(i)
                if attempts[i] >= max_attempts:
                    raise RuntimeError(f"item {i} lost its worker {attempts[i]} times; giving up (a worker that "
                                       "dies on every attempt: look at the Ray logs)") from None
                pending.appendleft(i)
                if idle:
                    free(idle.pop())
                start()
                continue
            except RayTaskError as e:
                raise unwrapped(e) from None
            out.results[i] = result
            done += 1
            if on_result is not None:
                on_result(i, result)
            free(a)
        out.wall_s = time.perf_counter() - t0
        return out
    finally:
        for a in actors:
            ray.kill(a, no_restart=True)
