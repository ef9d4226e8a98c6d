"""Stable-Baselines3 baselines: a `Baseline` names the env (id and options), the algorithm, its
hyper-parameters and the budget; `train` runs it with a progress bar, TensorBoard logs and a
learning curve (a seeded evaluation every `eval_every` steps), then evaluates the final policy
over `eval_episodes` seeded episodes and saves it.

What is saved (``<out>/``): ``policy.safetensors`` (the weights a prediction needs: SAC's actor,
PPO's whole actor-critic; tensors only, so loading one runs no code, unlike SB3's own ``.zip``,
which unpickles), ``baseline.json`` (the env, algorithm, policy architecture, seeds, steps, wall
time and the final evaluation), ``curve.json`` and ``curve.png`` (the learning curve) and ``tb/``
(TensorBoard: ``uv run tensorboard --logdir <out>/tb``). `load_policy` rebuilds the policy from
the first two; `roboscope eval --policy <out>` evaluates it like any other policy.

The scripts in the repository's ``policies/`` folder are the baselines, one per file.
"""

from __future__ import annotations

import argparse
import json
import signal
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table

import roboscope_gym  # noqa: F401  (registers the environments)
from roboscope_gym.checkpoint import library_versions
from roboscope_gym.serialize import read_json, write_json
from roboscope_gym.tasks import REGISTRY, make_task, resolve_task_name

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecNormalize

ALGOS = ("sac", "ppo")
WEIGHTS = "policy.safetensors"
SPEC = "baseline.json"
#: evaluation seeds start here: never a training episode's seed (SB3 seeds its training env from
#: the run's seed, 0, 1, ...)
EVAL_SEED = 1_000_000
#: the env arguments a saved baseline's ``env_kwargs`` may set: its task's options and what its
#: observation and action hold. Nothing read from a folder chooses the backend (sim or the real
#: arms), the rig, the safety settings, the controller, the rates or the speed: those are the
#: caller's (`LoadedPolicy.env`'s overrides), and a spec naming one is refused with its name.
ENV_KWARGS = ("task_kwargs", "obs_type", "tools", "velocities", "cameras", "image_size", "max_episode_steps")
#: the most bytes of baseline.json (a real one has about 1 kB)
SPEC_LIMIT = 1 << 20
#: the policy network a spec may name: at most this many layers of at most this many units each
MAX_LAYERS, MAX_UNITS = 8, 4096


@dataclass(frozen=True)
class Baseline:
    """One baseline: everything that makes its run reproducible."""

    name: str
    env_id: str
    env_kwargs: dict[str, Any]
    algo: str
    steps: int
    #: SB3 hyper-parameters of the algorithm (its constructor's keywords)
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    #: the policy network (SB3's ``policy_kwargs["net_arch"]``)
    net_arch: tuple[int, ...] = (256, 256)
    #: hindsight experience replay (goal envs only)
    her: bool = False
    #: normalise observations by their running mean and variance (SB3's `VecNormalize`; the
    #: statistics are saved with the weights): positions in metres and velocities in m/s are
    #: numbers far below 1, which a network fed as they are learns slowly
    normalize: bool = False
    n_envs: int = 1
    eval_every: int = 10_000
    curve_episodes: int = 10
    eval_episodes: int = 50
    seed: int = 0
    #: what the baseline's figure is about, for its table and plot
    goal: str = ""

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {list(ALGOS)}")
        if self.her and self.algo != "sac":
            raise ValueError("HER needs an off-policy algorithm: use algo='sac'")
        if self.steps < 1 or self.eval_every < 1 or self.eval_episodes < 1 or self.curve_episodes < 1:
            raise ValueError("steps, eval_every, eval_episodes and curve_episodes must be at least 1")
        steps = self.env_kwargs.get("max_episode_steps")
        if steps is not None and not (type(steps) is int and steps >= 1):
            # gym.make reads -1 as "no TimeLimit at all": a baseline's episodes always end
            raise ValueError(f"env_kwargs max_episode_steps must be a whole number of steps >= 1, got {steps!r} (leave "
                             "it out for the task's cut-off)")

    def replace(self, **changes) -> Baseline:
        return type(self)(**{**asdict(self), **changes})


def is_goal_env(env_id: str) -> bool:
    return REGISTRY[resolve_task_name(env_id)].kind == "goal"


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """The env a baseline acts in: the goal env as it is (a Dict with the goal keys, for HER), any
    other with its state observation flattened into one Box (`envs.wrappers.make_flat`)."""
    # deferred: the envs pull in MuJoCo, Pinocchio and numba (~2 s); importing this module stays light (a
    # baseline's spec, `is_saved_baseline`, and `wilson` for the assist bench, which `roboscope --help` imports)
    from roboscope_gym.envs.wrappers import make_flat

    if is_goal_env(env_id):
        return gym.make(env_id, **env_kwargs)
    return make_flat(env_id, **env_kwargs)


def _policy_class(algo: str, goal: bool):
    if algo == "sac":
        from stable_baselines3.sac import policies as sac  # deferred: stable-baselines3 (with torch ~5 s)

        return sac.MultiInputPolicy if goal else sac.MlpPolicy
    from stable_baselines3.ppo import policies as ppo  # deferred: stable-baselines3 (with torch ~5 s)

    return ppo.MultiInputPolicy if goal else ppo.MlpPolicy


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC  # deferred: stable-baselines3 (with torch ~5 s)

    return {"sac": SAC, "ppo": PPO}[algo]


def _prediction_weights(algo: str, policy) -> dict:
    """The tensors a deterministic prediction needs (SAC: the actor, not the four critics)."""
    sd = policy.state_dict()
    keep = {k: v for k, v in sd.items() if k.startswith("actor.")} if algo == "sac" else sd
    return {k: v.detach().cpu().contiguous() for k, v in keep.items()}


def run_episodes(env: gym.Env, act: Callable[[Any], np.ndarray], episodes: int, seed: int,
                 progress: Callable[[], None] | None = None) -> list[dict]:
    """Seeded episodes (`seed`, `seed + 1`, ...) of `act`; one row per episode: seed, success,
    return, steps, time and the task's final metrics."""
    rows = []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        ret, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(act(obs))
            ret += float(r)
            steps += 1
            if term or trunc:
                break
        rows.append({"seed": seed + ep, "success": bool(info["is_success"]), "return": ret, "episode_steps": steps,
                     "time_s": float(info["time"]), **info["metrics"]})
        if progress is not None:
            progress()
    return rows


def summarise(rows: list[dict]) -> dict:
    """Success rate with its 95 % Wilson interval, and the means of the rows' numbers."""
    n = len(rows)
    k = sum(r["success"] for r in rows)
    lo, hi = wilson(k, n)
    keys = [key for key, v in rows[0].items() if key not in ("seed", "success") and isinstance(v, int | float)]
    return {"episodes": n, "successes": k, "success_rate": k / n, "success_ci95": [lo, hi],
            "mean": {key: float(np.mean([r[key] for r in rows])) for key in keys}}


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate k / n (95 % for z = 1.96)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, float(c - h)), min(1.0, float(c + h)))


OBS_NORM = "obs_norm"  # the saved statistics' tensor names: obs_norm.<key>.mean / .var ("obs" for a Box)
NORM_EPS, NORM_CLIP = 1e-8, 10.0  # VecNormalize's defaults


def _norm_tensors(venv) -> dict:
    import torch  # deferred: torch (~2 s), only to save a trained policy

    rms = venv.obs_rms if isinstance(venv.obs_rms, dict) else {"obs": venv.obs_rms}
    return {f"{OBS_NORM}.{k}.{part}": torch.as_tensor(np.asarray(getattr(r, part)), dtype=torch.float64)
            for k, r in rms.items() for part in ("mean", "var")}


def _normalizer(state: dict, space: gym.Space | None = None, file: Path | None = None
                ) -> Callable[[Any], Any] | None:
    """obs -> the normalised obs, as `VecNormalize.normalize_obs` computes it, from saved tensors.
    With `space` (the policy's observation space), each statistic must be one the space has
    (``obs`` for a Box, a key of a Dict), with both its mean and variance, of the shape of that
    part: a `ValueError` naming the tensor otherwise (`file`: the weights, for the message)."""
    keys = sorted({k.split(".")[1] for k in state if k.startswith(OBS_NORM + ".") and k.count(".") == 2})
    odd = [k for k in state if k.startswith(OBS_NORM + ".") and k.count(".") != 2]
    where = f"{file}: " if file is not None else ""
    if odd:
        raise ValueError(f"{where}observation statistics {odd[:4]} are not named {OBS_NORM}.<part>.mean / .var")
    if not keys:
        return None
    parts: dict[str, gym.Space] | None = None
    if isinstance(space, gym.spaces.Dict):
        parts = dict(space.spaces)
    elif space is not None:
        parts = {"obs": space}
    for k in keys:
        for stat in ("mean", "var"):
            name = f"{OBS_NORM}.{k}.{stat}"
            if name not in state:
                raise ValueError(f"{where}the observation statistics lack {name}")
            part = None if parts is None else parts.get(k)
            fits = parts is None or (part is not None and tuple(state[name].shape) == tuple(part.shape or ()))
            if not fits:
                want = f"shape {part.shape}" if part is not None else f"one of {sorted(parts or {})}"
                raise ValueError(f"{where}{name} of shape {tuple(state[name].shape)} does not fit the policy's "
                                 f"observation ({want})")
    stats = {k: (state[f"{OBS_NORM}.{k}.mean"].numpy(), state[f"{OBS_NORM}.{k}.var"].numpy()) for k in keys}

    def norm(x, mean, var):
        return np.clip((np.asarray(x) - mean) / np.sqrt(var + NORM_EPS), -NORM_CLIP, NORM_CLIP).astype(np.float32)

    if keys == ["obs"]:
        return lambda obs: norm(obs, *stats["obs"])
    return lambda obs: {k: norm(v, *stats[k]) if k in stats else v for k, v in obs.items()}


class LoadedPolicy:
    """A saved baseline's policy: ``act(obs)`` is SB3's deterministic prediction; `env()` makes the
    env it acts in (the baseline's, its observation flattened where SB3 saw it flattened)."""

    def __init__(self, spec: dict, policy, normalize: Callable[[Any], Any] | None = None):
        self.spec, self.policy, self._normalize = spec, policy, normalize
        self._tools: tuple[int, ...] | None = None
        self._space: gym.Space | None = None

    def env(self, **overrides) -> gym.Env:
        return make_env(self.spec["env_id"], {**self.spec["env_kwargs"], **overrides})

    def act(self, obs) -> np.ndarray:
        if self._normalize is not None:
            obs = self._normalize(obs)
        action, _ = self.policy.predict(obs, deterministic=True)
        return action

    def reset(self) -> None:  # SB3's MLP policies keep no state between steps
        pass

    @property
    def tool_ids(self) -> tuple[int, ...]:
        """The tools this policy commands (0 left, 1 right), in its action's order."""
        if self._tools is None:
            from roboscope_gym.envs.base import resolve_tools  # deferred: the envs (~2 s), as in make_env

            kw = self.spec["env_kwargs"]
            task = make_task(resolve_task_name(self.spec["env_id"]), **kw.get("task_kwargs", {}))
            self._tools = resolve_tools(kw.get("tools", "both"), task)
        return self._tools

    def observe(self, env) -> Any:
        """The observation this policy was trained on, computed from `env` (unwrapped, a
        `RoboScopeEnv` of the same task with any options: the trainee's env)."""
        from roboscope_gym.envs.goal import goal_observation  # deferred: the envs (~2 s), as in make_env

        kw = self.spec["env_kwargs"]
        agent = env.agent_pos_for(self.tool_ids, bool(kw.get("velocities", False)))
        if is_goal_env(self.spec["env_id"]):
            return goal_observation(env, agent)
        if self._space is None:
            probe = self.env()
            self._space = probe.unwrapped.observation_space
            probe.close()
        return gym.spaces.flatten(self._space, {"agent_pos": agent, "environment_state": env.environment_state()})

    def command(self, env) -> np.ndarray:
        """The policy's shared 10-number command for the state of `env` (unwrapped, the same task):
        its action for its own tools, zeros for a tool it does not command."""
        from roboscope_gym.rcm.action import ACTION_DIM, TOOL_DOF  # deferred: numba's kernels (~1 s), as in make_env

        a = np.asarray(self.act(self.observe(env)), dtype=float)
        full = np.zeros(ACTION_DIM)
        for j, k in enumerate(self.tool_ids):
            full[TOOL_DOF * k : TOOL_DOF * (k + 1)] = a[TOOL_DOF * j : TOOL_DOF * (j + 1)]
        return full


def check_spec(spec_file: Path) -> dict:
    """A saved baseline's ``baseline.json``, read (a regular file of at most `SPEC_LIMIT` bytes)
    and checked: an object with a known ``env_id``, ``algo`` one of `ALGOS`, ``net_arch`` a list
    of at most `MAX_LAYERS` layer sizes in 1..`MAX_UNITS`, ``env_kwargs`` an object of the
    arguments in `ENV_KWARGS` only. A `ValueError` names the field and what to do."""
    spec = read_json(spec_file, SPEC_LIMIT)
    if not isinstance(spec, dict):
        raise ValueError(f"{spec_file} is a JSON {type(spec).__name__}, not an object: give the baseline.json a "
                         "script in policies/ wrote")
    if not isinstance(spec.get("env_id"), str):
        raise ValueError(f"{spec_file}: 'env_id' is {spec.get('env_id')!r}, not a Gymnasium id "
                         "(e.g. RoboScope/TrajectoryTracking-v1)")
    try:
        resolve_task_name(spec["env_id"])
    except ValueError as e:
        raise ValueError(f"{spec_file}: 'env_id': {e}") from None
    if not (isinstance(spec.get("algo"), str) and spec["algo"] in ALGOS):
        raise ValueError(f"{spec_file}: unknown algorithm {spec.get('algo')!r} ('algo'); expected one of {list(ALGOS)}")
    arch = spec.get("net_arch")
    if (not isinstance(arch, list) or not 1 <= len(arch) <= MAX_LAYERS
            or not all(type(n) is int and 1 <= n <= MAX_UNITS for n in arch)):
        raise ValueError(f"{spec_file}: 'net_arch' is {str(arch)[:80]}, not a list of 1 to {MAX_LAYERS} layer sizes "
                         f"in 1..{MAX_UNITS}")
    kw = spec.get("env_kwargs", {})
    if not isinstance(kw, dict):
        raise ValueError(f"{spec_file}: 'env_kwargs' is a {type(kw).__name__}, not an object of env arguments")
    refused = sorted(str(k) for k in kw if k not in ENV_KWARGS)
    if refused:
        raise ValueError(f"{spec_file}: 'env_kwargs' sets {refused}, which a saved baseline may not choose: it may "
                         f"set only {list(ENV_KWARGS)} (its task's options and observation); the backend, the rig, "
                         "the safety settings, the controller, the rates and the speed are the caller's. Remove "
                         f"{'it' if len(refused) == 1 else 'them'} from env_kwargs")
    if not isinstance(kw.get("task_kwargs", {}), dict):
        raise ValueError(f"{spec_file}: env_kwargs 'task_kwargs' is {kw['task_kwargs']!r}, not an object of the task's "
                         "options")
    steps = kw.get("max_episode_steps")
    if steps is not None and not (type(steps) is int and steps >= 1):
        raise ValueError(f"{spec_file}: env_kwargs 'max_episode_steps' is {steps!r}, not a whole number of steps >= 1 "
                         "(leave it out for the task's cut-off)")
    if not isinstance(spec.get("normalize", False), bool):
        raise ValueError(f"{spec_file}: 'normalize' is {spec['normalize']!r}, not true or false")
    return spec


def load_policy(path: Path | str) -> LoadedPolicy:
    """The policy saved by `train` in folder `path` (``baseline.json`` + ``policy.safetensors``),
    rebuilt from its architecture; its weights are tensors only (no pickle is loaded). The spec
    is checked first (`check_spec`: it may name its task and observation, never the backend,
    the rig or the safety settings), and the weights must fit the policy exactly."""
    from safetensors.torch import load_file  # deferred: safetensors.torch imports torch (~2 s)

    path = Path(path)
    spec_file, weights = path / SPEC, path / WEIGHTS
    if not spec_file.is_file() or not weights.is_file():
        raise ValueError(f"{path} is not a saved baseline: it needs {SPEC} and {WEIGHTS} (written by the "
                         "scripts in policies/, e.g. `uv run python policies/sac_her_target_reach.py`)")
    spec = check_spec(spec_file)
    try:
        env = make_env(spec["env_id"], spec["env_kwargs"])
    except (TypeError, ValueError) as e:  # an option the task or the env refuses
        raise ValueError(f"{spec_file}: env_kwargs {json.dumps(spec['env_kwargs'])[:200]}: {e}") from None
    cls = _policy_class(spec["algo"], is_goal_env(spec["env_id"]))
    policy = cls(env.observation_space, env.action_space, lambda _: 0.0, net_arch=list(spec["net_arch"]))
    space = env.observation_space
    env.close()
    try:
        state = load_file(str(weights))
    except Exception as e:  # noqa: BLE001 - whatever safetensors raises, the file is not weights
        raise ValueError(f"{weights} is not a safetensors file ({type(e).__name__}: {e}); give the "
                         f"{WEIGHTS} that the baseline's script wrote") from None
    normalize = _normalizer(state, space, weights)
    if spec.get("normalize", False) and normalize is None:
        raise ValueError(f"{weights} has no observation statistics ({OBS_NORM}.*), which its {SPEC} says "
                         "('normalize': true) the policy was trained with")
    state = {k: v for k, v in state.items() if not k.startswith(OBS_NORM + ".")}
    unfit = f"{weights} does not fit the policy of {spec_file}: the two files are from different runs"
    try:
        missing, unexpected = policy.load_state_dict(state, strict=False)
    except RuntimeError as e:  # tensors of other shapes
        raise ValueError(f"{unfit} ({str(e).splitlines()[1].strip() if chr(10) in str(e) else e})") from None
    needed = [k for k in missing if spec["algo"] != "sac" or k.startswith("actor.")]
    if needed or unexpected:
        raise ValueError(f"{unfit} (missing {needed[:4]}, unexpected {list(unexpected)[:4]})")
    policy.set_training_mode(False)
    return LoadedPolicy(spec, policy, normalize)


def is_saved_baseline(path: Path | str) -> bool:
    p = Path(path)
    return (p / SPEC).is_file() and (p / WEIGHTS).is_file()


def train(b: Baseline, out: Path, steps: int | None = None, eval_episodes: int | None = None,
          progress: bool = True, log: Callable[[str], None] = print) -> dict:
    """Train baseline `b` (for `steps`, default its own) into folder `out`, evaluate it over
    `eval_episodes` (default its own) seeded episodes, save it, and return its record (what
    ``baseline.json`` holds). The learning curve is a deterministic evaluation over
    `curve_episodes` fixed seeds every `eval_every` steps (and at the start and the end)."""
    # deferred: torch, safetensors.torch and stable-baselines3 (~5 s in all); importing this module stays light
    import torch
    from safetensors.torch import save_file
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    steps = b.steps if steps is None else int(steps)
    eval_episodes = b.eval_episodes if eval_episodes is None else int(eval_episodes)
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out} exists and is not empty: give a new --out (nothing there is overwritten)")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # a small MLP: one thread is faster than two fighting the simulation

    goal = is_goal_env(b.env_id)
    env = make_vec_env(lambda: make_env(b.env_id, b.env_kwargs), n_envs=b.n_envs, seed=b.seed)
    normalizer: VecNormalize | None = None
    if b.normalize:
        from stable_baselines3.common.vec_env import VecNormalize  # deferred: with stable-baselines3 above

        env = normalizer = VecNormalize(env, norm_obs=True, norm_reward=False, clip_obs=NORM_CLIP, epsilon=NORM_EPS,
                                        gamma=float(b.algo_kwargs.get("gamma", 0.99)))
    kwargs = dict(b.algo_kwargs)
    if b.her:
        from stable_baselines3 import HerReplayBuffer  # deferred: with stable-baselines3 above

        kwargs.setdefault("replay_buffer_class", HerReplayBuffer)
        kwargs.setdefault("replay_buffer_kwargs", {"n_sampled_goal": 4, "goal_selection_strategy": "future"})
    model = _algo_class(b.algo)("MultiInputPolicy" if goal else "MlpPolicy", env, seed=b.seed, device="cpu",
                                tensorboard_log=str(out / "tb"), policy_kwargs={"net_arch": list(b.net_arch)},
                                verbose=0, **kwargs)
    eval_env = make_env(b.env_id, b.env_kwargs)
    curve: list[dict] = []
    t0, c0 = time.perf_counter(), time.process_time()
    eval_time = eval_cpu = 0.0  # the curve's evaluations: not training time

    def evaluate_now(n_steps: int, logger=None) -> None:
        nonlocal eval_time, eval_cpu
        t, c = time.perf_counter(), time.process_time()
        norm = normalizer.normalize_obs if normalizer is not None else (lambda o: o)
        rows = run_episodes(eval_env, lambda o: model.predict(norm(o), deterministic=True)[0], b.curve_episodes,
                            EVAL_SEED)
        s = summarise(rows)
        curve.append({"steps": n_steps, "wall_s": t - t0 - eval_time, "cpu_s": c - c0 - eval_cpu,
                      "success_rate": s["success_rate"],
                      "return": s["mean"]["return"], **{k: v for k, v in s["mean"].items() if k != "return"}})
        if logger is not None:
            logger.record("eval/success_rate", s["success_rate"])
            logger.record("eval/return", s["mean"]["return"])
        write_json(out / "curve.json", curve)
        eval_time += time.perf_counter() - t
        eval_cpu += time.process_time() - c

    class Curve(BaseCallback):
        def _on_training_start(self) -> None:
            evaluate_now(0)

        def _on_step(self) -> bool:
            if stop_asked:
                return False  # Ctrl-C or kill: SB3 ends `learn` here, between two steps
            n, k = self.num_timesteps, self.training_env.num_envs
            if n // b.eval_every > (n - k) // b.eval_every:
                evaluate_now(n, self.logger)
            return True

    stopped_early = stop_asked = False

    def _stop(signum, frame):
        # Ctrl-C and `kill` (SIGTERM; a background run ignores SIGINT) ask the training to stop at
        # its next step: an exception raised from a signal handler lands wherever the interpreter
        # is, and inside numba's or torch's C calls it comes out as a SystemError instead. A second
        # signal stops at once.
        nonlocal stop_asked
        if stop_asked:
            raise KeyboardInterrupt
        stop_asked = True

    handled = [signal.SIGTERM] + ([signal.SIGINT] if signal.getsignal(signal.SIGINT) is signal.default_int_handler
                                  else [])
    previous = {sig: signal.signal(sig, _stop) for sig in handled}
    try:
        model.learn(steps, callback=Curve(), progress_bar=progress, tb_log_name=b.name)
    except KeyboardInterrupt:  # a second Ctrl-C or kill: keep what was learned all the same
        stop_asked = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop_asked:  # keep what was learned: it is saved and evaluated as it is
        stopped_early = True
        log(f"interrupted at {model.num_timesteps} steps: saving and evaluating the policy as it is")
    if curve[-1]["steps"] != model.num_timesteps:
        evaluate_now(model.num_timesteps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tensors = _prediction_weights(b.algo, model.policy)
    if b.normalize:
        tensors |= _norm_tensors(env)
    save_file(tensors, str(out / WEIGHTS))
    env.close()

    log(f"evaluating over {eval_episodes} seeded episodes (seeds {EVAL_SEED + 10_000}..)")
    # the evaluation runs the policy as users load it (the saved weights, not the training's objects):
    # the spec is written first, since load_policy reads it; the record below replaces it
    write_json(out / SPEC, asdict(b))
    loaded = load_policy(out)
    final = summarise(run_episodes(eval_env, loaded.act, eval_episodes, EVAL_SEED + 10_000))
    eval_env.close()
    #: training time without the curve's evaluations: wall clock, and this process's CPU time (on a
    #: shared machine the wall clock says more about the neighbours than about the run)
    record = {**asdict(b), "steps": model.num_timesteps, "train_wall_s": wall - eval_time,
              "train_cpu_s": cpu - eval_cpu, "steps_asked": steps, "stopped_early": stopped_early,
              "wall_s_with_curve": wall, "eval_seed": EVAL_SEED + 10_000, "evaluation": final,
              "torch_threads": torch.get_num_threads(),
              #: the libraries that made it (`checkpoint.library_versions`): what reproduces its figures
              "versions": library_versions()}
    write_json(out / SPEC, record)
    plot_curve(curve, out / "curve.png", f"{b.name}: {b.algo.upper()}{' + HER' if b.her else ''} on {b.env_id}",
               goal=b.goal)
    return record


#: task figures a learning curve shows beside the success rate: name -> (axis label, success threshold, m)
CURVE_METRICS = {"tracking_rmse_m": ("mean path RMSE (mm)", 0.0015)}


def plot_curve(curve: list[dict], path: Path, title: str, goal: str = "", metric: str | None = None) -> None:
    """The learning curve as a PNG: success rate (and the mean return) against training steps."""
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    steps = [p["steps"] for p in curve]
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=110)
    ax.plot(steps, [100 * p["success_rate"] for p in curve], "o-", color="tab:blue", label="success rate")
    ax.set_xlabel("training steps")
    ax.set_ylabel("success (%)", color="tab:blue")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    metric = metric or next((k for k in CURVE_METRICS if k in curve[0]), None)
    if metric is None:
        ax2.plot(steps, [p["return"] for p in curve], "s--", color="tab:orange", ms=3, label="mean return")
        ax2.set_ylabel("mean return", color="tab:orange")
    else:  # the task's own figure, in mm, with its success threshold
        label, threshold = CURVE_METRICS[metric]
        ax2.semilogy(steps, [1000 * p[metric] for p in curve], "s--", color="tab:orange", ms=3)
        ax2.axhline(1000 * threshold, color="tab:red", lw=0.8, ls=":")
        ax2.text(steps[-1], 1000 * threshold, " success threshold", color="tab:red", fontsize=7, va="bottom",
                 ha="right")
        ax2.set_ylim(bottom=500 * threshold)
        ax2.set_ylabel(label, color="tab:orange")
    ax.set_title(title + (f"\n{goal}" if goal else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(b: Baseline, argv: list[str] | None = None) -> dict:
    """The command line of a baseline script: ``--steps``, ``--out``, ``--eval-episodes``."""
    p = argparse.ArgumentParser(description=f"Train and evaluate the {b.name} baseline ({b.algo.upper()}"
                                            f"{' + HER' if b.her else ''} on {b.env_id}). {b.goal}")
    p.add_argument("--steps", type=int, default=b.steps, help=f"training steps (default {b.steps})")
    p.add_argument("--out", type=Path, default=Path("outputs") / b.name, help="a new folder for the run")
    p.add_argument("--eval-episodes", type=int, default=b.eval_episodes, help="seeded evaluation episodes")
    p.add_argument("--eval-every", type=int, default=b.eval_every, help="steps between the curve's points")
    p.add_argument("--curve-episodes", type=int, default=b.curve_episodes, help="episodes per curve point")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (logs, CI)")
    a = p.parse_args(argv)
    console = Console()
    try:
        b = b.replace(eval_every=a.eval_every, curve_episodes=a.curve_episodes)
        rec = train(b, a.out, steps=a.steps, eval_episodes=a.eval_episodes, progress=not a.no_progress,
                    log=console.print)
    except ValueError as e:
        console.print(f"[red]error:[/red] {e}")
        raise SystemExit(2) from None
    ev = rec["evaluation"]
    t = Table(title=f"{b.name}: {rec['steps']} steps, {rec['train_wall_s'] / 60:.1f} min of training "
                    f"({rec['train_cpu_s'] / 60:.1f} min of CPU)")
    t.add_column("metric")
    t.add_column("value", justify="right")
    lo, hi = ev["success_ci95"]
    t.add_row("success rate", f"{ev['success_rate']:.1%} ({ev['successes']}/{ev['episodes']}; 95 % CI "
                              f"{lo:.0%}-{hi:.0%})")
    for k, v in ev["mean"].items():
        t.add_row(f"mean {k}", f"{v:.4g}")
    console.print(t)
    console.print(f"wrote {a.out}/ ({WEIGHTS}, {SPEC}, curve.png, tb/)")
    return rec
