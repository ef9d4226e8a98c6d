"""The peg transfer's time bound (tasks/peg_transfer/bounds.py) against a hand calculation, and the scripted
expert's measured time above it."""

import math

import gymnasium as gym
import pytest

from roboscope_gym.tasks.peg_transfer.bounds import jaw_stroke_to_grip, peg_transfer_time_bound, rest_to_rest_time
from roboscope_gym.tasks import make_expert


def test_rest_to_rest_moves():
    # 25 mm at up to 52 mm/s and 0.1 m/s^2 never reaches full speed: accelerate 12.5 mm, brake 12.5 mm
    assert rest_to_rest_time(0.025, 0.052, 0.1) == pytest.approx(1.0)
    # 100 mm at up to 20 mm/s: 0.2 s to full speed and 0.2 s to stop (2 mm each), 96 mm at full speed
    assert rest_to_rest_time(0.1, 0.02, 0.1) == pytest.approx(0.2 + 0.096 / 0.02 + 0.2)
    assert rest_to_rest_time(0.0, 0.02, 0.1) == 0.0


def test_one_object_one_way_by_hand():
    b = peg_transfer_time_bound(n_objects=1, round_trip=False, jaw_stroke=1.0)
    v = math.sqrt(3) * 0.030  # m/s: 30 mm/s on each of the three tip axes at speed 1.0
    path = 0.025 + 0.070 + 0.0015  # m: up the 25 mm peg, across the 70 mm between the closest pegs, 1.5 mm down
    move = path / v + v / 0.1  # reaches full speed (path > v^2 / a = 27 mm)
    roll = (math.pi / 2) / 1.5 + 1.5 / 10.0  # 90 degrees at 1.5 rad/s, 0.15 s to reach that rate
    jaws = 4 * 0.5  # giver grips, taker grips, giver lets go, taker lets go: full strokes of 0.5 s
    assert b["path_out_m"] == pytest.approx(path)
    assert b["total_s"] == pytest.approx(roll + move + jaws)
    assert b["turnaround_s"] == 0.0 and b["transfers"] == 1


def test_the_full_task_adds_the_way_back_and_the_turn():
    b = peg_transfer_time_bound()
    stroke = (math.asin(1.1 / 15) - math.asin(0.6 / 15)) / (0.6 + 0.15)  # tips 0.5 mm clear of the 1.2 mm fin
    assert jaw_stroke_to_grip() == pytest.approx(stroke)
    v = math.sqrt(3) * 0.030
    back = 0.0015 + 0.070 + 0.0015
    assert b["transfers"] == 12 and b["turnaround_s"] == pytest.approx(1.0)  # 25 mm between pegs on a side
    assert b["object_moves_s"] == pytest.approx(6 * (0.0965 / v + v / 0.1) + 6 * (back / v + v / 0.1))
    assert b["jaws_s"] == pytest.approx(48 * stroke * 0.5)
    assert b["total_s"] == pytest.approx(b["roll_in_s"] + b["object_moves_s"] + b["jaws_s"] + b["turnaround_s"])
    assert peg_transfer_time_bound(jaw_stroke=1.0)["total_s"] > b["total_s"]
    with pytest.raises(ValueError, match="n_objects"):
        peg_transfer_time_bound(n_objects=0)


def test_the_expert_takes_longer_than_the_bound():
    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False})
    expert = make_expert("peg_transfer")
    u = env.unwrapped
    obs, info = env.reset(seed=7331)
    expert.reset(u.view, u.task)
    steps = 0
    while True:
        obs, r, term, trunc, info = env.step(expert(u.view, u.task, obs))
        steps += 1
        if term or trunc:
            break
    assert info["is_success"]
    assert steps * u.dt > peg_transfer_time_bound(n_objects=1, round_trip=False)["total_s"]
