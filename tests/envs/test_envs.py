"""The Gymnasium layer: registration, spaces, checkers, determinism, vector envs, bad input."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roboscope_gym  # noqa: F401  (registers the environments)
from roboscope_gym.tasks import make_expert
from roboscope_gym.envs import ENV_IDS
from roboscope_gym.envs.wrappers import make_flat
from roboscope_gym.rcm.action import ActionError

STATE_IDS = [i for i in ENV_IDS if not i.endswith("Goal-v1")]


def test_every_task_is_registered_with_a_time_limit_at_its_cut_off():
    from roboscope_gym.tasks import REGISTRY, task_class

    assert set(ENV_IDS) == {e.gym_id for e in REGISTRY.values()}
    for name, entry in REGISTRY.items():
        env = gym.make(entry.gym_id)
        steps = task_class(name).cutoff_time * 25  # the default 25 Hz step
        # the registry shows the limit (tools that read gym.spec used to see None) ...
        assert gym.spec(entry.gym_id).max_episode_steps == steps
        assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == steps
        # ... and the made env has that one TimeLimit, not a second one of the entry point's
        limits, e = [], env
        while isinstance(e, gym.Wrapper):
            if isinstance(e, gym.wrappers.TimeLimit):
                limits.append(e._max_episode_steps)
            e = e.env
        assert limits == [steps], (entry.gym_id, limits)
        env.close()


def test_max_episode_steps_given_to_gym_make_replaces_the_registered_limit():
    """Longer than the cut-off too (the entry point's own TimeLimit used to cut at the cut-off
    anyway), and -1 leaves the TimeLimit off, as Gymnasium documents."""
    from roboscope_gym.tasks import task_spec

    spec = task_spec("target_reach")
    assert spec.cutoff_time == 10.0
    for steps in (3, 260):
        env = gym.make(spec.gym_id, max_episode_steps=steps)
        env.reset(seed=0)
        n, trunc = 0, False
        while not trunc:
            *_, term, trunc, _ = env.step(np.zeros(10, np.float32))
            n += 1
            assert not term
        assert n == steps
        env.close()
    free = gym.make(spec.gym_id, max_episode_steps=-1)
    assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(free))
    free.close()


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


def test_a_task_class_whose_cut_off_is_not_its_specs_is_refused(monkeypatch):
    from roboscope_gym.tasks import task_class

    cls = task_class("target_reach")
    monkeypatch.setattr(cls, "cutoff_time", 12.0)
    with pytest.raises(ValueError, match=r"cutoff_time is 12.0 s; its spec's cutoff_time .* is 10.0 s"):
        task_class("target_reach")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id, monkeypatch):
    # with its render check: rgb_array here, and each of metadata's render modes on a fresh env
    # ("human" without a display: a warning and no window, see the next test)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make(env_id, render_mode="rgb_array", image_size=(48, 64))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "render_mode='human' opens MuJoCo's viewer")
        check_env(env.unwrapped)
    u = env.unwrapped
    assert u.metadata["render_fps"] == 25
    assert isinstance(u.task_description, str) and u.task_description
    assert u.model.nq > 0 and u.data.qpos.shape == (u.model.nq,)
    env.close()


def test_human_render_without_a_display_warns_instead_of_ending_the_process(monkeypatch):
    # MuJoCo's viewer exits the whole process when GLFW finds no display
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make("RoboScope/TargetTouch-v1", render_mode="human")
    env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="needs a display"):
        assert env.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once, not every frame
        env.step(np.zeros(10, np.float32))
        assert env.render() is None
    env.close()


@pytest.mark.parametrize("env_id", STATE_IDS)
def test_sb3_check_env_on_the_flat_view(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    sb3_check(make_flat(env_id), warn=True)


@pytest.mark.train
def test_goal_env_works_with_her(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))  # SB3's logger folder, else a new one in /tmp per run
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("RoboScope/TargetTouchGoal-v1")
    sb3_check(env.unwrapped, warn=True)  # Gymnasium 1.x wrappers do not forward compute_reward to the checker
    obs, _ = env.reset(seed=0)
    # vectorised compute_reward, as HER calls it
    a = np.stack([obs["achieved_goal"]] * 5)
    d = np.stack([obs["desired_goal"]] * 5)
    d[0] = a[0]
    r = env.unwrapped.compute_reward(a, d, [{}] * 5)
    assert r.shape == (5,) and r[0] == 0.0 and (r[1:] == -1.0).all()
    short = gym.make("RoboScope/TargetTouchGoal-v1", max_episode_steps=10)
    model = SAC("MultiInputPolicy", short, replay_buffer_class=HerReplayBuffer, learning_starts=25,
                replay_buffer_kwargs={"n_sampled_goal": 2}, batch_size=8, train_freq=1, verbose=0)
    model.learn(40)  # trains: HER relabels goals with the env's compute_reward


def test_seeded_resets_and_steps_are_deterministic():
    def rollout(seed):
        env = gym.make("RoboScope/TargetTouch-v1")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        out = [np.concatenate([obs["agent_pos"], obs["environment_state"]])]
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-1, 1, 10).astype(np.float32))
            out.append(np.concatenate([obs["agent_pos"], obs["environment_state"]]))
        return np.array(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], c[0])  # a different seed places different targets


def test_vector_envs_run():
    for vec in (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv):
        envs = vec([lambda: gym.make("RoboScope/TrajectoryTracking-v1") for _ in range(2)])
        obs, _ = envs.reset(seed=0)
        assert obs["agent_pos"].shape == (2, 14)
        for _ in range(3):
            obs, r, term, trunc, info = envs.step(envs.action_space.sample())
        assert r.shape == (2,)
        envs.close()


_FORK_AFTER_RENDER = """
import gymnasium as gym, numpy as np
import roboscope_gym
kw = dict(obs_type="pixels_agent_pos", cameras=("endoscope",), image_size=(48, 64))
one = gym.make("RoboScope/TrajectoryTracking-v1", **kw)
obs, _ = one.reset(seed=0)  # the parent renders first: Mesa's state exists before the fork
envs = gym.vector.AsyncVectorEnv([lambda: gym.make("RoboScope/TrajectoryTracking-v1", **kw)] * 2)  # fork
vobs, _ = envs.reset(seed=0)
vobs, *_ = envs.step(np.zeros((2, 10), np.float32))
assert vobs["pixels"]["endoscope"].shape == (2, 48, 64, 3) and vobs["pixels"]["endoscope"].any()
envs.close()
print("ok")
"""


def test_pixel_vector_env_forked_after_the_parent_rendered():
    """Forked workers used to hang in their first render once the parent had rendered (Mesa's
    llvmpipe threads do not survive fork); the package now makes llvmpipe single-threaded."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", _FORK_AFTER_RENDER], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


@pytest.mark.slow
def test_sb3_subproc_vec_env_runs():
    import multiprocessing

    from stable_baselines3.common.vec_env import SubprocVecEnv

    # SB3's default start method is forkserver: its server (a fresh interpreter) imports the env
    # module once and each worker forks from it, instead of each importing it (a server this
    # process already started keeps what it has)
    multiprocessing.set_forkserver_preload(["roboscope_gym.envs.base"])
    envs = SubprocVecEnv([lambda: make_flat("RoboScope/TrajectoryTracking-v1") for _ in range(2)])
    envs.reset()
    obs, r, done, info = envs.step(np.zeros((2, 10), np.float32))
    assert obs.shape[0] == 2 and np.isfinite(obs).all()
    envs.close()


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="unknown task 'peg'; choose one of"):
        gym.make("RoboScope/TargetTouch-v1", task="peg")
    with pytest.raises(ValueError, match="unknown obs_type 'rgb'; choose one of"):
        gym.make("RoboScope/TargetTouch-v1", obs_type="rgb")
    with pytest.raises(ValueError, match="unknown camera"):
        gym.make("RoboScope/TargetTouch-v1", obs_type="pixels", cameras=("ceiling",))
    with pytest.raises(ValueError, match="image_size"):
        gym.make("RoboScope/TargetTouch-v1", obs_type="pixels", image_size=(2000, 2000))
    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(10,\)"):
        env.step(np.zeros(7))
    bad = np.zeros(10)
    bad[6] = np.nan
    with pytest.raises(ActionError, match=r"right\.left_right \(index 6\)"):
        env.step(bad)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"cfg": "string"}, TypeError, r"cfg must be a roboscope_gym\.config\.RoboScopeConfig .* got str"),
    ({"safety_rules": None}, TypeError, r"safety_rules must be a sequence of SafetyRule objects \(\(\) for no extra"),
    ({"safety_rules": "rcm"}, TypeError, "safety_rules must be a sequence"),
    ({"speed": (0.5,)}, ValueError, r"speed must be one number \(both tools\) or a \(left, right\) pair"),
    ({"speed": True}, ValueError, "speed must be one number"),
    ({"safety_penalty": True}, ValueError, r"safety_penalty must be a finite number >= 0 .*True or False"),
    ({"safety_stop": ["penalty"]}, ValueError, "unknown safety_stop"),
])
def test_bad_env_arguments_are_named(kwargs, error, match):
    """Issue 27: a traceback from deep inside (cfg="string": AttributeError; safety_rules=None),
    or silently taken (speed=(0.5,) as both tools' 0.5, safety_penalty=True as 1.0)."""
    with pytest.raises(error, match=match):
        gym.make("RoboScope/TargetTouch-v1", **kwargs)


@pytest.mark.parametrize("action, what", [
    (np.zeros(10) + 0.5j, "complex numbers"),
    (np.array(["0.5"] * 10), "strings"),
    (["0.1"] * 10, "strings"),
    (np.zeros(10, bool), "booleans"),
    ([True] * 10, "booleans"),
])
def test_an_action_of_other_than_real_numbers_is_refused(action, what):
    """numpy turns complex numbers into their real part (a warning), and strings and bools into
    numbers; the env's step takes floats or integers only."""
    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=0)
    with pytest.raises(ActionError, match=f"action must be real numbers in \\[-1, 1\\] \\(floats\\); got {what}"):
        env.step(action)
    env.step(np.zeros(10, np.int64))  # integers are numbers
    env.step([0.0] * 10)
    left = gym.make("RoboScope/TargetTouch-v1", tools="left")  # the exposed-tools path too
    left.reset(seed=0)
    with pytest.raises(ActionError, match=what):
        left.step(np.asarray(action)[:5])
    env.close()
    left.close()


def test_instability_truncates_with_a_reason():
    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=0)
    env.unwrapped.data.qvel[0] = 1e6  # an exploding contact, simulated
    obs, r, term, trunc, info = env.step(np.zeros(10))
    assert trunc and not term and "instability" in info
    assert np.isfinite(obs["agent_pos"]).all() and np.isfinite(obs["environment_state"]).all()


def test_pixels_observation():
    env = gym.make("RoboScope/TargetTouch-v1", obs_type="pixels_agent_pos", cameras=("endoscope", "overview"),
                   image_size=(48, 64), render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"pixels", "agent_pos"}
    assert obs["pixels"]["endoscope"].shape == (48, 64, 3) and obs["pixels"]["endoscope"].dtype == np.uint8
    assert obs["pixels"]["endoscope"].std() > 1.0  # a picture, not a blank
    assert env.render().shape == (48, 64, 3)
    env.close()


@pytest.mark.parametrize("task, env_id, episodes", [
    ("trajectory_tracking", "RoboScope/TrajectoryTracking-v1", 2),
    ("target_touch", "RoboScope/TargetTouch-v1", 3),
    ("target_reach", "RoboScope/TargetTouchGoal-v1", 3),
    ("pattern_trace", "RoboScope/PatternTrace-v1", 1),
    ("tissue_press", "RoboScope/TissuePress-v1", 2),
])
def test_experts_succeed(task, env_id, episodes):
    env = gym.make(env_id)
    expert = make_expert(task)
    for ep in range(episodes):
        obs, info = env.reset(seed=100 + ep)
        expert.reset(env.unwrapped.view, env.unwrapped.task)
        while True:
            obs, r, term, trunc, info = env.step(expert(env.unwrapped.view, env.unwrapped.task, obs))
            if term or trunc:
                break
        assert info["is_success"], (task, ep, info["metrics"], info["safety_events"][:3])


def test_peg_transfer_expert_hands_off_and_places():
    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False})
    expert = make_expert("peg_transfer")
    obs, info = env.reset(seed=3)
    expert.reset(env.unwrapped.view, env.unwrapped.task)
    while True:
        obs, r, term, trunc, info = env.step(expert(env.unwrapped.view, env.unwrapped.task, obs))
        if term or trunc:
            break
    assert info["is_success"] and info["metrics"]["drops"] == 0, info["metrics"]
    t = env.unwrapped.task
    assert t.on_peg(env.unwrapped.view, 0) == t.legs[0][2]  # on its target peg, on the right side
    assert t.legs[0][2] >= 6


def test_envs_pickle():
    import pickle

    for env_id in ("RoboScope/TissuePress-v1", "RoboScope/TargetTouchGoal-v1"):
        env = gym.make(env_id).unwrapped
        clone = pickle.loads(pickle.dumps(env))
        assert type(clone) is type(env) and clone.task_name == env.task_name
        clone.reset(seed=0)


def test_lerobot_style_task_attributes():
    env = gym.make("RoboScope/PegTransfer-v1")
    u = env.unwrapped
    assert u.task_name == "peg_transfer" and "peg" in u.task_description
    import warnings

    from lerobot.envs.utils import check_env_attributes_and_types

    envs = gym.vector.SyncVectorEnv([lambda: gym.make("RoboScope/TissuePress-v1")])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # LeRobot warns if 'task' or 'task_description' is missing
        check_env_attributes_and_types(envs)
    envs.close()


def test_e_series_control_rate():
    env = gym.make("RoboScope/TissuePress-v1", control_rate_hz=500.0)
    u = env.unwrapped
    assert u.ticks_per_step == 20 and u.twin.substeps == 1 and u.metadata["render_fps"] == 25
    assert u.model.opt.timestep == pytest.approx(0.002)  # physics follows the 2 ms control period
    expert = make_expert("tissue_press")
    obs, _ = env.reset(seed=0)
    expert.reset(u.view, u.task)
    while True:
        obs, _, term, trunc, info = env.step(expert(u.view, u.task, obs))
        if term or trunc:
            break
    assert info["is_success"]
    with pytest.raises(ValueError, match="whole multiple"):
        gym.make("RoboScope/TissuePress-v1", control_rate_hz=130.0)


def test_renderer_sized_to_its_image_draws_the_same_pixels_and_leaves_the_model_alone():
    import mujoco

    from roboscope_gym.model.cameras import make_renderer, render_cameras

    env = gym.make("RoboScope/PegTransfer-v1", obs_type="pixels_agent_pos", cameras=("endoscope", "overview"),
                   image_size=(120, 160))
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    before = (u.model.vis.global_.offwidth, u.model.vis.global_.offheight)
    small = make_renderer(u.model, 120, 160)
    assert (u.model.vis.global_.offwidth, u.model.vis.global_.offheight) == before == (1280, 960)
    full = mujoco.Renderer(u.model, 120, 160)  # the model's 1280 x 960 framebuffer
    state = u.scene_state()
    a = render_cameras(small, u.model, mujoco.MjData(u.model), state, u.cameras)
    b = render_cameras(full, u.model, mujoco.MjData(u.model), state, u.cameras)
    for cam in u.cameras:
        assert a[cam].std() > 5  # a picture, not a blank
        assert np.array_equal(a[cam], b[cam]) and np.array_equal(a[cam], obs["pixels"][cam])
    small.close()
    full.close()
    env.close()


@pytest.mark.slow
def test_spinning_workers_give_the_default_workers_results():
    """envs.vector: the same observations, rewards and autoresets as Gymnasium's own worker."""
    from roboscope_gym.envs.vector import make_async_vector_env

    def run(spin_s):
        envs = make_async_vector_env("RoboScope/TrajectoryTracking-v1", 2, spin_s=spin_s, max_episode_steps=4)
        obs, _ = envs.reset(seed=5)
        out = [obs["agent_pos"]]
        rng = np.random.default_rng(0)
        for _ in range(7):  # past a truncation and its autoreset
            obs, r, term, trunc, _ = envs.step(rng.uniform(-1, 1, (2, 10)).astype(np.float32))
            out += [obs["agent_pos"], r, trunc]
        envs.close()
        return out

    a, b = run(0.0), run(0.002)
    assert any(x.any() for x in a[3::3])  # a truncation happened
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    # the worker pickles: spawned processes (a fresh interpreter each) run it too
    envs = make_async_vector_env("RoboScope/TrajectoryTracking-v1", 2, vector_kwargs={"context": "spawn"})
    obs, _ = envs.reset(seed=5)
    assert np.array_equal(obs["agent_pos"], a[0])
    obs, *_ = envs.step(np.zeros((2, 10), np.float32))
    assert np.isfinite(obs["agent_pos"]).all()
    envs.close()


def test_spinning_pipe_waits_awake_then_blocks():
    import multiprocessing as mp
    import threading
    import time

    from roboscope_gym.envs.vector import SpinningPipe, SpinWorker, make_async_vector_env

    ours, theirs = mp.Pipe()
    pipe = SpinningPipe(ours, spin_s=0.01)
    t0 = time.perf_counter()  # before the timer starts: a busy machine may run it late, never early
    threading.Timer(0.05, lambda: theirs.send("late")).start()  # after the spin: recv must block for it
    assert pipe.recv() == "late" and time.perf_counter() - t0 >= 0.04
    theirs.send("now")
    assert pipe.recv() == "now" and pipe.poll(0) is False  # other methods are the pipe's
    with pytest.raises(ValueError, match="spin_s must be"):
        SpinWorker(-1)
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        make_async_vector_env("RoboScope/TrajectoryTracking-v1", 0)


# --- one clock ---------------------------------------------------------------------------------


@pytest.mark.parametrize("control_hz, env_hz", [(125.0, 25.0), (125.0, 125.0), (500.0, 25.0), (500.0, 50.0)])
@pytest.mark.parametrize("how", ["gym.make", "make_env"])
def test_the_cut_off_is_in_seconds_at_every_rate(control_hz, env_hz, how):
    """make_env follows the rate by itself; gym.make's registered limit is a step count (the
    cut-off at 25 Hz), so at another rate it is given the rate's count, and warns without it."""
    from roboscope_gym.envs import make_env

    kw = dict(control_rate_hz=control_hz, env_rate_hz=env_hz)
    if how == "make_env":
        env = make_env("RoboScope/TargetTouchGoal-v1", **kw)
    elif env_hz == 25.0:
        env = gym.make("RoboScope/TargetTouchGoal-v1", **kw)
    else:
        with pytest.warns(UserWarning, match=rf"registered max_episode_steps \(250.*after {250 / env_hz:g} s; give "
                                             rf"gym.make max_episode_steps={round(10 * env_hz)}"):
            gym.make("RoboScope/TargetTouchGoal-v1", **kw).close()
        env = gym.make("RoboScope/TargetTouchGoal-v1", max_episode_steps=round(10 * env_hz), **kw)
    u = env.unwrapped
    assert u.ticks_per_step == round(control_hz / env_hz) and u.dt == pytest.approx(1 / env_hz)
    assert u.twin.control_dt == pytest.approx(1 / control_hz) and u.runtime.system.dt == pytest.approx(1 / control_hz)
    assert type(u.metadata["render_fps"]) is int and u.metadata["render_fps"] == env_hz
    limit = env.spec.max_episode_steps if how == "gym.make" else env._max_episode_steps  # make_env: no spec
    assert limit == u.max_episode_steps == round(10.0 * env_hz)  # TargetReach: 10 s
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, info = env.step(np.zeros(10, np.float32))
        steps += 1
        assert not term
    assert steps == round(10.0 * env_hz) and info["time"] == pytest.approx(10.0)
    assert u.twin.data.time == pytest.approx(10.0)  # the simulated time agrees
    env.close()


def test_a_config_at_500_hz_runs_at_500_hz():
    """The rates of a config passed in are the rates the env runs (it used to run 125 Hz)."""
    from roboscope_gym.config import DEFAULT

    cfg = DEFAULT.with_rates(control_rate_hz=500.0)
    env = gym.make("RoboScope/TissuePress-v1", cfg=cfg)
    u = env.unwrapped
    assert u.cfg.control.rate_hz == 500.0 and u.ticks_per_step == 20 and u.twin.control_dt == pytest.approx(0.002)
    assert u.max_episode_steps == 60 * 25
    env.close()


def test_trajectory_tracking_keeps_its_timing_at_another_env_rate():
    durations = []
    for hz in (25.0, 125.0):
        env = gym.make("RoboScope/TrajectoryTracking-v1", env_rate_hz=hz, task_kwargs={"shape": "cone", "arm": 0})
        env.reset(seed=0)
        t = env.unwrapped.task
        durations.append(len(t.targets) * env.unwrapped.dt)
        env.close()
    assert durations[0] == pytest.approx(durations[1], abs=2 / 25)  # as long at either rate (to 2 of the slow steps)


@pytest.mark.parametrize("kwargs, match", [
    ({"env_rate_hz": 0}, r"env rate \(env_rate_hz\) must be a positive number"),
    ({"env_rate_hz": -25.0}, "positive number"),
    ({"control_rate_hz": float("nan")}, "positive number"),
    ({"env_rate_hz": "fast"}, "positive number"),
    ({"env_rate_hz": 12.5}, "whole number of steps per second"),
    ({"control_rate_hz": 130.0}, "whole multiple"),
    ({"control_rate_hz": 25.0, "env_rate_hz": 50.0}, "whole multiple"),
])
def test_bad_rates_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("RoboScope/TargetTouch-v1", **kwargs)


# --- one speed, per tool -----------------------------------------------------------------------


def test_speed_has_one_owner_and_one_range():
    env = gym.make("RoboScope/TargetTouch-v1", speed=(0.3, 0.8))
    u = env.unwrapped
    assert u.runtime.speeds == (np.float32(0.3), np.float32(0.8))
    assert (u.view.speed(0), u.view.speed(1)) == u.runtime.speeds == (u.runtime.system.speeds[0].value, u.runtime.system.speeds[1].value)
    for bad in (0.05, 1.5, (0.5, 0.0), float("nan"), (0.5, 0.5, 0.5), "slow"):
        with pytest.raises(ValueError, match=r"speed must be"):
            gym.make("RoboScope/TargetTouch-v1", speed=bad)
    with pytest.raises(ValueError, match=r"\[0.1, 1.0\]"):
        u.runtime.set_speed(0.05)
    assert u.runtime.step_speed((20, -20)) == (1.0, np.float32(0.1))  # the speed keys stop at the range's ends
    env.close()


def test_each_tool_moves_at_its_own_speed():
    moved = {}
    for speeds in ((0.2, 1.0), (1.0, 0.2)):
        env = gym.make("RoboScope/TargetTouch-v1", speed=speeds)
        env.reset(seed=0)
        u = env.unwrapped
        start = [u.tool_tip(0), u.tool_tip(1)]
        a = np.zeros(10, np.float32)
        a[0] = a[5] = 1.0  # both tools in
        for _ in range(10):
            env.step(a)
        moved[speeds] = [float(np.linalg.norm(u.tool_tip(k) - start[k])) for k in (0, 1)]
        env.close()
    slow_left, slow_right = moved[(0.2, 1.0)], moved[(1.0, 0.2)]
    assert slow_left[0] < 0.35 * slow_left[1] and slow_right[1] < 0.35 * slow_right[0]


def test_an_expert_succeeds_at_a_lower_speed_setting():
    """Experts scale their commands by the speed the system really runs at (the view's)."""
    env = gym.make("RoboScope/TargetTouchGoal-v1", speed=0.5)
    expert = make_expert("target_reach")
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    expert.reset(u.view, u.task)
    for _ in range(u.max_episode_steps):
        obs, r, term, trunc, info = env.step(expert(u.view, u.task, obs))
        if term or trunc:
            break
    assert info["is_success"]


# --- safety events as structured data ----------------------------------------------------------


def test_safety_events_keep_their_level_tool_and_tick():
    from roboscope_gym.safety import SafetyEvent

    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=0)
    a = np.zeros(10)
    a[7] = 1.7  # out of range: clipped, and said so
    _, _, _, _, info = env.step(a)
    ev = info["safety_events"]
    assert ev and all(isinstance(e, SafetyEvent) for e in ev)
    clip = [e for e in ev if e.rule == "action"]
    assert len(clip) == 1 and (clip[0].arm, clip[0].level, clip[0].value, clip[0].tick) == ("right", "clip", 1.7, 0)
    assert clip[0].to_dict()["message"].startswith("right.up_down (index 7)")
    # drive the left tool into the floor: the guard's warnings come with their level and tick
    down = np.zeros(10)
    down[0] = 1.0
    seen = []
    for step in range(150):
        _, _, term, trunc, info = env.step(down)
        seen += info["safety_events"]
        if any(e.level == "warn" for e in seen):
            break
    warns = [e for e in seen if e.level == "warn"]
    levels = {e.level for e in seen}
    assert warns or "clip" in levels, levels
    ticks = [e.tick for e in seen]
    assert ticks == sorted(ticks) and all(0 < t <= (step + 2) * 5 for t in ticks)
    env.close()


class _TipBelow(__import__("roboscope_gym.safety", fromlist=["SafetyRule"]).SafetyRule):
    """A user's rule: warn when a commanded tool tip is below `z` (m)."""

    name = "tip_below"

    def __init__(self, z: float):
        self.z = z

    def check(self, ctx) -> None:
        for a in ctx.arms:
            if a.tip[2] < self.z:
                ctx.report(self.name, a.name, "warn", a.tip[2], self.z, f"tip at {a.tip[2] * 1e3:.1f} mm")


def test_a_users_rule_plugs_in_without_touching_the_env_or_the_guard():
    env = gym.make("RoboScope/TargetTouch-v1", safety_rules=[_TipBelow(0.2)])  # every tip is below 20 cm
    u = env.unwrapped
    rules = u.runtime.safety_rules
    assert rules[-1] == "watchdog" and "rcm" in rules and "tip_below" in rules
    # the user's rule runs with the command guard's, before the measured-state rules
    assert rules.index("collision") < rules.index("tip_below") < rules.index("rcm_measured")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(10))
    mine = [e for e in info["safety_events"] if e.rule == "tip_below"]
    assert {e.arm for e in mine} == {"left", "right"} and len(mine) == 2 * u.ticks_per_step
    assert all(e.level == "warn" and e.limit == 0.2 for e in mine)
    clone = __import__("pickle").loads(__import__("pickle").dumps(u))  # vector envs pickle the rules along
    assert clone.runtime.safety_rules == u.runtime.safety_rules
    env.close()
    from roboscope_gym.safety.rules import RCMRule

    with pytest.raises(ValueError, match="distinct names"):
        gym.make("RoboScope/TargetTouch-v1", safety_rules=[RCMRule()])
    with pytest.raises(TypeError, match="must be a SafetyRule"):
        gym.make("RoboScope/TargetTouch-v1", safety_rules=[lambda ctx: None])


# --- observations ------------------------------------------------------------------------------


def test_observation_types_and_names():
    env = gym.make("RoboScope/PegTransfer-v1", obs_type="pixels_agent_pos_state", image_size=(48, 64),
                   cameras="endoscope", task_kwargs={"n_objects": 2})  # one camera by its name
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert set(obs) == {"pixels", "agent_pos", "environment_state"} and env.observation_space.contains(obs)
    assert obs["pixels"]["endoscope"].shape == (48, 64, 3) and u.cameras == ("endoscope",)
    names = u.observation_names
    assert len(names["agent_pos"]) == 14 and names["agent_pos"][0] == "left.shoulder_pan_joint"
    assert names["agent_pos"][-2:] == ("left.jaw", "right.jaw")
    assert len(names["environment_state"]) == obs["environment_state"].shape[0] == 2 * 7 + 6 + 9
    assert names["environment_state"][:3] == ("obj0.x", "obj0.y", "obj0.z")
    env.close()
    from roboscope_gym.tasks import REGISTRY, make_task

    for name in REGISTRY:  # every task names every element of its state
        t = make_task(name)
        assert len(t.state_names()) == t.state_size() == len(set(t.state_names()))


def test_goal_env_state_and_pixels_and_sb3_check_on_the_made_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("RoboScope/TargetTouchGoal-v1", obs_type="state")  # used to raise a TypeError
    sb3_check(env, warn=True)  # the made env, not env.unwrapped: compute_reward is reachable
    obs, _ = env.reset(seed=0)
    r = env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
    assert r == -1.0
    px = gym.make("RoboScope/TargetTouchGoal-v1", obs_type="pixels", image_size=(48, 64), cameras=("endoscope", "overview"))
    obs, _ = px.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal", "pixels_endoscope", "pixels_overview"}
    assert px.observation_space.contains(obs) and obs["pixels_endoscope"].std() > 1
    with pytest.raises(ValueError, match="unknown obs_type 'pixels_agent_pos' for the goal env"):
        gym.make("RoboScope/TargetTouchGoal-v1", obs_type="pixels_agent_pos")
    px.close()
    env.close()


# --- bad arguments -----------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    ({"image_size": "big"}, r"image_size must be \(height, width\)"),
    ({"image_size": (48.5, 64)}, "image_size must be"),
    ({"image_size": (48,)}, "image_size must be"),
    ({"cameras": 3}, "cameras must be a camera name or a list"),
    ({"cameras": "endoscop"}, r"unknown camera\(s\) \['endoscop'\]"),
    ({"cameras": ()}, r"unknown camera"),
    ({"cameras": ("endoscope", "endoscope")}, "cameras named twice"),
])
def test_bad_env_arguments_get_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("RoboScope/TargetTouch-v1", obs_type="pixels", **kwargs)


def test_stepping_before_reset_is_a_clear_error():
    import pickle

    from roboscope_gym.runtime import ResetNeeded

    u = gym.make("RoboScope/TargetTouch-v1").unwrapped
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before stepping"):
        u.step(np.zeros(10))
    u.reset(seed=0)
    u.step(np.zeros(10))
    clone = pickle.loads(pickle.dumps(u))  # a clone is a new env: no episode yet
    with pytest.raises(ResetNeeded):
        clone.step(np.zeros(10))
    with pytest.raises(ResetNeeded):
        clone.runtime.begin_step()  # the teleoperation loop's entry too
    clone.reset(seed=0)
    clone.step(np.zeros(10))


def test_compute_reward_counts_a_nan_goal_as_a_miss():
    env = gym.make("RoboScope/TargetTouchGoal-v1")
    obs, _ = env.reset(seed=0)
    goal = obs["desired_goal"]
    nan = np.full(3, np.nan, np.float32)
    assert env.compute_reward(goal, goal, {}) == 0.0  # on the goal: success
    assert env.compute_reward(nan, goal, {}) == -1.0
    assert env.compute_reward(goal, nan, {}) == -1.0
    batch = np.stack([goal, nan, goal + 0.1, np.array([np.nan, *goal[1:]], np.float32)])
    np.testing.assert_array_equal(env.compute_reward(batch, np.broadcast_to(goal, batch.shape), {}), [0, -1, -1, -1])
    env.close()


def test_a_failed_first_reset_trips_gymnasiums_passive_checker_not_the_env():
    """Gymnasium 1.4's `PassiveEnvChecker.reset` marks the first reset checked before it runs it;
    when that reset raises, `_previous_data` stays None and the first `step` fails in the checker
    (TypeError). Inside the env nothing can avoid it (the checker wraps the env), so
    docs/lerobot-gymnasium.md says it; this test notices when Gymnasium fixes it (then drop the
    note). Without the checker, or in a fresh env, the env recovers from the failed reset."""
    from pathlib import Path

    env = gym.make("RoboScope/TrajectoryTracking-v1")
    with pytest.raises(gym.error.Error, match="Seed must be greater or equal to zero"):
        env.reset(seed=-1)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="cannot unpack non-iterable NoneType"):
        env.step(np.zeros(10, np.float32))  # the checker's, upstream
    env.close()
    env = gym.make("RoboScope/TrajectoryTracking-v1", disable_env_checker=True)
    with pytest.raises(gym.error.Error):
        env.reset(seed=-1)
    obs, _ = env.reset(seed=0)
    obs2, *_ = env.step(np.zeros(10, np.float32))
    assert env.observation_space.contains(obs2)
    env.close()
    doc = (Path(__file__).parents[2] / "docs" / "lerobot-gymnasium.md").read_text()
    assert "PassiveEnvChecker" in doc and "failed first `reset`" in doc
