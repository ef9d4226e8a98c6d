"""envs.vector.BatchedVectorEnv (several envs per worker process) and its stable-baselines3
adapter: the same results as Gymnasium's SyncVectorEnv and SB3's DummyVecEnv, bit for bit, across
autoresets; errors from workers; bad arguments; no process left behind."""

import multiprocessing as mp

import gymnasium as gym
import numpy as np
import pytest

import roboscope_gym  # noqa: F401
from roboscope_gym.envs.vector import BatchedVectorEnv, WorkerError, make_batched_vector_env

ENV = "RoboScope/TrajectoryTracking-v1"


def _fn(**kw):
    return lambda: gym.make(ENV, **kw)


def assert_same(a, b, path="obs"):
    """Equal types, keys in the same order, arrays of the same dtype and shape, np.array_equal."""
    assert type(a) is type(b), (path, type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b), (path, list(a), list(b))
        for k in a:
            assert_same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, (path, a.dtype, b.dtype, a.shape, b.shape)
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b)):
                assert_same(x, y, f"{path}[{i}]")
        else:
            assert np.array_equal(a, b), path
    else:
        assert a == b, (path, a, b)


def _run_both(fns, num_workers, autoreset_mode, steps, seed=3, **kw):
    sync = gym.vector.SyncVectorEnv(fns, autoreset_mode=autoreset_mode)
    ours = BatchedVectorEnv(fns, num_workers, autoreset_mode=autoreset_mode, **kw)
    n = len(fns)
    rng = np.random.default_rng(0)
    ends = 0
    try:
        assert ours.single_observation_space == sync.single_observation_space
        assert ours.action_space == sync.action_space and ours.metadata == sync.metadata
        assert_same(sync.reset(seed=seed), ours.reset(seed=seed), "reset")
        for t in range(steps):
            act = rng.uniform(-1, 1, (n, 10)).astype(np.float32)
            a, b = sync.step(act), ours.step(act)
            assert_same(a, b, f"step {t}")
            ends += int((a[2] | a[3]).sum())
        # a reset of some envs only, seeds as a list
        mask = np.arange(n) % 2 == 1
        assert_same(sync.reset(seed=list(range(10, 10 + n)), options={"reset_mask": mask.copy()}),
                    ours.reset(seed=list(range(10, 10 + n)), options={"reset_mask": mask.copy()}), "masked reset")
        act = rng.uniform(-1, 1, (n, 10)).astype(np.float32)
        assert_same(sync.step(act), ours.step(act), "after masked reset")
    finally:
        sync.close()
        ours.close()
    return ends


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP])
def test_batched_equals_sync_vector_env_bit_for_bit(mode):
    """5 envs on 2 workers (3 + 2), episodes of 3 steps: several autoresets in 10 steps."""
    ends = _run_both([_fn(max_episode_steps=3)] * 5, 2, mode, steps=10)
    assert ends >= 10  # every env ended (and was reset) at least twice


def test_batched_without_shared_memory_and_one_worker_per_env():
    ends = _run_both([_fn(max_episode_steps=2)] * 3, 3, gym.vector.AutoresetMode.NEXT_STEP, steps=5,
                     shared_memory=False, spin_s=0.0)
    assert ends >= 6


def test_batched_with_the_main_process_stepping_one_batch():
    ends = _run_both([_fn(max_episode_steps=2)] * 4, 2, gym.vector.AutoresetMode.SAME_STEP, steps=5, step_in_main=True)
    assert ends >= 8
    envs = BatchedVectorEnv([_boom_fn] * 2, 2, step_in_main=True)
    assert envs._processes[0] is None and envs._processes[1].is_alive()
    envs.reset(seed=0)
    envs.set_attr("boom", ["value", None])
    with pytest.raises(ValueError, match="boom in step") as info:
        envs.step(np.zeros((2, 10), np.float32))
    assert "raised in the main process's batch of BatchedVectorEnv (envs 0 to 0)" in info.value.__notes__[0]
    proc = envs._processes[1]
    envs.close()
    assert not proc.is_alive() and proc.exitcode == 0


def test_batched_endoscope_images_equal_sync_vector_env():
    kw = {"obs_type": "pixels_agent_pos", "cameras": ("endoscope",), "image_size": (48, 64), "max_episode_steps": 2}
    ends = _run_both([_fn(**kw)] * 4, 2, gym.vector.AutoresetMode.NEXT_STEP, steps=5)
    assert ends >= 4


def test_batched_copy_false_returns_its_shared_buffer():
    envs = BatchedVectorEnv([_fn()] * 2, 2, copy=False)
    obs, _ = envs.reset(seed=0)
    obs2, *_ = envs.step(np.zeros((2, 10), np.float32))
    assert obs2["agent_pos"] is obs["agent_pos"]  # the same view, overwritten in place (as SyncVectorEnv(copy=False))
    envs.close()


def test_call_get_attr_set_attr_render_and_seeds():
    envs = make_batched_vector_env(ENV, 3, num_workers=2, max_episode_steps=7)
    assert envs.num_envs == 3 and envs.slices == [(0, 2), (2, 3)]
    assert envs.get_attr("task_name") == ("trajectory_tracking",) * 3
    envs.set_attr("tag", [1, 2, 3])
    assert envs.get_attr("tag") == (1, 2, 3)
    envs.set_attr("tag", "same")
    assert envs.call("get_wrapper_attr", "tag") == ("same",) * 3
    assert envs.map_envs(_spec_steps, indices=[2, 0]) == [7, 7]
    envs.reset(seed=[4, 5, 6])
    assert envs.np_random_seed == (4, 5, 6)
    with pytest.raises(ValueError, match="Values must be a list or tuple with length equal"):
        envs.set_attr("tag", [1, 2])
    with pytest.raises(ValueError, match="length must match num_envs=3"):
        envs.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="env indices must be in 0..2"):
        envs.map_envs(_spec_steps, indices=[3])
    envs.close()


def _spec_steps(env):
    return env.spec.max_episode_steps


class Boom(gym.Wrapper):
    """Raises in `step` once `boom` is set: a ValueError, or one that does not pickle."""

    boom = None

    def step(self, action):
        if self.boom == "value":
            raise ValueError("boom in step")
        if self.boom == "unpicklable":
            raise Unpicklable("no pickle", lambda: None)
        return self.env.step(action)


class Unpicklable(Exception):
    def __init__(self, msg, fn):
        super().__init__(msg)
        self.fn = fn


def _boom_fn():
    return Boom(gym.make(ENV))


def _fails():
    raise RuntimeError("cannot make this env")


def test_an_error_in_a_worker_is_raised_with_its_traceback_and_the_env_goes_on():
    envs = BatchedVectorEnv([_boom_fn] * 4, 2)
    envs.reset(seed=0)
    envs.set_attr("boom", [None, None, "value", None])
    with pytest.raises(ValueError, match="boom in step") as info:
        envs.step(np.zeros((4, 10), np.float32))
    note = "\n".join(info.value.__notes__)
    assert "worker 1 of BatchedVectorEnv (envs 2 to 3)" in note and "Traceback" in note and "in step" in note
    envs.set_attr("boom", [None, "unpicklable", None, None])
    with pytest.raises(WorkerError, match=r"Unpicklable: no pickle \(raised in worker 0 .*envs 0 to 1"):
        envs.step(np.zeros((4, 10), np.float32))
    envs.set_attr("boom", None)  # the pipes are still in step: the env is usable again
    envs.reset(seed=0)
    obs, r, *_ = envs.step(np.zeros((4, 10), np.float32))
    assert np.isfinite(obs["agent_pos"]).all() and r.shape == (4,)
    envs.close()
    # an env that cannot be made: raised from the constructor, no worker left running
    before = set(mp.active_children())
    with pytest.raises(RuntimeError, match="cannot make this env") as info:
        BatchedVectorEnv([_fn(), _fn(), _fails], 2, spin_s=0.0)
    assert "worker 1" in "\n".join(info.value.__notes__)
    assert not [p for p in mp.active_children() if p not in before and p.is_alive()]


@pytest.mark.parametrize("args, kwargs, said", [
    (([],), {}, "env_fns must be a non-empty sequence of callables"),
    ((_fn(),), {}, "env_fns must be a non-empty sequence of callables"),
    (([_fn(), 3],), {}, "env_fns must be a non-empty sequence of callables"),
    (([_fn()] * 2, 0), {}, r"num_workers must be an integer from 1 to the number of envs \(2\), got 0"),
    (([_fn()] * 2, 3), {}, r"num_workers must be an integer from 1 to the number of envs \(2\), got 3"),
    (([_fn()] * 2, 1.5), {}, "num_workers must be an integer"),
    (([_fn()] * 2, 2), {"spin_s": -1}, "spin_s must be a number of seconds >= 0"),
])
def test_bad_arguments_are_refused_clearly(args, kwargs, said):
    with pytest.raises(ValueError, match=said):
        BatchedVectorEnv(*args, **kwargs)


def test_bad_reset_arguments_and_num_envs():
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        make_batched_vector_env(ENV, 0)
    envs = make_batched_vector_env(ENV, 2)
    with pytest.raises(ValueError, match="reset_mask.*at least one True"):
        envs.reset(options={"reset_mask": np.zeros(2, np.bool_)})
    with pytest.raises(ValueError, match=r"must have shape `\(2,\)`"):
        envs.reset(options={"reset_mask": np.ones(3, np.bool_)})
    envs.close()


def test_close_leaves_no_processes():
    envs = make_batched_vector_env(ENV, 4, num_workers=2)
    procs = list(envs._processes)
    assert all(p.is_alive() for p in procs)
    envs.reset(seed=0)
    envs.close()
    assert not any(p.is_alive() for p in procs) and all(p.exitcode == 0 for p in procs)
    envs.close()  # twice: nothing to do
    with pytest.raises(RuntimeError, match="closed"):
        envs.step(np.zeros((4, 10), np.float32))
    # a worker killed from outside: the main process says so instead of hanging
    envs = make_batched_vector_env(ENV, 2, num_workers=2)
    envs.reset(seed=0)
    envs._processes[1].kill()
    envs._processes[1].join()
    with pytest.raises(WorkerError, match=r"worker process died \(exit code -9\).*worker 1"):
        envs.step(np.zeros((2, 10), np.float32))
    envs.close()
    assert not any(p.is_alive() for p in envs._processes)


# --- stable-baselines3 -----------------------------------------------------------------------


def test_sb3_adapter_equals_dummy_vec_env():
    """SB3's VecEnv contract against its own DummyVecEnv over the same envs and seeds: observations,
    rewards, dones, infos (terminal_observation, TimeLimit.truncated), reset_infos, seeds."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from roboscope_gym.envs.sb3 import BatchedSB3VecEnv

    fns = [_fn(max_episode_steps=3)] * 3
    dummy, ours = DummyVecEnv(fns), BatchedSB3VecEnv(fns, num_workers=2)
    assert ours.num_envs == 3 and ours.observation_space == dummy.observation_space
    assert ours.action_space == dummy.action_space
    for v in (dummy, ours):
        v.seed(7)
    assert_same(dummy.reset(), ours.reset(), "reset")
    assert_same(dummy.reset_infos, ours.reset_infos, "reset_infos")
    rng = np.random.default_rng(1)
    dones = 0
    for t in range(7):
        act = rng.uniform(-1, 1, (3, 10)).astype(np.float32)
        a, b = dummy.step(act), ours.step(act)
        assert_same(a, b, f"step {t}")
        assert_same(dummy.reset_infos, ours.reset_infos, f"reset_infos {t}")
        dones += int(a[2].sum())
    assert dones == 6  # each env ended twice (steps 3 and 6), and its infos carried terminal_observation
    assert ours.get_attr("task_name", indices=[1]) == ["trajectory_tracking"]
    ours.set_attr("tag", 5, indices=[0, 2])
    assert ours.env_method("get_wrapper_attr", "tag", indices=[0, 2]) == [5, 5]
    assert ours.env_is_wrapped(gym.wrappers.TimeLimit) == [True] * 3
    assert ours.env_is_wrapped(gym.wrappers.RecordVideo) == [False] * 3
    dummy.close()
    ours.close()


def test_sb3_ppo_learns_on_the_batched_vec_env(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))  # SB3's logger folder, else a new one in /tmp per run
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from roboscope_gym.envs.sb3 import make_sb3_batched_vec_env

    venv = VecMonitor(make_sb3_batched_vec_env(ENV, 4, num_workers=2, max_episode_steps=20))
    model = PPO("MultiInputPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256 and len(model.ep_info_buffer) >= 8  # episodes ended and were counted
    venv.close()
    assert not any(p.is_alive() for p in venv.venv.venv._processes)
