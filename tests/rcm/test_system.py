"""The single command path: action -> targets -> controller -> guard."""

import numpy as np
import pytest

from roboscope_gym.config import DEFAULT
from roboscope_gym.rcm.action import ACTION_DIM, ActionError
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.rcm.target import JAW_SQUEEZE


@pytest.fixture
def system():
    s = RCMSystem()
    s.reset()
    return s


def _hold(system, action, seconds, speed=None):
    res = None
    for _ in range(int(seconds / system.dt)):
        res = system.tick(action, speed)
    return res


def test_bad_actions_raise_and_change_nothing(system):
    q = system.q.copy()
    for bad in (np.full(ACTION_DIM, np.nan), np.zeros(5), [0.0] * 9 + [np.inf]):
        with pytest.raises(ActionError):
            system.tick(bad)
    assert np.array_equal(system.q, q)


def test_out_of_range_action_is_clipped_with_an_event(system):
    a = np.zeros(ACTION_DIM)
    a[1] = 2.0
    res = system.tick(a)
    assert any(e.rule == "action" and "left.left_right" in e.message for e in res.events)
    assert np.isfinite(res.q).all()


def test_keys_move_the_tip_their_way_and_speed_scales_it():
    moved = []
    for speed in (0.2, 0.6):
        s = RCMSystem()
        s.reset()
        tip0 = s.kin[0].tip(s.q[0])
        a = np.zeros(ACTION_DIM)
        a[0] = 1.0  # left tool: in (W)
        _hold(s, a, 1.0, speed)
        _hold(s, np.zeros(ACTION_DIM), 0.5)  # release: the ramp brings it to rest
        d = s.kin[0].tip(s.q[0]) - tip0
        axis = (tip0 - s.ports[0]) / np.linalg.norm(tip0 - s.ports[0])
        assert d @ axis == pytest.approx(np.linalg.norm(d), rel=1e-3)  # along the shaft, inward
        moved.append(np.linalg.norm(d))
    assert moved[0] == pytest.approx(0.2 * DEFAULT.command.linear * 1.0, rel=0.02)
    assert moved[1] / moved[0] == pytest.approx(3.0, rel=0.02)
    s = RCMSystem()
    s.reset()
    tip0 = s.kin[0].tip(s.q[0])
    a = np.zeros(ACTION_DIM)
    a[1] = 1.0  # right (D)
    _hold(s, a, 0.3)
    d = s.kin[0].tip(s.q[0]) - tip0
    axis = (tip0 - s.ports[0]) / np.linalg.norm(tip0 - s.ports[0])
    assert d[0] > 0 and abs(d @ axis) < 0.05 * np.linalg.norm(d)  # across the shaft, toward +x
    assert abs(d[1]) < 0.05 * np.linalg.norm(d)


def test_holding_in_stops_at_the_insertion_limit_on_the_pivot(system):
    a = np.zeros(ACTION_DIM)
    a[5] = 1.0  # the right tool in, all the way
    seen = set()
    for _ in range(int(12.0 / system.dt)):
        res = system.tick(a, 1.0)
        seen |= {(e.rule, e.level) for e in res.events}
    assert ("reach", "clip") in seen
    assert not res.held.any() and res.rcm_error.max() < 1e-6
    depth = np.linalg.norm(system.kin[1].tip(system.q[1]) - system.ports[1])
    assert depth == pytest.approx(DEFAULT.control.max_insertion, abs=2e-3) or np.any(
        np.isclose(system.kin[1].tip(system.q[1]), DEFAULT.box.workspace_lo + DEFAULT.control.workspace_margin, atol=2e-3)
    )


def test_roll_and_grasp(system):
    a = np.zeros(ACTION_DIM)
    a[3] = 1.0  # left roll CW
    a[4] = 1.0  # left grasp
    q0 = system.q.copy()
    res = _hold(system, a, 1.0)
    assert res.jaw[0] == pytest.approx(JAW_SQUEEZE)
    assert system.q[0, 5] - q0[0, 5] > 0.3  # wrist 3 turned
    assert res.rcm_error.max() < 1e-6
    a[:] = 0
    a[4] = -1.0  # release
    res = _hold(system, a, 1.0)
    assert res.jaw[0] == pytest.approx(DEFAULT.tool.jaw_open)


def test_release_stops_promptly(system):
    a = np.zeros(ACTION_DIM)
    a[2] = 1.0
    _hold(system, a, 1.0, 1.0)
    tip_at_release = system.kin[0].tip(system.q[0])
    _hold(system, np.zeros(ACTION_DIM), 1.0)
    coast = np.linalg.norm(system.kin[0].tip(system.q[0]) - tip_at_release)
    v, acc = DEFAULT.command.linear, DEFAULT.command.linear_accel
    assert coast <= v * v / (2 * acc) + 1e-4  # no more than the ramp-down distance


def test_guard_refusal_resyncs_the_targets(system, homes):
    """A command the guard refuses leaves the arm and its targets where they were."""
    ctl = system.controllers[0]
    real_step = ctl.step

    def faulty(tip, roll, dt):  # a broken controller: swings the tool off its pivot
        q = ctl.q.copy()
        q[0] += 0.02
        return q

    ctl.step = faulty
    res = system.tick(np.zeros(ACTION_DIM))
    assert res.held[0] and not res.held[1]
    assert any(e.rule == "rcm" and e.level == "stop" for e in res.events)
    assert np.allclose(system.q[0], homes[0])
    assert np.allclose(system.targets[0].tip, system.kin[0].tip(homes[0]))
    ctl.step = real_step
    res = system.tick(np.zeros(ACTION_DIM))
    assert not res.held.any() and res.rcm_error.max() < 1e-9
