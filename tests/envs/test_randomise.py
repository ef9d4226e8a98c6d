"""Domain randomisation (`config.DomainRandomisation`, `model.randomise`), the depth and
segmentation images, and the reward modes (sparse, normalised) of the environments."""

from __future__ import annotations

import math

import numpy as np
import pytest

import roboscope_gym  # noqa: F401
from roboscope_gym.config import DomainRandomisation
from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.model.randomise import ModelRandomiser
from roboscope_gym.model.scene import build_model
from roboscope_gym.tasks import REGISTRY, make_task

SIZE = (60, 80)


def _rollout(env: RoboScopeEnv, actions, seed: int = 3):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, *_ , info = env.step(a)
        out.append((obs, r, env.data.qpos.copy(), [e.rule for e in info["safety_events"]]))
    return out


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(np.array_equal(a, b))


ACTIONS = np.random.default_rng(0).uniform(-1, 1, (6, 10)).astype(np.float32)


def test_randomisation_off_is_todays_env_bit_for_bit():
    """Every knob off (the default, an all-zero config, an empty dict) makes no draw: the same
    observations, images, rewards and physics as an env made without the argument."""
    kw = dict(obs_type="pixels_agent_pos_state", image_size=SIZE)
    ref = _rollout(RoboScopeEnv("target_touch", **kw), ACTIONS)
    for off in (DomainRandomisation(), {}, None):
        env = RoboScopeEnv("target_touch", randomise=off, **kw)
        assert env.randomise is None
        assert _same(_rollout(env, ACTIONS), ref)
    on = RoboScopeEnv("target_touch", randomise=DomainRandomisation(colour=0.1), **kw)
    assert not _same(_rollout(on, ACTIONS), ref)  # the comparison can fail: a colour draw changes the images


def test_same_seed_same_draw_nominal_restored_and_placement_untouched():
    dr = DomainRandomisation.suggested()
    env = RoboScopeEnv("peg_transfer", randomise=dr)
    plain = RoboScopeEnv("peg_transfer")
    fields = ModelRandomiser.FIELDS

    def snapshot():
        return {f: getattr(env.model, f).copy() for f in fields}

    _, info5 = env.reset(seed=5)
    a = snapshot()
    assert set(info5["randomisation"]) == {*DomainRandomisation.MODEL_KNOBS, "action_latency"}
    env.reset(seed=6)
    b = snapshot()
    env.reset(seed=5)
    assert _same(snapshot(), a) and not _same(b, a)
    for f in ("cam_pos", "cam_fovy", "light_pos", "geom_rgba", "body_mass", "geom_friction"):
        assert not np.array_equal(a[f], getattr(plain.model, f)), f
    # one friction factor on the objects and the jaws: a jaw-ring contact's friction (the larger) scales by it
    k = float(info5["randomisation"]["friction"][0])
    jaw, ring = plain.model.geom("left/jaw_a").id, plain.model.geom("obj0_ring0").id
    assert np.allclose(a["geom_friction"][[jaw, ring]], plain.model.geom_friction[[jaw, ring]] * k, rtol=1e-12)
    assert np.array_equal(a["geom_friction"][plain.model.geom("port/left/rim_0").id],
                          plain.model.geom_friction[plain.model.geom("port/left/rim_0").id])
    # the task's placement draws are the same with and without randomisation
    plain.reset(seed=5)
    objs = [plain.model.body(f"obj{k}").id for k in range(6)]
    assert np.array_equal(env.data.xpos[objs], plain.data.xpos[objs])
    # the arms and the safety-relevant masses stay nominal; restore puts every field back
    arm = [env.model.body("left/forceps").id]
    assert np.array_equal(env.model.body_mass[arm], plain.model.body_mass[arm])
    env._randomiser.restore()
    fresh = build_model(objects=env.task.objects_xml())
    assert all(np.array_equal(getattr(env.model, f), getattr(fresh, f)) for f in fields)


def test_latency_commands_the_earlier_action_through_the_guard():
    """With a latency of 2 steps the env commands zeros, then the actions 2 steps late: bit for bit
    what an env without latency does given that delayed sequence, the guard's events included."""
    lat = RoboScopeEnv("target_touch", randomise=DomainRandomisation(action_latency=(2, 2)))
    plain = RoboScopeEnv("target_touch")
    delayed = np.concatenate([np.zeros((2, 10), np.float32), ACTIONS[:-2]])
    got, ref = _rollout(lat, ACTIONS), _rollout(plain, delayed)
    assert _same(got, ref)
    assert not _same(_rollout(plain, ACTIONS), ref)


def test_observation_noise_is_seeded_and_sized():
    dr = DomainRandomisation(agent_pos_noise=0.01, state_noise=0.002)
    env, plain = RoboScopeEnv("target_touch", randomise=dr), RoboScopeEnv("target_touch")
    o1, _ = env.reset(seed=1)
    o0, _ = plain.reset(seed=1)
    d = o1["agent_pos"] - o0["agent_pos"]
    assert 0.004 < d.std() < 0.02 and np.array_equal(env.data.qpos, plain.data.qpos)
    assert 0.0005 < (o1["environment_state"] - o0["environment_state"]).std() < 0.005
    assert np.array_equal(env.reset(seed=1)[0]["agent_pos"], o1["agent_pos"])


def test_randomisation_refused_where_it_cannot_work():
    with pytest.raises(ValueError, match="simulation only"):
        RoboScopeEnv("target_touch", backend="ur", randomise=DomainRandomisation(mass=0.1))
    with pytest.raises(ValueError, match="friction must be a finite number >= 0"):
        DomainRandomisation(friction=-0.1)
    with pytest.raises(ValueError, match="mass is a fraction below 1"):
        DomainRandomisation(mass=1.0)
    with pytest.raises(ValueError, match="action_latency must be a"):
        DomainRandomisation(action_latency=(3, 1))
    with pytest.raises(ValueError, match=r"randomise:.*unexpected keyword argument 'gravity'"):
        RoboScopeEnv("target_touch", randomise={"gravity": 1.0})
    with pytest.raises(TypeError, match="randomise must be a"):
        RoboScopeEnv("target_touch", randomise=0.1)


# --- depth and segmentation -------------------------------------------------------------------------


def _rays(env: RoboScopeEnv, cam: str):
    """Each pixel's ray in the world (h, w, 3) and the camera's axis and position."""
    h, w = env.image_size
    c = env.model.camera(cam).id
    R = env.data.cam_xmat[c].reshape(3, 3)
    f = (h / 2) / math.tan(math.radians(env.model.cam_fovy[c]) / 2)
    v, u = np.mgrid[0:h, 0:w] + 0.5
    d_cam = np.stack([(u - w / 2) / f, -(v - h / 2) / f, -np.ones_like(u)], axis=-1)
    return d_cam @ R.T, -R[:, 2], env.data.cam_xpos[c].copy(), f, R


def test_depth_and_segmentation_images():
    env = RoboScopeEnv("target_touch", obs_type="pixels", cameras=("endoscope", "stereo_left"), image_size=(120, 160),
                       depth=True, segmentation=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    names = env.segmentation_names
    assert names[:7] == ("background", "table", "box", "left_arm", "right_arm", "left_tool", "right_tool")
    for cam in ("endoscope", "stereo_left"):
        depth, seg = obs["depth"][cam], obs["segmentation"][cam]
        assert depth.shape == (120, 160) and depth.dtype == np.float32 and seg.dtype == np.uint8
        # the floor: where a pixel's ray meets the floor well inside the box, the depth is the distance
        # to it along the optical axis (m)
        rays, axis, eye, f, R = _rays(env, cam)
        g = env.model.geom("box/floor").id
        top = env.data.geom_xpos[g][2] + env.model.geom_size[g][2]
        t = (top - eye[2]) / rays[..., 2]
        hit = eye + t[..., None] * rays
        inside = (np.abs(hit[..., 0]) < 0.13) & (np.abs(hit[..., 1]) < 0.08) & (seg == names.index("box"))
        assert inside.sum() > 0.2 * inside.size
        want = t * (rays @ axis)
        err = np.abs(depth - want)[inside]
        assert np.quantile(err, 0.99) < 0.001, (cam, np.quantile(err, [0.5, 0.99]))
        # a point on the left tool's shaft, 3 cm above its tip, is labelled the left tool
        p = env.tool_tip(0) - 0.03 * env.tool_axis(0)
        pc = R.T @ (p - eye)
        col, row = int(160 / 2 + f * pc[0] / -pc[2]), int(120 / 2 - f * pc[1] / -pc[2])
        assert names[seg[row, col]] == "left_tool", (cam, names[seg[row, col]])
        assert names.index("target_0") in seg  # the task's objects have their own labels
    # the colour images are today's: drawing depth and segmentation leaves them as they were
    plain = RoboScopeEnv("target_touch", obs_type="pixels", cameras=("endoscope", "stereo_left"),
                         image_size=(120, 160))
    assert _same(plain.reset(seed=0)[0]["pixels"], obs["pixels"])


def test_depth_and_segmentation_options_checked():
    with pytest.raises(ValueError, match="needs an obs_type with pixels"):
        RoboScopeEnv("target_touch", depth=True)
    with pytest.raises(ValueError, match="pinhole cameras"):
        RoboScopeEnv("target_touch", obs_type="pixels", cameras="endoscope_fisheye", segmentation=True)
    with pytest.raises(ValueError, match="depth must be True or False"):
        RoboScopeEnv("target_touch", obs_type="pixels", depth=1)


# --- reward modes ----------------------------------------------------------------------------------------


def test_every_task_of_the_package_has_a_reward_scale():
    for spec in REGISTRY.values():
        if spec.task.startswith("roboscope_gym."):
            s = make_task(spec.name).reward_scale
            assert isinstance(s, float) and s > 0, spec.name


def test_normalised_and_sparse_rewards():
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (5, 10)).astype(np.float32)
    dense = [r for _, r, *_ in _rollout(RoboScopeEnv("tissue_press"), acts)[1:]]
    norm = [r for _, r, *_ in _rollout(RoboScopeEnv("tissue_press", reward_mode="normalised"), acts)[1:]]
    scale = make_task("tissue_press").reward_scale
    assert min(abs(r) for r in dense) > 5  # TissuePress's dense steps are large ...
    assert norm == [float(np.clip(r / scale, -1, 1)) for r in dense]  # ... normalised by its scale
    assert all(-1 <= r <= 1 for r in norm) and min(abs(r) for r in norm) > 0.3
    small = RoboScopeEnv("tissue_press", reward_mode="normalised")
    small.task.reward_scale = 1.0  # a scale far under the steps' size: every step is clipped to -1
    assert [r for _, r, *_ in _rollout(small, acts)[1:]] == [-1.0] * 5
    sparse = _rollout(RoboScopeEnv("tissue_press", reward_mode="sparse"), acts)[1:]
    assert [r for _, r, *_ in sparse] == [0.0] * 5  # no success in 5 random steps
    # a reach whose success radius holds the tip from the start: success at once, reward 1
    reach = RoboScopeEnv("target_reach", reward_mode="sparse", task_kwargs={"success_radius": 0.05})
    for seed, reached in ((2, True), (0, False)):  # the target 4.2 cm from the tip, then 8.0 cm
        reach.reset(seed=seed)
        assert (np.linalg.norm(reach.tool_tip(0) - reach.task.goal) < 0.05) == reached
        _, r, _, _, info = reach.step(np.zeros(10, np.float32))
        assert (r, info["is_success"]) == ((1.0, True) if reached else (0.0, False))
    with pytest.raises(ValueError, match="unknown reward_mode 'shaped'"):
        RoboScopeEnv("tissue_press", reward_mode="shaped")


def test_randomised_env_pickles_and_the_goal_env_refuses_what_it_cannot_take():
    import pickle

    import gymnasium as gym

    dr = DomainRandomisation(colour=0.05, action_latency=(1, 1))
    env = RoboScopeEnv("target_touch", randomise=dr)
    copy = pickle.loads(pickle.dumps(env))  # vector envs' workers get their env this way
    assert copy.randomise == dr
    assert _same(_rollout(copy, ACTIONS[:2]), _rollout(env, ACTIONS[:2]))
    for kw, what in (({"reward_mode": "sparse"}, "reward_mode='sparse' is for the plain envs"),
                     ({"randomise": DomainRandomisation(state_noise=0.001)}, "no observation noise")):
        with pytest.raises(ValueError, match=what):
            gym.make("RoboScope/TargetTouchGoal-v1", **kw)


def test_action_latency_is_refused_with_goal_actions_by_name():
    with pytest.raises(ValueError, match="action_latency is modelled for action_mode='rate' only"):
        RoboScopeEnv("target_touch", obs_type="state", action_mode="absolute",
                     randomise=DomainRandomisation(action_latency=(1, 2)))
