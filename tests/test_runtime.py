"""The trainer runtime on its own, without a Gymnasium env: the command path on the sim backend, a
step's record (events, measured stop, force peaks, clock, tips' velocities), the checks of its
arguments, and a copy that steps without touching the original."""

from __future__ import annotations

import numpy as np
import pytest

from roboscope_gym.runtime import ResetNeeded, TrainerRuntime
from roboscope_gym.safety import WATCHDOG_RULE, SafetyEvent

#: the left tool in, the right tool sideways
MOVE = np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])


def test_a_step_is_ticks_on_the_backend_and_its_record():
    rt = TrainerRuntime()
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before stepping this trainer"):
        rt.begin_step()
    q0 = rt.reset()
    assert q0.shape == (2, 6) and np.array_equal(rt.twin.arm_q(), q0) and rt.ticks == 0
    tips0 = np.array([rt.tool_tip(0), rt.tool_tip(1)])
    for _ in range(3):
        rt.begin_step()
        for _ in range(rt.ticks_per_step):
            assert rt.tick(MOVE) == ""
        end = rt.finish_step()
        assert not end.unstable and end.stop is None and end.fault is None
    assert rt.ticks == 3 * rt.ticks_per_step == 15 and rt.elapsed == pytest.approx(3 * rt.dt)
    tips = np.array([rt.tool_tip(0), rt.tool_tip(1)])
    assert np.linalg.norm(tips - tips0, axis=1).min() > 5e-4  # both tools moved (ramping up from rest)
    assert np.linalg.norm(rt.tip_velocity, axis=1).min() > 5e-3  # over the last step (m/s)
    assert all(rt.rcm_error(k) < 2e-4 for k in range(2))  # on their pivots
    assert np.array_equal(rt.force_peak, np.zeros((2, 2)))  # touching nothing
    assert rt.speeds == (1.0, 1.0) and rt.set_speed(0.5, 1) == (1.0, 0.5)


def test_events_from_outside_join_the_steps_and_the_rules_are_named():
    rt = TrainerRuntime()
    rt.reset()
    rt.begin_step()
    e = SafetyEvent(WATCHDOG_RULE, "both", "stop", 0.2, 0.1, "input 200 ms old", rt.ticks)
    rt.note(e)
    rt.tick(np.zeros(10), stop=True)
    assert e in rt.events
    assert rt.safety_rules[-1] == WATCHDOG_RULE and "rcm_measured" in rt.safety_rules  # the sim adds none of its own


def test_the_backend_checks_its_arguments():
    with pytest.raises(ValueError, match=r"unknown backend 'mars'; choose one of \['sim', 'ur'\]"):
        TrainerRuntime(backend="mars")
    with pytest.raises(ValueError, match="rig= is for backend='ur'"):
        TrainerRuntime(rig="rig.toml")
    with pytest.raises(ValueError, match="backend='ur' needs rig="):
        TrainerRuntime(backend="ur")


def test_a_copy_steps_on_its_own():
    rt, copy = TrainerRuntime(), TrainerRuntime()
    rt.reset()
    rt.begin_step()
    for _ in range(rt.ticks_per_step):
        rt.tick(MOVE)
    rt.finish_step()
    copy.copy_from(rt)
    q, t = rt.twin.arm_q().copy(), rt.elapsed
    assert np.array_equal(copy.twin.arm_q(), q) and copy.elapsed == t
    copy.begin_step()
    for _ in range(copy.ticks_per_step):
        copy.tick(-MOVE)
    copy.finish_step()
    assert not np.array_equal(copy.twin.arm_q(), q)  # the copy moved
    assert np.array_equal(rt.twin.arm_q(), q) and rt.elapsed == t and rt.system is not copy.system  # the original did not
