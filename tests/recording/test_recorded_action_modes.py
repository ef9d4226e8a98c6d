"""A recording trains any action mode: the tool targets it stores, replay in each mode, and
`roboscope datasets convert-actions`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app
from roboscope_gym.dataset.convert import ACTIONS_META, RATE_FEATURE, convert_actions, converted_actions
from roboscope_gym.dataset.durability import episode_columns
from roboscope_gym.dataset.writer import RecordingError, open_dataset
from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.rcm.action import TARGET_NAMES
from roboscope_gym.recording.replay import replay_in_mode
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.teleop.devices.policy import expert_device

pytestmark = pytest.mark.xdist_group("action_modes")  # one recording for the module's tests

TASK = "target_touch"
#: the joints' largest difference (rad) between the recording and its replay in the absolute or delta
#: mode: measured 5.3e-6 over this 1.5 s episode (2.0e-5 over a 4 s one with a floor touch, whose
#: force block may begin a control tick apart); a straight line per step instead of the rate's
#: ramp (`rcm.system._seek_point`) measured 1.3e-5 here
REPLAY_TOLERANCE = 1e-5


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("modes") / "touch"
    cfg = SessionConfig(task=TASK, root=root, episodes=1, device="expert", realtime=False, episode_time_s=1.5,
                        cameras=())
    env = make_env(cfg)
    record_session(cfg, expert_device(env), env=env)
    return root


def _columns(root: Path, *names: str) -> dict:
    return episode_columns(root, 0, names)


def test_every_frame_stores_the_tool_targets_before_and_after_its_step(recorded):
    c = _columns(recorded, "tool.target", "tool.next_target", "tool.pose")
    assert c["tool.target"].shape == (38, 10)
    assert np.array_equal(c["tool.target"][1:], c["tool.next_target"][:-1])  # the next frame's observation
    env = RoboScopeEnv(TASK)
    env.reset(seed=0)
    assert np.array_equal(c["tool.target"][0], env.tool_targets().astype(np.float32))  # the reset's
    moved = [k for k in range(10) if k % 5 != 4]  # (closed jaws stop short of their squeezing target)
    assert np.abs(c["tool.pose"] - c["tool.target"])[:, moved].max() < 1e-3  # measured: the tools follow
    assert np.ptp(c["tool.next_target"][:, 0]) > 0.005  # the expert moved the left tool's depth


@pytest.mark.parametrize("mode,horizon", [("rate", 1), ("absolute", 1), ("delta", 1), ("delta", 7), ("delta", 0)])
def test_each_action_mode_replays_the_recording_to_the_same_joints(recorded, mode, horizon):
    r = replay_in_mode(recorded, 0, mode, horizon)
    assert r["frames"] == 38
    if mode == "rate":
        assert r["max_joint_error_rad"] == 0.0  # the tick commands themselves: bit for bit
    else:
        assert 0.0 < r["max_joint_error_rad"] < REPLAY_TOLERANCE
        assert r["max_state_error"] < 1e-5  # the task's state (m): the tips, the target from the tip


def test_converted_actions_follow_their_definition():
    target = np.arange(30, dtype=float).reshape(6, 5).repeat(2, axis=1)
    nxt = target + 100
    assert np.array_equal(converted_actions(target, nxt, "absolute"), nxt)
    d = converted_actions(target, nxt, "delta", 4)
    assert np.array_equal(d[:4], nxt[:4] - target[0]) and np.array_equal(d[4:], nxt[4:] - target[4])
    assert np.array_equal(converted_actions(target, nxt, "delta", 0), nxt - target[0])
    with pytest.raises(ValueError, match="absolute or delta"):
        converted_actions(target, nxt, "rate")


def test_convert_actions_writes_a_dataset_lerobot_loads_that_replays_in_its_mode(recorded, tmp_path):
    out = tmp_path / "touch_delta"
    res = CliRunner().invoke(app, ["datasets", "convert-actions", str(recorded), "--to", "delta", "--horizon", "5",
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "38 frames, delta actions, horizon 5" in res.output
    assert json.loads((out / ACTIONS_META).read_text())["delta_horizon"] == 5
    ds, src = open_dataset(out), open_dataset(recorded)
    assert ds.meta.features["action"]["names"] == list(TARGET_NAMES)
    new, old = ds.hf_dataset.with_format("numpy")[:], src.hf_dataset.with_format("numpy")[:]
    action = np.stack(new["action"])
    assert np.array_equal(np.stack(new[RATE_FEATURE]), np.stack(old["action"]))  # the recorded rates kept
    assert np.allclose(ds.meta.stats["action"]["mean"], action.mean(axis=0), atol=1e-6)  # statistics recomputed
    assert np.array_equal(np.stack(new["observation.state"]), np.stack(old["observation.state"]))
    # the converted dataset's own actions drive an env of its mode to the recorded joints
    env = RoboScopeEnv(TASK, action_mode="delta", delta_horizon=5)
    env.reset(seed=0)
    err = 0.0
    for t, a in enumerate(action):
        err = max(err, float(np.abs(env.agent_pos() - np.stack(old["observation.state"])[t]).max()))
        env.step(a)
    assert err < REPLAY_TOLERANCE
    # bad input: named
    with pytest.raises(RecordingError, match="delta actions already"):
        convert_actions(out, "absolute", tmp_path / "again")
    with pytest.raises(RecordingError, match="already exists"):
        convert_actions(recorded, "absolute", out)
    res = CliRunner().invoke(app, ["datasets", "convert-actions", str(recorded), "--to", "joints", "--out",
                                   str(tmp_path / "x")])
    assert res.exit_code == 2 and "absolute" in res.output and not (tmp_path / "x").exists()
