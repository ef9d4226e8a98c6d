"""Gymnasium's AsyncVectorEnv with workers that wait for their next command awake.

A worker of `gymnasium.vector.AsyncVectorEnv` sleeps in `pipe.recv()` between steps, while the
main process gathers every worker's result and sends the next actions. On this project's 2-core
VM an idle CPU comes back slow: a step taken right after a 0.5 ms sleep costs 1.1-1.3 x one taken
back to back (`roboscope bench env` measures it), and the lock-step exchange makes every worker
sleep like that every step. `SpinWorker` is Gymnasium's own worker (`_async_worker`, through the
documented `worker=` hook) reading from a pipe that polls for up to `spin_s` (yielding the CPU to
anything else runnable, such as the main process) before it blocks. It buys speed with CPU time:
a waiting worker keeps its core busy for at most `spin_s`, then sleeps as before, so a main process
that takes longer between steps (a policy update) costs little. Results are identical to the
default worker's (tested). Use it where cores are few and steps short; elsewhere the default is fine.

    envs = make_async_vector_env("RoboScope/PegTransfer-v1", 2)            # spinning workers
    envs = gym.make_vec("RoboScope/PegTransfer-v1", 2, vectorization_mode="async",
                        vector_kwargs={"worker": SpinWorker()})            # the same through Gymnasium
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector.async_vector_env import _async_worker

DEFAULT_SPIN_S = 0.002


class SpinningPipe:
    """A worker's end of the command pipe whose `recv` polls for up to `spin_s` before blocking."""

    def __init__(self, pipe, spin_s: float = DEFAULT_SPIN_S):
        self._pipe = pipe
        self.spin_s = float(spin_s)

    def recv(self):
        pipe = self._pipe
        if self.spin_s > 0 and not pipe.poll(0):
            end = time.perf_counter() + self.spin_s
            while not pipe.poll(0) and time.perf_counter() < end:
                os.sched_yield()  # the main process, if it shares this core, runs first
        return pipe.recv()

    def __getattr__(self, name):  # send, poll, close: the pipe's own
        return getattr(self._pipe, name)


class SpinWorker:
    """An `AsyncVectorEnv(worker=...)`: Gymnasium's worker on a `SpinningPipe`. Picklable, so
    `context="spawn"` works too."""

    def __init__(self, spin_s: float = DEFAULT_SPIN_S):
        if not spin_s >= 0:
            raise ValueError(f"spin_s must be a number of seconds >= 0, got {spin_s!r}")
        self.spin_s = float(spin_s)

    def __call__(self, index, env_fn, pipe, *rest):  # the rest: parent pipe, shared memory, error queue, ...
        return _async_worker(index, env_fn, SpinningPipe(pipe, self.spin_s), *rest)


def make_async_vector_env(env_id: str, num_envs: int, spin_s: float = DEFAULT_SPIN_S,
                          vector_kwargs: dict | None = None, **env_kwargs) -> gym.vector.AsyncVectorEnv:
    """`num_envs` copies of `env_id` (made with `env_kwargs`) in an AsyncVectorEnv whose workers
    spin for `spin_s` before sleeping (`spin_s=0`: Gymnasium's default worker)."""
    if not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    kwargs = dict(vector_kwargs or {})
    if spin_s:
        kwargs["worker"] = SpinWorker(spin_s)
    return gym.vector.AsyncVectorEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(num_envs)], **kwargs)


# --- several envs per worker -------------------------------------------------------------------


class _RecordingSyncVectorEnv(gym.vector.SyncVectorEnv):
    """A worker's batch: Gymnasium's SyncVectorEnv (its autoreset, its order of resets and steps)
    that records each `_add_info(info, i)` call instead of merging, so that the main process can
    replay the calls of every worker in env order and build exactly the infos one SyncVectorEnv
    over all the envs builds (the dtype of an info array is the first env's value's, which a
    merge of per-worker arrays would not always reproduce)."""

    def __init__(self, *args, **kwargs):
        self.records: list[tuple[int, dict]] = []
        super().__init__(*args, **kwargs)

    def _add_info(self, vector_infos, env_info, env_num):
        self.records.append((env_num, env_info))
        return vector_infos


def _tree_slice(tree, start: int, stop: int):
    if isinstance(tree, dict):
        return {k: _tree_slice(v, start, stop) for k, v in tree.items()}
    if isinstance(tree, tuple):
        return tuple(_tree_slice(v, start, stop) for v in tree)
    return tree[start:stop]


def _error_payload(exc: BaseException) -> tuple:
    import pickle
    import traceback

    tb = "".join(traceback.format_exception(exc))
    try:
        blob = pickle.dumps(exc)
        pickle.loads(blob)
    except Exception:  # an exception that does not travel: its type's name and message do
        blob = None
    return type(exc).__qualname__, str(exc), tb, blob


def _make_batch(env_fns, shm, start, stop, num_envs, space, autoreset_mode):
    envs = _RecordingSyncVectorEnv(env_fns, copy=False, autoreset_mode=autoreset_mode)
    if shm is not None:
        from gymnasium.vector.utils import read_from_shared_memory

        envs._observations = _tree_slice(read_from_shared_memory(space, shm, n=num_envs), start, stop)
    return envs


def _run_command(envs, cmd, data, shm_used: bool):
    """What a batch does for one command from the main process; its answer."""
    if cmd == "step":
        envs.records = []
        obs, rew, term, trunc, _ = envs.step(data)
        return rew, term, trunc, envs.records, None if shm_used else obs
    if cmd == "reset":
        envs.records = []
        seeds, options = data
        if isinstance(options, list):  # one options dict per env: a masked reset per distinct one
            obs = _reset_each(envs, seeds, options)
        elif options is not None and "reset_mask" in options and not options["reset_mask"].any():
            return [], None  # none of this batch's envs resets (as in one SyncVectorEnv)
        else:
            obs, _ = envs.reset(seed=seeds, options=options)
        return envs.records, None if shm_used else obs
    if cmd == "map":
        fn, local, args, kwargs = data
        return [fn(envs.envs[i], *args, **kwargs) for i in local]
    if cmd == "render":
        return envs.render()
    raise RuntimeError(f"unknown command {cmd!r}")


def _batched_worker(index, env_fns, pipe, parent_pipe, shm, start, stop, num_envs, space,
                    autoreset_mode, spin_s):
    """One worker process: a SyncVectorEnv over envs [start, stop) of the batched env, commands
    from `pipe` (a `SpinningPipe`), observations written into the shared buffer `shm` in place
    (the SyncVectorEnv's own observation buffer is the worker's slice of it)."""
    if parent_pipe is not None:
        parent_pipe.close()
    pipe = SpinningPipe(pipe, spin_s)
    envs = None
    try:
        envs = _make_batch([fn.fn for fn in env_fns], shm, start, stop, num_envs, space, autoreset_mode)
        pipe.send((True, None))
    except (KeyboardInterrupt, Exception) as exc:
        pipe.send((False, _error_payload(exc)))
        envs = None
    while True:
        try:
            cmd, data = pipe.recv()
        except (EOFError, OSError):  # the main process went away
            break
        if cmd == "close":
            if envs is not None:
                envs.close()
            pipe.send((True, None))
            break
        try:
            if envs is None:
                raise RuntimeError("this worker's envs could not be made (see the first error)")
            pipe.send((True, _run_command(envs, cmd, data, shm is not None)))
        except (KeyboardInterrupt, Exception) as exc:
            pipe.send((False, _error_payload(exc)))
    pipe.close()


class _MainBatch:
    """The batch that the main process steps itself (`step_in_main=True`), behind a pipe's
    interface: `send` keeps the command, `recv` runs it. The main process sends to every worker
    first and receives from this batch first, so it steps its envs while the workers step theirs."""

    def __init__(self, envs, shm_used: bool):
        self.envs, self.shm_used, self.closed, self._cmd = envs, shm_used, False, None

    def send(self, msg):
        self._cmd = msg

    def recv(self):
        if self._cmd is None:  # the constructor's "are your envs made?"
            return True, None
        (cmd, data), self._cmd = self._cmd, None
        try:
            if cmd == "close":
                self.envs.close()
                return True, None
            return True, _run_command(self.envs, cmd, data, self.shm_used)
        except (KeyboardInterrupt, Exception) as exc:
            return False, _error_payload(exc)

    def poll(self, timeout=0):
        return self._cmd is not None

    def close(self):
        self.closed = True


def _reset_each(envs, seeds, options: list):
    """Reset every env of a SyncVectorEnv with its own options: one masked reset (Gymnasium's
    `reset_mask`) per distinct options dict."""
    groups: list[tuple[dict, list[int]]] = []
    for i, opts in enumerate(options):
        for o, members in groups:
            if o == opts:
                members.append(i)
                break
        else:
            groups.append((opts, [i]))
    obs = None
    for opts, members in groups:
        mask = np.zeros(len(options), np.bool_)
        mask[members] = True
        obs, _ = envs.reset(seed=seeds, options={**(opts or {}), "reset_mask": mask})
    return obs


def _call_env(env, name, *args, **kwargs):  # SyncVectorEnv.call on one env
    function = env.get_wrapper_attr(name)
    return function(*args, **kwargs) if callable(function) else function


def _set_env_attr(env, name, value):
    env.set_wrapper_attr(name, value)


class WorkerError(RuntimeError):
    """An exception raised in a worker of a `BatchedVectorEnv` that could not be sent to the main
    process as itself (it does not pickle): its type's name, message and the worker's traceback."""


class BatchedVectorEnv(gym.vector.VectorEnv):
    """A Gymnasium vector env whose worker processes each step a batch of envs: worker `w` holds a
    `gymnasium.vector.SyncVectorEnv` over its slice of `env_fns` (contiguous, sizes differing by
    at most one when `num_workers` does not divide the number of envs). One vector step is one
    message to each worker (its slice of the actions) and one back (rewards, flags, the envs'
    infos); observations go through shared memory, written in place by the workers.

    It returns what one `SyncVectorEnv(env_fns, autoreset_mode=...)` returns, bit for bit
    (observations, rewards, terminations, truncations, infos with their `_key` masks, autoresets;
    tested), at a fraction of the exchanges of an `AsyncVectorEnv` with one env per worker: on few
    cores, where waking a worker costs more than the step it runs, batching is what scales.
    Workers wait for their next command awake for up to `spin_s` (see `SpinningPipe`).
    `step_in_main=True`: the first batch is stepped by the main process itself, while the other
    workers step theirs (one process fewer to wake each step; the main process is then busy for
    the step, as with a SyncVectorEnv).

    An exception raised in a worker is raised again in the main process as itself, with a note
    naming the worker and its envs and carrying the worker's traceback (`WorkerError` if it does
    not pickle), once every worker has answered, so the env stays usable (after a `reset`).

        envs = BatchedVectorEnv([lambda: gym.make("RoboScope/PegTransfer-v1")] * 8, num_workers=2)
        envs = make_batched_vector_env("RoboScope/PegTransfer-v1", 8, num_workers=2)   # the same
    """

    def __init__(self, env_fns, num_workers: int = 2, *, copy: bool = True, shared_memory: bool = True,
                 autoreset_mode: str | gym.vector.AutoresetMode = gym.vector.AutoresetMode.NEXT_STEP,
                 spin_s: float = DEFAULT_SPIN_S, step_in_main: bool = False, context: str | None = None,
                 daemon: bool = True):
        import multiprocessing as mp

        from gymnasium.vector.utils import (
            CloudpickleWrapper, batch_space, clear_mpi_env_vars, create_empty_array, create_shared_memory,
            read_from_shared_memory,
        )

        env_fns = list(env_fns) if not callable(env_fns) else env_fns
        if callable(env_fns) or not env_fns or not all(callable(f) for f in env_fns):
            raise ValueError("env_fns must be a non-empty sequence of callables that each make an env, "
                             f"got {env_fns!r}")
        n = len(env_fns)
        if isinstance(num_workers, bool) or not isinstance(num_workers, (int, np.integer)) or not 1 <= num_workers <= n:
            raise ValueError(f"num_workers must be an integer from 1 to the number of envs ({n}), got {num_workers!r}; "
                             "a worker steps one or more envs, the batches differ by at most one env")
        if not spin_s >= 0:
            raise ValueError(f"spin_s must be a number of seconds >= 0, got {spin_s!r}")
        self.autoreset_mode = (autoreset_mode if isinstance(autoreset_mode, gym.vector.AutoresetMode)
                               else gym.vector.AutoresetMode(autoreset_mode))
        self.env_fns, self.copy, self.shared_memory, self.spin_s = env_fns, copy, shared_memory, float(spin_s)
        self.step_in_main = bool(step_in_main)
        self.num_envs, self.num_workers = n, int(num_workers)
        sizes = [n // self.num_workers + (w < n % self.num_workers) for w in range(self.num_workers)]
        if step_in_main:  # the main process also runs the exchange: give it the smaller batch
            sizes = sizes[::-1]
        bounds = np.concatenate([[0], np.cumsum(sizes)]).tolist()
        self.slices = [(bounds[w], bounds[w + 1]) for w in range(self.num_workers)]

        dummy = env_fns[0]()  # the spaces and metadata, as AsyncVectorEnv gets them
        self.metadata = dict(dummy.metadata)
        self.metadata["autoreset_mode"] = self.autoreset_mode
        self.render_mode = dummy.render_mode
        self.single_action_space = dummy.action_space
        self.single_observation_space = dummy.observation_space
        dummy.close()
        del dummy
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._box_actions = isinstance(self.single_action_space, gym.spaces.Box)

        ctx = mp.get_context(context)
        if shared_memory:
            try:
                shm = create_shared_memory(self.single_observation_space, n=n, ctx=ctx)
            except Exception as exc:
                raise ValueError(f"the observation space {self.single_observation_space} does not fit shared memory; "
                                 "use shared_memory=False") from exc
            self._obs = read_from_shared_memory(self.single_observation_space, shm, n=n)
        else:
            shm = None
            self._obs = create_empty_array(self.single_observation_space, n=n, fn=np.zeros)
        self._pipes, self._processes = [], []
        self.closed = False
        with clear_mpi_env_vars():
            for w, (start, stop) in enumerate(self.slices):
                if w == 0 and step_in_main:
                    self._pipes.append(None)  # made below, once the workers are forked (no GL context to fork)
                    self._processes.append(None)
                    continue
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_batched_worker, name=f"Worker<{type(self).__name__}>-{w}", daemon=daemon,
                                   args=(w, [CloudpickleWrapper(f) for f in env_fns[start:stop]], child, parent, shm,
                                         start, stop, n, self.single_observation_space, self.autoreset_mode,
                                         self.spin_s))
                self._pipes.append(parent)
                self._processes.append(proc)
                proc.start()
                child.close()  # the worker's end lives in the worker only: its death reads as EOF here
        if step_in_main:
            self._pipes[0] = _MainBatch(None, shm is not None)
            try:
                start, stop = self.slices[0]
                self._pipes[0].envs = _make_batch(env_fns[start:stop], shm, start, stop, n,
                                                  self.single_observation_space, self.autoreset_mode)
            except BaseException:
                self.close(terminate=True)
                raise
        try:
            self._gather(lambda w, r: None)  # the envs are made (or their errors raised)
        except BaseException:
            self.close(terminate=True)
            raise

    # --- the exchange ---

    def _gather(self, take):
        """Receive every worker's answer (all of them, so the pipes stay in step), call
        `take(worker, result)` for each good one in worker order, then raise the first error."""
        error = None
        for w, pipe in enumerate(self._pipes):
            try:
                ok, result = pipe.recv()
            except (EOFError, OSError):
                code = self._processes[w].exitcode if self._processes[w] is not None else None
                ok, result = False, ("EOFError", f"the worker process died (exit code {code})", "", None)
            if ok:
                if error is None:
                    take(w, result)
            elif error is None:
                error = (w, result)
        if error is not None:
            self._raise(*error)

    def _raise(self, w: int, payload: tuple):
        import pickle

        name, msg, tb, blob = payload
        start, stop = self.slices[w]
        who = "the main process's batch" if self._processes[w] is None else f"worker {w}"
        where = f"raised in {who} of {type(self).__name__} (envs {start} to {stop - 1})"
        exc = None
        if blob is not None:
            try:
                exc = pickle.loads(blob)
            except Exception:
                exc = None
        if exc is None:
            exc = WorkerError(f"{name}: {msg} ({where})")
        exc.add_note(f"{where}; the worker's traceback:\n{tb}" if tb else where)
        raise exc

    def _send(self, cmd, data_for):
        self._check_open()
        for w, pipe in enumerate(self._pipes):
            try:
                pipe.send((cmd, data_for(w)))
            except (BrokenPipeError, ConnectionResetError):
                pass  # a dead worker: its recv in _gather says so, once the others have answered

    def _check_open(self):
        if self.closed:
            raise RuntimeError(f"this {type(self).__name__} is closed")

    def _output_obs(self, local_obs):
        if not self.shared_memory:
            def put(w, o):
                start, stop = self.slices[w]
                _tree_assign(self._obs, o, start, stop)
            for w, o in local_obs:
                if o is not None:
                    put(w, o)
        if self.copy:
            from copy import deepcopy

            return deepcopy(self._obs)
        return self._obs

    # --- the vector env API ---

    def reset(self, *, seed=None, options=None):
        n = self.num_envs
        if seed is None:
            seed = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seed = [int(seed) + i for i in range(n)]
        seed = list(seed)
        if len(seed) != n:
            raise ValueError(f"If seeds are passed as a list the length must match num_envs={n} but got length={len(seed)}.")
        mask = None
        if options is not None and "reset_mask" in options:
            options = dict(options)
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
            if mask.shape != (n,):
                raise ValueError(f"`options['reset_mask']` must have shape `({n},)`, got {mask.shape}")
            if mask.dtype != np.bool_:
                raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
            if not mask.any():
                raise ValueError("`options['reset_mask']` must contain a boolean array with at least one True value, "
                                 f"got reset_mask={mask}")

        def data(w):
            start, stop = self.slices[w]
            opts = options if mask is None else {**options, "reset_mask": mask[start:stop]}
            return seed[start:stop], opts

        self._send("reset", data)
        infos, local_obs = {}, []

        def take(w, result):
            nonlocal infos
            records, obs = result
            start = self.slices[w][0]
            for i, info in records:
                infos = self._add_info(infos, info, start + i)
            local_obs.append((w, obs))

        self._gather(take)
        return self._output_obs(local_obs), infos

    def _actions_for(self, actions):
        if self._box_actions:
            actions = np.asarray(actions)
            return lambda w: actions[self.slices[w][0]:self.slices[w][1]]
        from gymnasium.vector.utils import concatenate, create_empty_array, iterate

        items = list(iterate(self.action_space, actions))

        def part(w):
            start, stop = self.slices[w]
            out = create_empty_array(self.single_action_space, n=stop - start, fn=np.zeros)
            return concatenate(self.single_action_space, items[start:stop], out)
        return part

    def step(self, actions):
        self._send("step", self._actions_for(actions))
        n = self.num_envs
        rewards, terms, truncs = np.zeros(n, np.float64), np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        infos, local_obs = {}, []

        def take(w, result):
            nonlocal infos
            rew, term, trunc, records, obs = result
            start, stop = self.slices[w]
            rewards[start:stop], terms[start:stop], truncs[start:stop] = rew, term, trunc
            for i, info in records:
                infos = self._add_info(infos, info, start + i)
            local_obs.append((w, obs))

        self._gather(take)
        return self._output_obs(local_obs), rewards, terms, truncs, infos

    def _step_records(self, actions):
        """`step`, with each env's infos as a list of (env index, info) in the order its
        SyncVectorEnv produced them, not merged (for the stable-baselines3 adapter)."""
        self._send("step", self._actions_for(actions))
        n = self.num_envs
        rewards, terms, truncs = np.zeros(n, np.float64), np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        records_all, local_obs = [], []

        def take(w, result):
            rew, term, trunc, records, obs = result
            start, stop = self.slices[w]
            rewards[start:stop], terms[start:stop], truncs[start:stop] = rew, term, trunc
            records_all.extend((start + i, info) for i, info in records)
            local_obs.append((w, obs))

        self._gather(take)
        return self._output_obs(local_obs), rewards, terms, truncs, records_all

    def _reset_records(self, seeds, options: list[dict] | None = None):
        """`reset` with one seed and one options dict per env, the infos as (env index, info)
        records (for the stable-baselines3 adapter)."""
        if options is not None and not any(options):
            options = None

        def data(w):
            start, stop = self.slices[w]
            return list(seeds[start:stop]), None if options is None else list(options[start:stop])
        self._send("reset", data)
        records_all, local_obs = [], []

        def take(w, result):
            records, obs = result
            records_all.extend((self.slices[w][0] + i, info) for i, info in records)
            local_obs.append((w, obs))

        self._gather(take)
        return self._output_obs(local_obs), records_all

    def map_envs(self, fn, *args, indices=None, **kwargs) -> list:
        """`fn(env, *args, **kwargs)` for each env of `indices` (all by default), run in its worker;
        `fn` must pickle (a module-level function). The results in the order of `indices`."""
        idx = list(range(self.num_envs)) if indices is None else [int(i) for i in indices]
        if any(not 0 <= i < self.num_envs for i in idx):
            raise ValueError(f"env indices must be in 0..{self.num_envs - 1}, got {idx}")
        local = [[i - start for i in idx if start <= i < stop] for start, stop in self.slices]
        self._send("map", lambda w: (fn, local[w], args, kwargs))
        found: dict[int, object] = {}

        def take(w, results):
            start = self.slices[w][0]
            found.update({start + i: r for i, r in zip(local[w], results)})

        self._gather(take)
        return [found[i] for i in idx]

    def call(self, name: str, *args, **kwargs) -> tuple:
        return tuple(self.map_envs(_call_env, name, *args, **kwargs))

    def get_attr(self, name: str) -> tuple:
        return self.call(name)

    def set_attr(self, name: str, values) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError("Values must be a list or tuple with length equal to the number of environments. "
                             f"Got `{len(values)}` values for {self.num_envs} environments.")
        for i, v in enumerate(values):  # one env at a time: each its own value
            self.map_envs(_set_env_attr, name, v, indices=[i])

    def render(self):
        self._send("render", lambda w: None)
        frames = []
        self._gather(lambda w, r: frames.extend(r))
        return tuple(frames)

    @property
    def np_random_seed(self):
        return self.get_attr("np_random_seed")

    @property
    def np_random(self):
        return self.get_attr("np_random")

    def close_extras(self, timeout: float = 10.0, terminate: bool = False) -> None:
        """Close the envs in their workers and join the workers; a worker that does not exit
        within `timeout` s (or every worker, with `terminate`) is terminated."""
        pipes = [p for p in getattr(self, "_pipes", []) if p is not None and not isinstance(p, _MainBatch)]
        procs = [p for p in getattr(self, "_processes", []) if p is not None]
        local = [p for p in getattr(self, "_pipes", []) if isinstance(p, _MainBatch)]
        if not terminate:
            for pipe in pipes:
                try:
                    pipe.send(("close", None))
                except (BrokenPipeError, OSError):
                    pass
        for batch in local:  # the main process's own envs, while the workers close theirs
            if batch.envs is not None:
                batch.envs.close()
                batch.envs = None
        if not terminate:
            for pipe in pipes:
                try:
                    if pipe.poll(timeout):
                        pipe.recv()
                except (EOFError, OSError):
                    pass
        for pipe in pipes:
            pipe.close()
        for proc in procs:
            if terminate and proc.is_alive():
                proc.terminate()
            proc.join(timeout)
            if proc.is_alive():
                proc.terminate()
                proc.join()

    def __del__(self):
        if not getattr(self, "closed", True):
            try:
                self.close(terminate=True)
            except Exception:
                pass

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, num_workers={self.num_workers})"


def _tree_assign(out, value, start, stop):
    if isinstance(out, dict):
        for k in out:
            _tree_assign(out[k], value[k], start, stop)
    elif isinstance(out, tuple):
        for o, v in zip(out, value):
            _tree_assign(o, v, start, stop)
    else:
        out[start:stop] = value


def make_batched_vector_env(env_id: str, num_envs: int, num_workers: int = 2, vector_kwargs: dict | None = None,
                            **env_kwargs) -> BatchedVectorEnv:
    """`num_envs` copies of `env_id` (made with `env_kwargs`) in a `BatchedVectorEnv` of `num_workers`."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return BatchedVectorEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(num_envs)], num_workers,
                            **(vector_kwargs or {}))
