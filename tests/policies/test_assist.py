"""Learned assistance (`roboscope_gym.policies.assist`): shared control's blend and its trainee-wins
rule, haptic guidance's force and its limits, the ghost's forecast and drawing, the env wrapper,
and assistance off being bit-identical to no assistance."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import roboscope_gym  # noqa: F401
from roboscope_gym.assessment.synthetic import SyntheticTrainee, sample_subject
from roboscope_gym.policies.assist import (
    OPPOSE_MIN, AssistedEnv, Assistance, ExpertPolicy, Forecaster, blend, ghost_response, guidance_force,
    hand_response, project)


def _trainee(env, seed):
    base = env.unwrapped
    tr = SyntheticTrainee(sample_subject("novice", 4))
    tr.reset(base.view, base.task, seed)
    return lambda: tr(base.view, base.task, None)


def test_assistance_off_is_bit_identical_to_no_assistance():
    plain = gym.make("RoboScope/TargetTouch-v1")
    assisted = AssistedEnv(gym.make("RoboScope/TargetTouch-v1"), "expert", Assistance(mode="off"))
    o1, i1 = plain.reset(seed=9)
    o2, i2 = assisted.reset(seed=9)
    t1, t2 = _trainee(plain, 9), _trainee(assisted, 9)
    for _ in range(60):
        a1, a2 = t1(), t2()
        assert np.array_equal(a1, a2)
        o1, r1, te1, tr1, i1 = plain.step(a1)
        o2, r2, te2, tr2, i2 = assisted.step(a2)
        assert r1 == r2 and te1 == te2 and tr1 == tr2
        assert all(np.array_equal(o1[k], o2[k]) for k in o1)
        assert np.array_equal(plain.unwrapped.data.qpos, assisted.unwrapped.data.qpos)
        assert np.array_equal(plain.unwrapped.data.qvel, assisted.unwrapped.data.qvel)
        assert i2["assist"] == {"mode": "off", "authority": 0.5}
        assert i1["metrics"] == i2["metrics"] and i1["reward_terms"] == i2["reward_terms"]
    assert assisted.assistant._forecaster is None  # the policy was never asked


def test_blend_and_the_trainee_wins_when_pushing_against():
    trainee = np.zeros(10)
    policy = np.zeros(10)
    trainee[0:5] = (0.6, 0.0, 0.0, 0.2, 1.0)  # left: in, some roll, closing the jaws
    policy[0:5] = (0.2, 0.4, 0.0, 0.0, -1.0)  # the policy would open them
    out, won = blend(trainee, policy, 0.5)
    assert np.allclose(out[0:4], [0.4, 0.2, 0.0, 0.1]) and out[4] == 1.0 and not won.any()  # jaws: the trainee's
    assert np.array_equal(blend(trainee, policy, 0.0)[0], trainee)
    assert np.allclose(blend(trainee, policy, 1.0)[0][:4], policy[:4])
    # pushing against: the trainee's motion opposes the policy's -> the trainee's command, unblended
    trainee[5:8] = (0.0, -0.5, 0.0)
    policy[5:8] = (0.0, 0.8, 0.1)
    out, won = blend(trainee, policy, 0.9)
    assert won.tolist() == [False, True] and np.array_equal(out[5:10], trainee[5:10])
    # a trainee barely touching the keys does not override (below OPPOSE_MIN): the assistant helps
    trainee[5:8] = (0.0, -0.5 * OPPOSE_MIN, 0.0)
    assert not blend(trainee, policy, 0.9)[1][1]


def test_guidance_force_points_at_the_path_within_the_touch_limit():
    path = np.zeros((25, 2, 3))
    path[:, 0] = [0.01, 0.0, 0.0]
    path[:, 1] = [0.0, 0.001, 0.0]
    f = guidance_force(path, np.zeros((2, 3)), 8, gain=100.0, limit=0.5)
    assert np.allclose(f[0], [0.5, 0.0, 0.0])  # 1 N asked, clamped to 0.5 N
    assert np.allclose(f[1], [0.0, 0.1, 0.0])  # 100 N/m x 1 mm
    with pytest.raises(ValueError, match="Touch's continuous force"):
        Assistance(mode="haptic", haptic_limit=2.0)
    with pytest.raises(ValueError, match="unknown assistance mode 'autopilot'"):
        Assistance(mode="autopilot")
    with pytest.raises(ValueError, match="authority must be a number in"):
        Assistance(mode="shared", authority=1.5)


def test_forecast_is_the_policy_run_ahead_and_touches_nothing():
    env = gym.make("RoboScope/TargetTouchGoal-v1").unwrapped
    env.reset(seed=4)
    pol = ExpertPolicy("target_reach")
    for _ in range(3):
        env.step(pol.command(env))
    qpos, t = env.data.qpos.copy(), env.runtime.elapsed
    path = Forecaster(env).forecast(env, pol, 25)
    assert np.array_equal(env.data.qpos, qpos) and env.runtime.elapsed == t  # the trainee's env untouched
    real = []
    for _ in range(25):
        env.step(pol.command(env))
        real.append([env.tool_tip(0), env.tool_tip(1)])
    assert np.abs(np.array(real) - path).max() < 1e-5  # m: the same run, on a copy


def test_projection_lands_on_the_goal_marker():
    env = gym.make("RoboScope/TargetTouchGoal-v1", obs_type="pixels", image_size=(240, 320)).unwrapped
    obs, _ = env.reset(seed=2)
    img = obs["pixels_endoscope"]
    col, row = np.round(project(env, "endoscope", env.task.goal[None], (240, 320))[0]).astype(int)
    r, g, b = img[row, col].astype(int)
    assert g > r + 40 and g > b + 40  # the green goal sphere is where the projection says


def test_modes_switch_during_an_episode_and_info_says_which():
    env = AssistedEnv(gym.make("RoboScope/TargetTouchGoal-v1", obs_type="pixels", image_size=(96, 128)),
                      "expert", Assistance(mode="shared", authority=0.7))
    env.reset(seed=1)
    act = _trainee(env, 1)
    _, _, _, _, info = env.step(act())
    assert info["assist"]["mode"] == "shared" and info["assist"]["policy_action"].shape == (10,)
    env.set_assistance(env.assistance.with_mode("haptic"))
    _, _, _, _, info = env.step(act())
    assert info["assist"]["force"].shape == (2, 3) and np.linalg.norm(info["assist"]["force"], axis=1).max() <= 0.5 + 1e-12
    env.set_assistance(env.assistance.with_mode("ghost"))
    obs, _, _, _, info = env.step(act())
    assert info["assist"]["path"].shape == (25, 2, 3)
    with pytest.raises(ValueError, match="tools='both'"):
        AssistedEnv(gym.make("RoboScope/TargetTouch-v1", tools="left"))


def test_response_models():
    env = gym.make("RoboScope/TargetTouch-v1").unwrapped
    env.reset(seed=0)
    a = np.zeros(10)
    a[0:3] = (0.0, 0.5, 0.0)
    assert np.array_equal(hand_response(a, np.zeros((2, 3)), env), a)
    pushed = hand_response(a, np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]), env)
    assert pushed[1] > a[1] and np.array_equal(pushed[5:], a[5:])  # box +x: the left tool's "right"
    path = np.repeat(np.array([[env.tool_tip(0) + [0.0, 0.0, -0.01], env.tool_tip(1)]]), 25, axis=0)
    turned = ghost_response(a, path, env, uptake=0.5)
    assert np.isclose(np.linalg.norm(turned[0:3]), 0.5) and not np.allclose(turned[0:3], a[0:3])


class _Keys:
    """A device that holds one command and raises the given events on its first poll."""

    def __new__(cls, action, events):
        from roboscope_gym.teleop.device import DeviceInput, InputDevice

        class Keys(InputDevice):
            name = "keyboard"

            def __init__(self):
                self.events = list(events)

            def poll(self, view=None):
                import time

                ev, self.events = tuple(self.events), []
                return DeviceInput(np.asarray(action, float), time.perf_counter(), 0.0, events=ev)

        return Keys()


def test_assisted_device_switches_on_its_keys_and_keeps_the_trainees_command():
    from roboscope_gym.policies.assist import ASSIST_MODE, AUTHORITY_UP, AssistedDevice

    env = gym.make("RoboScope/TargetTouchGoal-v1").unwrapped
    env.reset(seed=0)
    a = np.zeros(10)
    a[0:3] = (0.0, 0.6, 0.0)
    dev = AssistedDevice(_Keys(a, [ASSIST_MODE, AUTHORITY_UP, AUTHORITY_UP, "next"]), env, "expert",
                         Assistance(mode="off", authority=0.5))
    dev.observe({})
    inp = dev.poll()
    assert dev.settings.mode == "shared" and dev.settings.authority == pytest.approx(0.7)
    assert inp.events == ("next",)  # the recorder's own events pass, the assistance's are taken
    assert np.array_equal(dev.trainee_action, a)
    dev.observe({})  # the next env step: the policy's suggestion for it
    inp = dev.poll()
    suggestion = dev.assistant.suggestion
    expected, _ = blend(a, suggestion, 0.7)
    assert np.allclose(inp.action, expected) and np.array_equal(dev.trainee_action, a)


def test_the_window_shows_the_blend_who_moves_each_tool():
    """Shared control's line in the window: per tool the assistant's and the trainee's shares of
    the blended motion, "yours" where the trainee pushes against it, "still" where nothing moves."""
    from roboscope_gym.policies.assist import blend_text
    from roboscope_gym.teleop.window import ASSIST_COLOR, overlay_lines

    trainee, policy = np.zeros(10), np.zeros(10)
    trainee[0:3] = (0.0, 0.2, 0.0)
    policy[0:3] = (0.0, 0.6, 0.0)  # the same way, 3x as fast: at authority 0.5 the assistant gives 75 %
    assert blend_text(trainee, policy, 0.5) == "shared control 0.5   left: assistant 75 % / you 25 %   right: still"
    assert "left: assistant 50 % / you 50 %" in blend_text(trainee, policy, 0.25)  # 0.75 x 0.2 = 0.25 x 0.6
    trainee[5:8], policy[5:8] = (0.5, 0.0, 0.0), (-0.4, 0.0, 0.0)  # the right tool: pushed against the assistant
    assert blend_text(trainee, policy, 0.9).endswith("right: yours (against the assistant)")
    lines = overlay_lines({"status": "target_touch", "assist": blend_text(trainee, policy, 0.5), "help": ["F5"]})
    assert (blend_text(trainee, policy, 0.5), ASSIST_COLOR) in lines and lines[-1] == ("F5", (160, 160, 160))


def test_the_session_overlay_has_the_blend_in_shared_control_only():
    from roboscope_gym.policies.assist import AssistedDevice
    from roboscope_gym.recording import session as sess
    from roboscope_gym.recording.session import SessionConfig, make_env
    from roboscope_gym.teleop.window import SafetyPanel

    cfg = SessionConfig(task="target_touch", root="unused", cameras=(), device="keyboard")
    env = make_env(cfg)
    env.reset(seed=0)
    a = np.zeros(10)
    a[0:3] = (0.0, 0.6, 0.0)
    dev = AssistedDevice(_Keys(a, []), env, "expert", Assistance(mode="shared", authority=0.5))
    dev.observe({})
    dev.poll()
    _, _, _, _, info = env.step(np.zeros(10))
    frame = type("F", (), {"info": info})()
    over = sess._overlay(env, frame, 0, cfg, SafetyPanel(), dev)
    assert over["assist"].startswith("shared control 0.5   left: ") and "right: " in over["assist"]
    dev.assistant.set(dev.settings.with_mode("ghost"))
    assert "assist" not in sess._overlay(env, frame, 0, cfg, SafetyPanel(), dev)
    env.close()


def test_an_assisted_recording_stores_the_mode_authority_and_trainee_command(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from roboscope_gym.teleop.devices.policy import expert_device
    from roboscope_gym.dataset.writer import read_episode_info
    from roboscope_gym.recording.session import SessionConfig, make_env, record_session

    root = tmp_path / "assisted"
    cfg = SessionConfig(task="target_reach", root=root, episodes=1, device="expert", realtime=False, cameras=(),
                        vcodec="h264", episode_time_s=1.2, assistance=Assistance(mode="shared", authority=0.25),
                        assist_policy="expert")
    env = make_env(cfg)
    record_session(cfg, expert_device(env), env=env)
    from roboscope_gym.dataset.video import video_backend

    ds = LeRobotDataset("local/assisted", root=root, video_backend=video_backend())
    assert {"assist.mode", "assist.authority", "assist.trainee_action"} <= set(ds.features)
    f = ds[3]
    assert int(f["assist.mode"].reshape(-1)[0]) == 1 and float(f["assist.authority"].reshape(-1)[0]) == pytest.approx(0.25)
    assert f["assist.trainee_action"].shape == (10,)
    line = read_episode_info(root)[0]
    assert line["assistance"]["policy"] == "expert" and line["assistance"]["frames_by_mode"] == {"shared": 30}
    # an unassisted recording has none of it
    plain = SessionConfig(task="target_reach", root=tmp_path / "plain", episodes=1, device="expert", realtime=False,
                          cameras=(), vcodec="h264", episode_time_s=0.4)
    env = make_env(plain)
    record_session(plain, expert_device(env), env=env)
    assert not any(k.startswith("assist.mode") for k in LeRobotDataset("local/plain", root=tmp_path / "plain",
                                                                          video_backend=video_backend()).features)
    assert read_episode_info(tmp_path / "plain")[0]["assistance"] is None
    # the assessment labels assisted work and does not count it as the trainee's own (it had a group
    # of its own, "anonymous (assisted)"; now it is in the trainee's rows, labelled, left out of the figures)
    from roboscope_gym.assessment.episode import load_many
    from roboscope_gym.assessment.report import build_report

    eps = {e.source: e for e in load_many([root, tmp_path / "plain"])}
    assert eps[str(root)].assisted and not eps[str(tmp_path / "plain")].assisted
    assert eps[str(root)].not_own == ["driven by the scripted expert", "with learned assistance (expert)"]
    (group,) = build_report([root, tmp_path / "plain"]).groups
    assert group.trainee == "anonymous" and group.own == []
    assert {a.ep.source: a.not_own for a in group.attempts}[str(root)][-1] == "with learned assistance (expert)"


def test_the_benefit_bench_on_a_tiny_budget(tmp_path):
    """`roboscope bench assist`'s core: paired episodes per condition, figures with intervals,
    differences from off, the plot and the partial file after each level."""
    from roboscope_gym.bench import assist

    res = assist.bench_assistance("target_reach", "expert", ("novice",), subjects=1, episodes_per_subject=2,
                                  partial=tmp_path / "p.json")
    s = res["levels"]["novice"]["summary"]
    assert set(s) == set(assist.CONDITIONS) and all(s[c]["episodes"] == 2 for c in s)
    assert "diff_vs_off" not in s["off"]["time_s"] and "diff_vs_off" in s["shared"]["time_s"]
    rows = res["levels"]["novice"]["episodes"]
    assert [r["seed"] for r in rows["off"]] == [r["seed"] for r in rows["ghost"]]  # paired: the same episodes
    d = np.array([r["time_s"] for r in rows["shared"]]) - np.array([r["time_s"] for r in rows["off"]])
    assert s["shared"]["time_s"]["diff_vs_off"]["mean"] == pytest.approx(d.mean())
    assert all(0.0 <= r["success"] <= 1.0 and r["path_m"] > 0 for c in rows for r in rows[c])
    assert json.loads((tmp_path / "p.json").read_text())["partial"] is True
    assist.plot(res, tmp_path / "b.png")
    assert (tmp_path / "b.png").stat().st_size > 5000


def _touch_act(folder, n_action_steps: int):
    """A tiny untrained state-only ACT checkpoint for TargetTouch (14 joints, 14 task numbers)."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from testing_helpers import save_act

    torch.manual_seed(0)
    cfg = ACTConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (14,)),
                        "observation.environment_state": PolicyFeature(FeatureType.ENV, (14,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (10,))},
        device="cpu", push_to_hub=False, pretrained_backbone_weights=None, dim_model=32, n_heads=2,
        dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1, use_vae=False, chunk_size=5,
        n_action_steps=n_action_steps)
    stats = {"observation.state": {"mean": torch.zeros(14), "std": torch.ones(14)},
             "observation.environment_state": {"mean": torch.zeros(14), "std": torch.full((14,), 0.05)},
             "action": {"mean": torch.zeros(10), "std": torch.full((10,), 0.5)}}
    return save_act(folder, cfg, stats)


def test_a_lerobot_checkpoint_is_the_shared_control_partner(tmp_path):
    """A LeRobot checkpoint imitated from recordings as the assistant's policy: it acts on the
    trainee's env as `roboscope eval` runs it (the same action from the same state), a forecast
    (the ghost) leaves its action queue as it was, and shared control blends its command."""
    from pathlib import Path

    from roboscope_gym.policies.assist import Assistant, CheckpointPolicy, load_policy
    from roboscope_gym.policies.evaluate import _checkpoint_agent

    shipped = Path(__file__).parents[2] / "policies" / "checkpoints" / "act_target_touch_25demos"
    pol = load_policy(shipped, "target_touch")
    assert isinstance(pol, CheckpointPolicy) and pol.name == "act_target_touch_25demos"
    env = gym.make("RoboScope/TargetTouch-v1").unwrapped
    ev_env, act, ev_reset = _checkpoint_agent("RoboScope/TargetTouch-v1", shipped)
    env.reset(seed=5)
    obs, _ = ev_env.reset(seed=5)
    pol.reset()
    ev_reset()
    for _ in range(8):  # the shipped policy re-plans every step: its action from the same state is eval's
        a, b = pol.command(env), act(obs)
        assert np.allclose(a, b, atol=1e-6), (a, b)
        env.step(a)
        obs, *_ = ev_env.step(b)
    assert np.abs(a).max() > 0.05  # it commands something
    ev_env.close()

    # a policy that executes 5 actions of each chunk: a forecast between its steps changes nothing
    queued = CheckpointPolicy(_touch_act(tmp_path / "q" / "pretrained_model", 5), "target_touch")
    twin = CheckpointPolicy(tmp_path / "q" / "pretrained_model", "target_touch")
    env.reset(seed=6)
    queued.reset()
    twin.reset()
    fc = Forecaster(env)
    for k in range(7):
        if k in (2, 3):
            fc.forecast(env, queued, 6)  # 6 steps ahead: past the queue's end, a new chunk drawn on the copy
        a, b = queued.command(env), twin.command(env)
        assert np.array_equal(a, b), k
        env.step(a)

    # shared control: the blend of the trainee's command and the checkpoint's
    env.reset(seed=7)
    assistant = Assistant(env, pol, Assistance(mode="shared", authority=0.5))
    assistant.reset()
    trainee = np.zeros(10)
    sent, info = assistant.apply(trainee)
    assert np.allclose(sent[[0, 1, 2, 3, 5, 6, 7, 8]], 0.5 * info["policy_action"][[0, 1, 2, 3, 5, 6, 7, 8]])


def test_a_checkpoint_partner_is_refused_where_it_cannot_help(tmp_path):
    from roboscope_gym.policies.assist import load_policy

    ckpt = _touch_act(tmp_path / "pretrained_model", 1)
    card = ckpt / "roboscope.json"
    card.write_text(json.dumps({"task": "TargetTouch-v1", "action_mode": "absolute"}))
    with pytest.raises(ValueError, match="trained on absolute actions .* blends rate commands"):
        load_policy(ckpt, "target_touch")
    card.unlink()
    data = tmp_path / "data"
    (data / "meta").mkdir(parents=True)
    (data / "meta" / "roboscope_episodes.jsonl").write_text(json.dumps({"episode_index": 0, "task": "peg_transfer"}))
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(data)}}))
    with pytest.raises(ValueError, match="a recording of peg_transfer, not target_touch"):
        load_policy(ckpt, "target_touch")
    (ckpt / "train_config.json").unlink()
    env = gym.make("RoboScope/PegTransfer-v1").unwrapped  # 13 task numbers, not TargetTouch's 14
    env.reset(seed=0)
    from roboscope_gym.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="observation.environment_state"):
        load_policy(ckpt, "peg_transfer").command(env)
    with pytest.raises(ValueError, match="a LeRobot checkpoint folder"):
        load_policy(tmp_path / "nothing", "target_touch")
