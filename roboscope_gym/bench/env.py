"""Environment speed: steps per second with state observations, with the endoscope camera, and in
an asynchronous vector env of 2 workers; and what a step is made of (physics, control, rendering,
the rest: Python). Single envs run their task's scripted expert (its own time is excluded); the
vector env runs keyboard-like commands. One run; compare figures from the same run only.
The scaling rounds (`_scaling`): 8 envs in one process against the same envs in 2 worker
processes of 1 env (AsyncVectorEnv) and of 4 envs (`envs.vector.BatchedVectorEnv`).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

import roboscope_gym  # noqa: F401  (registers the environments)
from roboscope_gym.bench.provenance import stamp
from roboscope_gym.bench.rcm import teleop_actions
from roboscope_gym.config import DEFAULT
from roboscope_gym.envs import ENV_IDS
from roboscope_gym.envs.vector import DEFAULT_SPIN_S, BatchedVectorEnv, SpinWorker
from roboscope_gym.serialize import write_json
from roboscope_gym.teleop.devices.policy import expert_device

if TYPE_CHECKING:
    from roboscope_gym.envs.base import RoboScopeEnv

# matplotlib is imported where the plot is drawn: a run that writes no plot needs none

PIXELS: dict[str, Any] = {"obs_type": "pixels_agent_pos", "cameras": ("endoscope",), "image_size": (240, 320)}


def _actions(n: int) -> np.ndarray:
    # keyboard-like commands at the env rate, like a trainee's (see bench.rcm.teleop_actions)
    rate = DEFAULT.control.env_rate_hz
    return teleop_actions(n / rate + 1.0, rate, seed=2)[:n].astype(np.float32)


def _driver(env, actions: str):
    """(policy(obs) -> action, restart()) for `env`: its task's scripted expert, or seeded uniform
    random actions (``"random"``)."""
    if actions == "expert":
        agent = expert_device(env.unwrapped)
        return agent.policy, agent.reset
    if actions == "random":
        rng = np.random.default_rng(3)
        shape = env.action_space.shape
        return (lambda _obs: rng.uniform(-1.0, 1.0, shape).astype(np.float32)), (lambda: None)
    raise ValueError(f"actions must be 'expert' or 'random', got {actions!r}")


def _single(env_id: str, steps: int, actions: str = "expert", **kwargs) -> dict:
    """Steps/s of one env driven by its task's scripted expert (realistic motion: no flailing into
    the guard's limits) or by uniform random actions (``actions="random"``, seeded: the guard's
    limits and the contacts), episodes restarted as they end; the expert's own time is excluded.

    The physics is MuJoCo's `mj_step` timed in place (the backend's `physics_step`): the same
    model, states and contacts as the env's own, so ``physics_ratio`` (a step's time over the
    physics inside it) is what the rest of a step costs, in units of its physics. It is the median
    of the ratios of 100-step chunks (their 10th and 90th percentiles beside it), which this
    machine's drifting speed moves far less than it moves steps/s."""
    env = gym.make(env_id, **kwargs)
    u = cast("RoboScopeEnv", env.unwrapped)
    policy, restart = _driver(env, actions)
    obs, _ = env.reset(seed=0)
    restart()
    for _ in range(50):  # warm up: kernels compiled, renderer made
        obs, *_ = env.step(policy(obs))
    obs, _ = env.reset(seed=0)
    restart()
    timers = {"physics": 0.0, "control": 0.0, "observation": 0.0}

    def timed(fn, acc):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            timers[acc] += time.perf_counter() - t0
            return out
        return wrapper

    twin, system = u.twin, u.runtime.system
    physics, tick, obs_fn = twin.physics_step, system.tick, u.observation
    # the timers wrap the bound methods for the run (and are taken off after it)
    twin.physics_step, system.tick, u.observation = (  # type: ignore[method-assign]
        timed(physics, "physics"), timed(tick, "control"), timed(obs_fn, "observation"))
    t_policy = 0.0
    chunk, chunk_rates, chunk_ratios, c_policy, c_phys = 100, [], [], 0.0, 0.0
    t0 = c0 = time.perf_counter()
    for i in range(steps):
        s0 = time.perf_counter()
        a = policy(obs)
        dt_policy = time.perf_counter() - s0
        t_policy += dt_policy
        c_policy += dt_policy
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()
            restart()
        if (i + 1) % chunk == 0:
            now = time.perf_counter()
            chunk_rates.append(chunk / (now - c0 - c_policy))
            chunk_ratios.append((now - c0 - c_policy) / (timers["physics"] - c_phys))
            c0, c_policy, c_phys = now, 0.0, timers["physics"]
    total = time.perf_counter() - t0 - t_policy
    twin.physics_step, system.tick, u.observation = physics, tick, obs_fn  # type: ignore[method-assign]
    env.close()
    phys, ctl, ren = timers["physics"], timers["control"], timers["observation"]
    return {
        "env": env_id, "kwargs": {k: str(v) for k, v in kwargs.items()}, "actions": actions, "steps": steps,
        "policy_ms_per_step": 1e3 * t_policy / steps,
        # median over 100-step chunks (this machine's speed drifts); the mean rate beside it
        "steps_per_s": float(np.median(chunk_rates)),
        "mean_steps_per_s": steps / total,
        "physics_ratio": float(np.median(chunk_ratios)),
        "physics_ratio_p10_p90": [float(np.percentile(chunk_ratios, 10)), float(np.percentile(chunk_ratios, 90))],
        # physics: mj_step alone; control: `RCMSystem.tick` (targets, controllers, command guard);
        # observation: the env's observation (and cameras); the rest: everything else (the
        # measured guard, the servo ramp, contact forces, the task's update, Gymnasium's wrappers)
        "per_step_ms": {"total": 1e3 * total / steps, "physics": 1e3 * phys / steps, "control": 1e3 * ctl / steps,
                        "observation": 1e3 * ren / steps, "python_rest": 1e3 * (total - phys - ctl - ren) / steps},
    }


#: the parts of a control tick `tick_budget` times, in the order of the command path
TICK_PARTS = ("action check + targets", "controllers", "command guard", "servo ramp", "physics", "state + forces",
              "measured guard", "task, reward, observation", "the rest")


def tick_budget(env_id: str = "RoboScope/PegTransfer-v1", steps: int = 600, actions: str = "random") -> dict:
    """What a control tick costs, part by part, in us per tick and as multiples of its physics:
    the env's own methods timed in place (each part's time less the parts inside it) while it runs
    `steps` steps of seeded uniform random actions (or its expert: ``actions="expert"``). The
    timers add about 0.3 us a part to every tick, so the parts sum to a little more than the
    untimed step (`_single`); "the rest" is the step's time outside every part (the Python of the
    command path between them, Gymnasium's wrappers)."""
    env = gym.make(env_id)
    u = cast("RoboScopeEnv", env.unwrapped)
    s = u.runtime.system
    policy, restart = _driver(env, actions)
    acc = dict.fromkeys(TICK_PARTS[:-1], 0.0)
    stack: list[float] = []  # the time of the parts running inside the one being timed

    def timed(obj, name: str, part: str) -> None:
        fn = getattr(obj, name)

        def wrapper(*a, **k):
            stack.append(0.0)
            t0 = time.perf_counter()
            out = fn(*a, **k)
            dt = time.perf_counter() - t0
            inner = stack.pop()
            acc[part] += dt - inner
            if stack:
                stack[-1] += dt
            return out
        setattr(obj, name, wrapper)

    obs, _ = env.reset(seed=0)
    restart()
    for _ in range(50):
        obs, *_ = env.step(policy(obs))
    for tgt in s.targets:
        timed(tgt, "apply", "action check + targets")
    timed(s, "_limit_roll", "action check + targets")
    for c in s.controllers:
        timed(c, "step", "controllers")
    if s.guard is not None:
        timed(s.guard, "check", "command guard")
        timed(s.measured, "check", "measured guard")
    timed(u.twin, "send", "servo ramp")
    timed(u.twin, "physics_step", "physics")
    timed(u.twin, "read", "state + forces")
    timed(u, "step_result", "task, reward, observation")
    obs, _ = env.reset(seed=0)
    restart()
    ticks0, total = u.runtime.ticks, 0.0
    done_ticks = 0
    for _ in range(steps):
        a = policy(obs)
        t0 = time.perf_counter()
        obs, _, term, trunc, _ = env.step(a)
        total += time.perf_counter() - t0
        done_ticks += u.runtime.ticks - ticks0
        if term or trunc:
            obs, _ = env.reset()
            restart()
        ticks0 = u.runtime.ticks
    env.close()
    us = {k: 1e6 * v / done_ticks for k, v in acc.items()}
    us["the rest"] = 1e6 * total / done_ticks - sum(us.values())
    phys = us["physics"]
    return {"env": env_id, "actions": actions, "steps": steps, "ticks": done_ticks,
            "tick_us": 1e6 * total / done_ticks, "parts_us": us,
            "parts_x_physics": {k: v / phys for k, v in us.items()}}


def budget_table(b: dict) -> Table:
    """`tick_budget`'s parts as a table (us a tick, x physics)."""
    table = Table(title=f"A control tick of {b['env'].split('/')[1]} ({b['actions']} actions), part by part",
                  box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for col in ("part", "us a tick", "x physics"):
        table.add_column(col, justify="left" if col == "part" else "right", no_wrap=True)
    for k in TICK_PARTS:
        table.add_row(k, f"{b['parts_us'][k]:.1f}", f"{b['parts_x_physics'][k]:.2f}")
    table.add_row("whole tick", f"{b['tick_us']:.1f}", f"{b['tick_us'] / b['parts_us']['physics']:.2f}")
    return table


class _StepClock(gym.Wrapper):
    """Records when each `step` (or autoreset) of the wrapped env starts and ends (perf_counter: one clock for
    all processes), so the vector bench can split a vector step into the workers' steps and the
    exchange around them."""

    def __init__(self, env):
        super().__init__(env)
        self.log: list[tuple[float, float]] = []

    def step(self, action):
        t0 = time.perf_counter()
        out = self.env.step(action)
        self.log.append((t0, time.perf_counter()))
        return out

    def reset(self, **kwargs):  # an autoreset takes a vector step's place: log it as that step
        t0 = time.perf_counter()
        out = self.env.reset(**kwargs)
        self.log.append((t0, time.perf_counter()))
        return out

    def take_log(self) -> list[tuple[float, float]]:
        log, self.log = self.log, []
        return log


def _clocked(env_id: str, kwargs: dict):
    return lambda: _StepClock(gym.make(env_id, **kwargs))


def _vector(env_id: str, steps: int, workers: int = 2, rounds: int = 5, spin_s: float = 0.0, **kwargs) -> dict:
    """Async vector env of `workers` against one process, on the same keyboard-like commands,
    in alternating rounds: this machine's speed drifts by tens of percent within a minute, so the
    speed-up quoted is the median of the per-round ratios, each from back-to-back timings.
    Also: what a vector step is made of (the slower worker's env step, the wait for the other one,
    and the exchange: sending actions, waking workers, returning observations and infos).
    `spin_s` > 0: the workers wait awake that long (`envs.vector.SpinWorker`)."""
    acts = _actions(steps)
    envs = gym.vector.AsyncVectorEnv([_clocked(env_id, kwargs) for _ in range(workers)],
                                     worker=SpinWorker(spin_s) if spin_s else None)
    one = gym.make(env_id, **kwargs)
    envs.reset(seed=0)
    one.reset(seed=0)
    for a in acts[:20]:
        envs.step(np.stack([a] * workers))
        one.step(a)
    envs.call("take_log")
    ratios, vec_rates, one_rates, calls = [], [], [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for a in acts:
            _, _, term, trunc, _ = one.step(a)
            if term or trunc:
                one.reset()
        one_rate = steps / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        for a in acts:
            s0 = time.perf_counter()
            envs.step(np.stack([a] * workers))  # sub-envs reset themselves (autoreset)
            calls.append((s0, time.perf_counter()))
        vec_rate = steps * workers / (time.perf_counter() - t0)
        one_rates.append(one_rate)
        vec_rates.append(vec_rate)
        ratios.append(vec_rate / one_rate)
    logs = [np.array(w) for w in envs.call("take_log")]
    envs.close()
    one.close()
    n = len(calls)
    if any(len(w) != n for w in logs):
        raise RuntimeError(f"the workers logged {[len(w) for w in logs]} steps for {n} vector steps")
    calls_a = np.array(calls)
    start = np.stack([w[:n, 0] for w in logs])
    end = np.stack([w[:n, 1] for w in logs])

    def med(x) -> float:
        return float(1e3 * np.median(x))

    vstep = calls_a[:, 1] - calls_a[:, 0]
    slower = (end - start).max(axis=0)
    parts = {
        "vector_step": med(vstep),
        "slower_worker_step": med(slower),
        "faster_worker_idle": med(np.abs(end[0] - end[1]) if workers == 2 else np.zeros(n)),
        "exchange": med(vstep - slower),
    }
    return {"env": env_id, "kwargs": {k: str(v) for k, v in kwargs.items()}, "workers": workers, "spin_s": spin_s,
            "rounds": rounds,
            "steps_per_round": steps * workers, "steps_per_s": float(np.median(vec_rates)),
            "one_process_steps_per_s": float(np.median(one_rates)),
            "speedup_vs_one_process": float(np.median(ratios)), "speedup_per_round": [round(r, 3) for r in ratios],
            "vector_step_ms": parts}


SCALING_CONFIGS = (
    # (name, label, workers, envs per worker)
    ("one_process", "one process, 8 envs (SyncVectorEnv)", 1, 8),
    ("async_2x1", "2 workers x 1 env (AsyncVectorEnv, spinning workers)", 2, 1),
    ("batched_2x4", "2 workers x 4 envs (BatchedVectorEnv)", 2, 4),
    ("batched_main_2x4", "main + 1 worker x 4 envs (BatchedVectorEnv, step_in_main)", 2, 4),
    # the ceiling of the moment: the 2 x 4 workers step their envs with no exchange at all
    ("free_2x4", "2 workers x 4 envs, no exchange (the ceiling)", 2, 4),
)


_SHORT = {"one_process": "one process\n8 envs", "async_2x1": "2 workers\nx 1 env", "batched_2x4": "2 workers\nx 4 envs",
          "batched_main_2x4": "main + 1 worker\nx 4 envs", "free_2x4": "no exchange\n(ceiling)"}


def _free_run(env, actions) -> int:
    """Step one env through `actions` with no vector env around it (resetting it as episodes end)."""
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions)


def _scaling(env_id: str, steps: int, rounds: int = 15, **kwargs) -> dict:
    """Env steps/s of the same env in one process (8 envs in a SyncVectorEnv), in 2 workers of one
    env each (AsyncVectorEnv with `SpinWorker`s), in 2 workers of 4 envs each (`BatchedVectorEnv`)
    and in the main process and 1 worker of 4 envs each (`BatchedVectorEnv(step_in_main=True)`), on
    the same keyboard-like commands, in alternating rounds (the order rotates from round to round):
    each round times `steps` env steps a configuration (`steps` / 8 vector steps of 8 envs,
    `steps` / 2 of 2). This machine's speed drifts and other
    processes share its cores, so each configuration's ratio to one process is taken in every
    round, and the medians and spread (min, max) of the per-round figures are quoted; short rounds,
    many of them, so that the timings compared are seconds apart. The last configuration is the
    ceiling of the moment: the same 2 workers stepping their envs with no exchange (one message a
    round), what the cores allow while other processes run."""
    fns = _fns(env_id, kwargs)
    envs = {
        "one_process": gym.vector.SyncVectorEnv([fns] * 8),
        "async_2x1": gym.vector.AsyncVectorEnv([fns] * 2, worker=SpinWorker(DEFAULT_SPIN_S)),
        "batched_2x4": BatchedVectorEnv([fns] * 8, num_workers=2),
        "batched_main_2x4": BatchedVectorEnv([fns] * 8, num_workers=2, step_in_main=True),
    }
    acts = _actions(steps // 2 + 20)
    batches = {name: [np.stack([a] * e.num_envs) for a in acts] for name, e in envs.items()}
    for name, e in envs.items():
        e.reset(seed=0)
        for a in batches[name][:20]:  # warm up: renderers made, caches filled
            e.step(a)
    rates: dict[str, list[float]] = {name: [] for name, *_ in SCALING_CONFIGS}
    load = [os.getloadavg()[0]]
    for r in range(rounds):
        names = list(rates)
        names = names[r % len(names):] + names[:r % len(names)]
        for name in names:
            if name == "free_2x4":  # each worker steps its 4 envs one after the other, one message a round
                batched = cast(BatchedVectorEnv, envs["batched_2x4"])
                t0 = time.perf_counter()
                done = sum(batched.map_envs(_free_run, acts[20:20 + steps // 8]))
                rates[name].append(done / (time.perf_counter() - t0))
                continue
            e = envs[name]
            todo = batches[name][20:20 + steps // e.num_envs]  # sub-envs reset themselves (autoreset)
            t0 = time.perf_counter()
            for a in todo:
                e.step(a)
            rates[name].append(len(todo) * e.num_envs / (time.perf_counter() - t0))
    load.append(os.getloadavg()[0])
    for e in envs.values():
        e.close()
    one = np.array(rates["one_process"])
    out: dict[str, Any] = {"env": env_id, "kwargs": {k: str(v) for k, v in kwargs.items()}, "rounds": rounds,
           "env_steps_per_round": steps, "load_average_1min": [round(x, 2) for x in load], "configs": {}}
    for name, label, workers, per in SCALING_CONFIGS:
        x = np.array(rates[name])
        ratio = x / one
        out["configs"][name] = {
            "label": label, "workers": workers, "envs_per_worker": per,
            "steps_per_s": float(np.median(x)), "steps_per_s_min": float(x.min()), "steps_per_s_max": float(x.max()),
            "steps_per_s_per_round": [round(float(v), 1) for v in x],
            "ratio_vs_one_process": float(np.median(ratio)), "ratio_min": float(ratio.min()),
            "ratio_max": float(ratio.max()), "ratio_per_round": [round(float(v), 3) for v in ratio],
            # how much of what the cores allowed in the same round it got (1: all of it)
            "ratio_vs_ceiling": float(np.median(x / np.array(rates["free_2x4"]))),
        }
    return out


def _fns(env_id: str, kwargs: dict):
    return lambda: gym.make(env_id, **kwargs)


def scaling_plot(results: list[dict], path: Path) -> Path:
    """Bars of env steps/s (median of the rounds, whiskers min to max) for each configuration,
    state and endoscope side by side, each bar labelled with its ratio to one process."""
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 4.5), squeeze=False)
    for ax, res in zip(axes[0], results, strict=True):
        cfgs = [res["configs"][name] for name, *_ in SCALING_CONFIGS]
        med = np.array([c["steps_per_s"] for c in cfgs])
        err = np.array([[m - c["steps_per_s_min"], c["steps_per_s_max"] - m] for m, c in zip(med, cfgs, strict=True)]).T
        bars = ax.bar(range(len(cfgs)), med, yerr=err, capsize=6,
                      color=["0.6", "tab:blue", "tab:orange", "tab:green", "0.85"][:len(cfgs)])
        for b, c in zip(bars, cfgs, strict=True):
            ax.text(b.get_x() + b.get_width() / 2, 0.03 * med.max(),
                    f"{c['ratio_vs_one_process']:.2f} x\n({c['ratio_min']:.2f}-\n{c['ratio_max']:.2f})",
                    ha="center", va="bottom", fontsize=8, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.set_xticks(range(len(cfgs)), [_SHORT[name] for name, *_ in SCALING_CONFIGS])
        obs = "state" if res["kwargs"].get("obs_type", "state") == "state" else "endoscope 240 x 320"
        load = res["load_average_1min"]
        ax.set_title(f"{res['env'].split('/')[1]}, {obs} (load average {load[0]:.1f} -> {load[1]:.1f})", fontsize=10)
        ax.tick_params(axis="x", labelsize=8)
        ax.set_ylabel("env steps/s (median of rounds, min-max)")
    fig.suptitle(f"Vector envs on this machine ({results[0]['rounds']} alternating rounds; x: ratio to one process)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _idle_penalty(env_id: str, steps: int = 300, gap_s: float = 0.0005, rounds: int = 4) -> dict:
    """One process, stepping with and without a sleep of `gap_s` between steps (a vector worker
    sleeps that long each step while the exchange runs): the step's own time, medians, and the ratio
    slept / not slept (median of alternating rounds). On this VM a step after a sleep is markedly
    slower: an idle CPU comes back slow."""
    env = gym.make(env_id)
    env.reset(seed=0)
    acts = _actions(steps)
    for a in acts[:30]:
        env.step(a)

    def run(gap: float) -> float:
        ts = []
        for a in acts:
            if gap:
                time.sleep(gap)
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(a)
            ts.append(time.perf_counter() - t0)
            if term or trunc:
                env.reset()
        return float(np.median(ts))

    awake, slept = [], []
    for _ in range(rounds):
        awake.append(run(0.0))
        slept.append(run(gap_s))
    env.close()
    return {"env": env_id, "gap_ms": 1e3 * gap_s, "step_ms_awake": 1e3 * float(np.median(awake)),
            "step_ms_after_sleep": 1e3 * float(np.median(slept)),
            "ratio": float(np.median(np.array(slept) / np.array(awake)))}


def env_table(rows: list[dict]) -> Table:
    """The single-env figures as a table that fits an 80-column terminal (ms per step; x phys: a
    step's time over the physics inside it)."""
    c = DEFAULT.control
    table = Table(title=f"Env steps/s ({c.env_rate_hz:.0f} Hz, {c.ticks_per_step} ticks a step); parts in ms per step",
                  caption="endo: the 240 x 320 endoscope; act: expert or random actions; x phys: step / physics; "
                  "phys: mj_step; ctrl: RCM ticks",
                  box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for col in ("env", "obs", "act", "steps/s", "x phys", "phys", "ctrl", "render", "rest"):
        left = col in ("env", "obs", "act")
        table.add_column(col, justify="left" if left else "right", no_wrap=True, min_width=18 if col == "env" else None)
    for r in rows:
        p = r["per_step_ms"]
        obs = "state" if r["kwargs"].get("obs_type", "state") == "state" else "endo"  # the 240 x 320 endoscope
        act = {"expert": "exp", "random": "rand"}[r.get("actions", "expert")]
        table.add_row(r["env"].split("/")[1].removesuffix("-v0"), obs, act, f"{r['steps_per_s']:.0f}",
                      f"{r['physics_ratio']:.2f}", f"{p['physics']:.2f}", f"{p['control']:.2f}",
                      f"{p['observation']:.2f}", f"{p['python_rest']:.2f}")
    return table


def run_all(out_dir: Path, env_ids: list[str] | None = None, steps: int = 1500, console=None) -> dict:
    console = console or Console()
    env_ids = env_ids or [i for i in ENV_IDS if not i.endswith("Goal-v1")]
    rows = []
    with console.status("timing environments") as status:
        for env_id in env_ids:
            for actions in ("expert", "random"):
                status.update(f"{env_id}: state, {actions} actions")
                rows.append(_single(env_id, steps, actions))
        main = env_ids[0]
        status.update(f"{main}: endoscope 240 x 320")
        rows.append(_single(main, steps // 2, **PIXELS))
        vecs = []
        for spin in (0.0, DEFAULT_SPIN_S):
            worker = f"{'spinning' if spin else 'default'} workers"
            status.update(f"{main}: async vector env, 2 {worker}, state")
            vecs.append(_vector(main, max(100, steps // 5), rounds=9, spin_s=spin))
            status.update(f"{main}: async vector env, 2 {worker}, endoscope 240 x 320")
            vecs.append(_vector(main, max(50, steps // 15), rounds=9, spin_s=spin, **PIXELS))
        scaling = []
        for kw, label, n in (({}, "state", steps // 3), (PIXELS, "endoscope 240 x 320", steps // 9)):
            status.update(f"{main}: one process / 2 x 1 / 2 x 4 envs, {label}")
            scaling.append(_scaling(main, max(80, n - n % 8), **kw))
        status.update(f"{main}: a step after a 0.5 ms sleep")
        idle = _idle_penalty(main, max(100, steps // 5))
        budgets = []
        for actions in ("random", "expert"):
            status.update(f"PegTransfer: a control tick part by part, {actions} actions")
            budgets.append(tick_budget("RoboScope/PegTransfer-v1", max(100, steps // 2), actions))
    console.print(env_table(rows))
    for b in budgets:
        console.print(budget_table(b))
    for vec in vecs:
        p = vec["vector_step_ms"]
        worker = f"spinning {1e3 * vec['spin_s']:.0f} ms" if vec["spin_s"] else "default"
        console.print(f"async vector env, 2 workers ({worker}), {main.split('/')[1]} "
                      f"{vec['kwargs'].get('obs_type', 'state')}: "
                      f"{vec['steps_per_s']:.0f} steps/s = {vec['speedup_vs_one_process']:.2f} x one process (median "
                      f"of {vec['rounds']} alternating rounds: "
                      f"{', '.join(f'{r:.2f}' for r in vec['speedup_per_round'])}); "
                      f"a vector step {p['vector_step']:.2f} ms = slower worker's step {p['slower_worker_step']:.2f} + "
                      f"exchange {p['exchange']:.2f} (the faster worker idles {p['faster_worker_idle']:.2f})")
    console.print(f"one process, {main.split('/')[1]}: a step takes {idle['step_ms_awake']:.2f} ms back to back and "
                  f"{idle['step_ms_after_sleep']:.2f} ms after a {idle['gap_ms']:.1f} ms sleep ({idle['ratio']:.2f} "
                  "x): what a vector worker pays for waiting on the exchange")
    for sc in scaling:
        obs = sc["kwargs"].get("obs_type", "state")
        parts = [f"{c['label']}: {c['steps_per_s']:.0f} env steps/s "
                 f"({c['steps_per_s_min']:.0f}-{c['steps_per_s_max']:.0f})"
                 + ("" if name == "one_process" else f" = {c['ratio_vs_one_process']:.2f} x one process "
                    f"({c['ratio_min']:.2f}-{c['ratio_max']:.2f})")
                 for name, c in sc["configs"].items()]
        console.print(f"{main.split('/')[1]} {obs}, medians of {sc['rounds']} alternating rounds (min-max; load "
                      "average "
                      f"{sc['load_average_1min'][0]:.2f} -> {sc['load_average_1min'][1]:.2f}): " + "; ".join(parts))
    plot = scaling_plot(scaling, out_dir / "env_bench_scaling.png")
    console.print(f"wrote {plot}")
    result = {"single": rows, "vector": vecs, "scaling": scaling, "idle_penalty": idle, "tick_budget": budgets}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "env_bench.json", stamp(result))
    console.print(f"wrote {out_dir / 'env_bench.json'}")
    return result
