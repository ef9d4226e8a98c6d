"""The stable-baselines3 baselines (`roboscope_gym.policies.sb3`, the scripts in policies/): each
script on a tiny budget, the saved policy loaded back (safetensors, normalisation statistics), and
`roboscope eval` on it. The figures themselves come from the full runs (README, policies/README.md)."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roboscope_gym.policies import sb3

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = {"sac_her_target_reach": "RoboScope/TargetTouchGoal-v1", "sac_trajectory_tracking": "RoboScope/TrajectoryTracking-v1"}


def script_baseline(name: str) -> sb3.Baseline:
    return runpy.run_path(str(ROOT / "policies" / f"{name}.py"))["BASELINE"]


@pytest.fixture(scope="module")
def her_run(tmp_path_factory):
    """The SAC + HER baseline for 400 steps of 100-step episodes, learning from step 110 (after
    the first episode: HER samples whole episodes), so gradient steps run."""
    b = script_baseline("sac_her_target_reach")
    b = b.replace(algo_kwargs={**b.algo_kwargs, "learning_starts": 110, "batch_size": 32}, eval_every=200,
                  curve_episodes=1, env_kwargs={**b.env_kwargs, "max_episode_steps": 100})
    out = tmp_path_factory.mktemp("her") / "run"
    rec = sb3.train(b, out, steps=400, eval_episodes=2, progress=False, log=lambda s: None)
    return out, rec


@pytest.mark.train
@pytest.mark.xdist_group("her_run")
def test_her_script_trains_saves_and_evaluates(her_run):
    out, rec = her_run
    assert {p.name for p in out.iterdir()} >= {"policy.safetensors", "baseline.json", "curve.json", "curve.png", "tb"}
    saved = json.loads((out / "baseline.json").read_text())
    assert saved["steps"] == 400 and saved["her"] and saved["normalize"] and saved["env_kwargs"]["tools"] == "task"
    assert saved["evaluation"]["episodes"] == 2 and saved["evaluation"] == rec["evaluation"]
    import stable_baselines3
    import torch

    # the versions that made it, from the installed distributions
    assert saved["versions"]["torch"] == torch.__version__.split("+")[0] or saved["versions"]["torch"] == torch.__version__
    assert saved["versions"]["stable-baselines3"] == stable_baselines3.__version__
    curve = json.loads((out / "curve.json").read_text())
    assert [p["steps"] for p in curve] == [0, 200, 400]
    assert all(0.0 <= p["success_rate"] <= 1.0 and np.isfinite(p["distance_m"]) for p in curve)
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    # the saved policy is the actor alone plus the observation statistics: small
    assert (out / "policy.safetensors").stat().st_size < 1_000_000


@pytest.mark.train
@pytest.mark.xdist_group("her_run")
def test_saved_policy_acts_in_its_own_env(her_run):
    out, _ = her_run
    pol = sb3.load_policy(out)
    env = pol.env()
    assert env.action_space.shape == (5,)  # tools="task": the left tool only
    obs, _ = env.reset(seed=5)
    a = pol.act(obs)
    assert a.shape == (5,) and np.all(np.abs(a) <= 1.0)
    assert np.array_equal(a, pol.act(obs))  # deterministic
    # the normalised observation is what SB3's VecNormalize computes from the saved statistics
    assert pol._normalize is not None and set(pol._normalize(obs)) == set(obs)


def test_normalisation_matches_vecnormalize(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import roboscope_gym  # noqa: F401

    venv = VecNormalize(DummyVecEnv([lambda: sb3.make_env("RoboScope/TargetTouch-v1", {})]), norm_reward=False)
    rng = np.random.default_rng(0)
    venv.reset()
    for _ in range(20):
        venv.step(rng.uniform(-1, 1, (1, 10)).astype(np.float32))
    from safetensors.torch import load_file, save_file

    save_file(sb3._norm_tensors(venv), str(tmp_path / "n.safetensors"))
    state = load_file(str(tmp_path / "n.safetensors"))
    obs = rng.normal(size=venv.observation_space.shape).astype(np.float32)
    assert np.allclose(sb3._normalizer(state)(obs), venv.normalize_obs(obs), atol=1e-6)
    assert not np.allclose(sb3._normalizer(state)(obs), obs)  # the statistics did something


@pytest.mark.train
@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_each_script_runs_on_a_tiny_budget(name, tmp_path, monkeypatch):
    """The script itself, as a user runs it (its command line, its own baseline)."""
    out = tmp_path / "run"
    steps = 64
    monkeypatch.setattr("sys.argv", [name, "--steps", str(steps), "--eval-every", str(steps), "--curve-episodes", "1",
                                     "--eval-episodes", "1", "--out", str(out), "--no-progress"])
    runpy.run_path(str(ROOT / "policies" / f"{name}.py"), run_name="__main__")
    rec = json.loads((out / "baseline.json").read_text())
    assert rec["env_id"] == SCRIPTS[name] and rec["steps"] >= steps and rec["evaluation"]["episodes"] == 1
    assert (out / "curve.png").stat().st_size > 1000


@pytest.mark.train
@pytest.mark.xdist_group("her_run")
def test_refusals(her_run, tmp_path):
    out, _ = her_run
    before = (out / "policy.safetensors").read_bytes()
    with pytest.raises(ValueError, match="exists and is not empty"):
        sb3.train(script_baseline("sac_her_target_reach"), out, steps=10, progress=False)
    assert (out / "policy.safetensors").read_bytes() == before  # nothing saved is lost
    with pytest.raises(ValueError, match="is not a saved baseline"):
        sb3.load_policy(tmp_path)
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        script_baseline("sac_her_target_reach").replace(algo="dqn")
    with pytest.raises(ValueError, match="HER needs an off-policy"):
        script_baseline("sac_trajectory_tracking").replace(algo="ppo", her=True)
    bad = tmp_path / "bad"
    bad.mkdir()
    spec = json.loads((out / "baseline.json").read_text())
    (bad / "baseline.json").write_text(json.dumps({**spec, "net_arch": [32]}))
    (bad / "policy.safetensors").write_bytes(before)
    with pytest.raises(ValueError, match="does not fit the policy"):
        sb3.load_policy(bad)


@pytest.mark.train
@pytest.mark.xdist_group("her_run")
def test_roboscope_eval_runs_a_saved_baseline(her_run):
    from roboscope_gym.cli import app

    out, _ = her_run
    r = CliRunner().invoke(app, ["eval", "--task", "TargetTouchGoal-v1", "--policy", str(out), "--episodes", "2"])
    assert r.exit_code == 0, r.output
    assert "success rate" in r.output
    r = CliRunner().invoke(app, ["eval", "--task", "TargetTouch-v1", "--policy", str(out), "--episodes", "1"])
    assert r.exit_code != 0 and "trained on RoboScope/TargetTouchGoal-v1" in (r.output + str(r.exception))


def test_wilson_interval():
    lo, hi = sb3.wilson(45, 50)
    assert 0.78 < lo < 0.80 and 0.95 < hi < 0.97  # 90 % of 50: 78.6-95.7 %
    assert sb3.wilson(0, 50)[0] == 0.0 and sb3.wilson(50, 50)[1] == 1.0


@pytest.mark.train
@pytest.mark.xdist_group("her_run")
def test_policy_observes_a_default_env_as_its_own(her_run):
    """The learned assistance runs a baseline on the trainee's env (both tools, no velocities):
    what the policy sees there is exactly what its own env would show it."""
    import gymnasium as gym

    out, _ = her_run
    pol = sb3.load_policy(out)
    own = pol.env()
    trainee = gym.make("RoboScope/TargetTouchGoal-v1")
    o_own, _ = own.reset(seed=11)
    trainee.reset(seed=11)
    a = np.zeros(5, np.float32)
    a[:3] = (0.4, -0.3, 0.2)
    for _ in range(4):
        o_own, *_ = own.step(a)
        trainee.step(np.r_[a, np.zeros(5, np.float32)])
    seen = pol.observe(trainee.unwrapped)
    assert set(seen) == set(o_own) and all(np.array_equal(seen[k], o_own[k]) for k in seen)
    cmd = pol.command(trainee.unwrapped)
    assert cmd.shape == (10,) and np.array_equal(cmd[:5], pol.act(o_own)) and not cmd[5:].any()


@pytest.mark.train
def test_ppo_trains_saves_and_loads(tmp_path):
    """PPO's path (the whole actor-critic saved, a flat observation): the saved policy predicts
    what the trained one would."""
    b = sb3.Baseline(name="ppo_tiny", env_id="RoboScope/TargetTouch-v1",
                     env_kwargs={"tools": "left", "max_episode_steps": 60}, algo="ppo",
                     steps=64, net_arch=(16,), normalize=True, eval_every=64, curve_episodes=1, eval_episodes=1,
                     algo_kwargs={"n_steps": 32, "batch_size": 32, "n_epochs": 1})
    rec = sb3.train(b, tmp_path / "ppo", eval_episodes=1, progress=False, log=lambda s: None)
    assert rec["algo"] == "ppo" and rec["steps"] == 64 and not rec["stopped_early"]
    pol = sb3.load_policy(tmp_path / "ppo")
    env = pol.env()
    obs, _ = env.reset(seed=0)
    assert obs.ndim == 1 and pol.act(obs).shape == (5,)
    assert pol.command(env.unwrapped).shape == (10,)


def test_the_shipped_reach_baseline_reaches():
    """The SAC + HER policy shipped in policies/checkpoints (96 % of 50 seeded episodes when it was
    trained): loaded from its safetensors, it still reaches on unseen seeds."""
    from roboscope_gym.policies.evaluate import evaluate

    res = evaluate("TargetTouchGoal-v1", str(ROOT / "policies" / "checkpoints" / "sac_her_target_reach"), episodes=5,
                   seed=2_000_000)
    assert res["success_rate"] >= 0.6, res["success_rate"]
    assert res["mean"]["distance_m"] < 0.01


def test_the_shipped_tracking_baseline_tracks():
    """The SAC policy shipped for TrajectoryTracking (60 % of 50 seeded episodes under the 1.5 mm
    RMSE when it was trained, mean 1.45 mm): on unseen seeds it follows the whole path within a
    few millimetres (3 episodes here: 2 under the threshold, mean RMSE 1.37 mm when measured)."""
    from roboscope_gym.policies.evaluate import evaluate

    res = evaluate("TrajectoryTracking-v1", str(ROOT / "policies" / "checkpoints" / "sac_trajectory_tracking"),
                   episodes=3, seed=2_000_000)
    assert res["mean"]["path_done"] == 1.0
    assert res["mean"]["tracking_rmse_m"] < 0.0025, res["mean"]
    assert res["success_rate"] > 0.0


@pytest.mark.slow
@pytest.mark.train
def test_kill_stops_training_and_keeps_the_policy(tmp_path):
    """`kill` (SIGTERM) stops a run like Ctrl-C: what was learned is saved and evaluated."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, str(ROOT / "policies" / "sac_her_target_reach.py"), "--steps", "100000",
                          "--eval-every", "100", "--curve-episodes", "1", "--eval-episodes", "1", "--out", str(out),
                          "--no-progress"], env={**os.environ, "MUJOCO_GL": "egl"}, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    def points() -> int:  # the curve's points so far (a file being written counts as none yet)
        try:
            return len(json.loads((out / "curve.json").read_text()))
        except (OSError, ValueError):
            return 0

    t0 = time.time()
    while points() < 2:
        assert p.poll() is None and time.time() - t0 < 240, p.stdout.read() if p.poll() is not None else "too slow"
        time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log
    rec = json.loads((out / "baseline.json").read_text())
    assert rec["stopped_early"] and 100 <= rec["steps"] < 100_000 and rec["evaluation"]["episodes"] == 1
    assert "interrupted at" in log
    assert sb3.load_policy(out).act(sb3.load_policy(out).env().reset(seed=0)[0]).shape == (5,)
